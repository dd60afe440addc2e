//! Video files through FFmpeg's own libraries (libavformat, libavcodec, via
//! `ffmpeg-next`): AVI (MJPG, mp4v), MP4/MOV (H.264, mp4v), MKV, TS.
//!
//! Why FFmpeg directly and not OpenCV's `VideoCapture` (which wraps the same
//! FFmpeg): OpenCV converts every frame from YUV to BGR (libswscale) and
//! copies it into a Mat, and modecap then split the BGR frame into one
//! channel again. Here the decoder's planes are read where they lie: the
//! grey image is the luma plane, red needs only Y' and Cr
//! ([`super::planes`]). Each decoded frame also carries its own size, so a
//! frame of another size (streams joined with `-c copy`, which OpenCV
//! returned cropped to the first size without a word) is reported and
//! skipped without a second reading of the packets. The measurement
//! against OpenCV's decode-only loop is in BENCHMARKS.md (issue 15).
//!
//! Frame times are the container's (`best_effort_timestamp`, relative to
//! the stream's start), not n / fps. A frame without one (or a time of 0 or
//! less after the first frame) gets the previous time plus the nominal
//! period, and the report says how many were repaired.
//!
//! MJPG streams in AVI files are read as packets, each a JPEG decoded by
//! image-rs on the pipeline's workers, like a JPEG image sequence: a
//! cut-off packet is refused instead of concealed, a JPEG of another size
//! is named, and decoding runs in parallel. If the first packet does not
//! decode this way (an MJPEG variant image-rs does not read), FFmpeg
//! decodes the stream. An AVI has no per-frame times: its time is the
//! packet index over the stream rate. The report's decoder field says
//! which path was taken.
//!
//! Decoder threads: FFmpeg's frame threads, as many as the machine has
//! cores (what OpenCV's backend asks for too), beside the pipeline's
//! detection workers.

use super::planes::{Matrix, Plane, Planes};
use super::FrameProblem;
use super::{
    check_dimensions, Frame, FrameSource, Pending, SourceInfo, SourceKind, SourceOptions,
    TimeSource,
};
use crate::error::{Error, Result};
use crate::rig::ImageChannel;
use crate::warning::Warning;
use ff::format::Pixel;
use ff::util::frame::video::Video as AvFrame;
use ffmpeg_next as ff;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Decode errors in a row after which the stream is given up.
const MAX_ERRORS_IN_A_ROW: u32 = 100;

/// Frame times: the container's, repaired where missing.
#[derive(Debug, Clone, Default)]
struct Clock {
    last_s: Option<f64>,
    repaired: u64,
    period_s: Option<f64>,
}

impl Clock {
    /// The time of the next frame from its container time (None: none).
    fn next(&mut self, container_s: Option<f64>) -> f64 {
        let t = container_s.filter(|t| t.is_finite());
        let t = match (self.last_s, t) {
            (Some(prev), t) if t.is_none_or(|t| t <= 0.0) => {
                self.repaired += 1;
                prev + self.period_s.unwrap_or(0.0)
            }
            (_, Some(t)) => t,
            (_, None) => 0.0,
        };
        self.last_s = Some(t);
        t
    }
}

/// Where the frames come from.
enum Decoding {
    /// FFmpeg decodes the stream.
    Ffmpeg(Box<ff::decoder::Video>),
    /// MJPG packets decoded by image-rs.
    JpegPackets,
}

/// A video file being decoded in order.
pub(crate) struct VideoSource {
    info: SourceInfo,
    path: PathBuf,
    input: ff::format::context::Input,
    stream: usize,
    decoding: Decoding,
    time_base_s: f64,
    start_pts: i64,
    packet: ff::Packet,
    frame: AvFrame,
    /// Frames of an unusual pixel format go through libswscale to RGB.
    scaler: Option<(ff::software::scaling::Context, AvFrame)>,
    index: u64,
    clock: Clock,
    fps: Option<f64>,
    override_fps: Option<f64>,
    sidecar: Option<BTreeMap<u64, f64>>,
    channel: ImageChannel,
    opts: SourceOptions,
    /// The size of the frames being decoded and the frame it started at.
    size: Option<((u32, u32), u64)>,
    eof_sent: bool,
    done: bool,
    errors_in_a_row: u32,
}

// The FFmpeg contexts are used from one thread at a time (the pipeline's reader).
unsafe impl Send for VideoSource {}

fn fferr(path: &Path, what: &str, e: ff::Error) -> Error {
    Error::input(path, format!("{what}: {e}"))
}

fn rational(r: ff::Rational) -> Option<f64> {
    (r.numerator() > 0 && r.denominator() > 0).then(|| f64::from(r))
}

/// FFmpeg's libraries, initialised once, their logging off (the library
/// never prints: what goes wrong comes back as a typed error).
fn init() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = ff::init();
        ff::util::log::set_level(ff::util::log::Level::Quiet);
    });
}

/// The decoder threads: FFmpeg's frame threads, one per core.
fn decoder_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// The next packet of `stream` into `packet`; false at the end of the
/// file (or where it stops being readable: a cut-off file). The packet's
/// previous data is released first: `av_read_frame` overwrites a packet
/// without releasing what it held, and reading into the same packet again
/// leaked every packet (measured: 2.2 KB a frame, the mean packet size of
/// a 1080p H.264 file; BENCHMARKS.md, issue 15).
fn read_packet(
    input: &mut ff::format::context::Input,
    packet: &mut ff::Packet,
    stream: usize,
) -> bool {
    loop {
        *packet = ff::Packet::empty();
        match packet.read(input) {
            Ok(()) if packet.stream() == stream => return true,
            Ok(()) => {}
            Err(_) => return false,
        }
    }
}

/// Does the first packet of `stream` decode as a JPEG here?
fn first_packet_is_jpeg(path: &Path, stream: usize, opts: &SourceOptions) -> bool {
    let Ok(mut input) = ff::format::input(path) else {
        return false;
    };
    let mut packet = ff::Packet::empty();
    read_packet(&mut input, &mut packet, stream)
        && packet
            .data()
            .is_some_and(|b| super::images::decode_bytes(b, path, 0, None, opts).is_ok())
}

fn open_decoder(path: &Path, stream: &ff::format::stream::Stream) -> Result<ff::decoder::Video> {
    let mut ctx = ff::codec::context::Context::from_parameters(stream.parameters())
        .map_err(|e| fferr(path, "cannot read the video stream's parameters", e))?;
    ctx.set_threading(ff::codec::threading::Config {
        kind: ff::codec::threading::Type::Frame,
        count: decoder_threads(),
        ..Default::default()
    });
    ctx.decoder()
        .video()
        .map_err(|e| fferr(path, "no decoder for this video stream", e))
}

impl VideoSource {
    pub fn open(path: &Path, opts: &SourceOptions) -> Result<Self> {
        init();
        let input = ff::format::input(path).map_err(|e| {
            Error::input(
                path,
                format!("cannot open as a video (unknown format or corrupt file: {e})"),
            )
        })?;
        let st = input
            .streams()
            .best(ff::media::Type::Video)
            .ok_or_else(|| Error::input(path, "no video stream in this file"))?;
        let stream = st.index();
        let par = st.parameters();
        // SAFETY: `par` points at the stream's codec parameters, alive with `input`
        let (w, h) = unsafe {
            let p = &*par.as_ptr();
            (p.width.max(0) as u32, p.height.max(0) as u32)
        };
        check_dimensions(path, 0, w, h, opts).map_err(|e| Error::input(path, e.to_string()))?;
        let codec = par.id();
        let is_avi = input.format().name().split(',').any(|n| n == "avi");
        let raw_jpeg =
            is_avi && codec == ff::codec::Id::MJPEG && first_packet_is_jpeg(path, stream, opts);
        let decoding = if raw_jpeg {
            Decoding::JpegPackets
        } else {
            Decoding::Ffmpeg(Box::new(open_decoder(path, &st)?))
        };
        let container_fps = rational(st.avg_frame_rate()).or_else(|| rational(st.rate()));
        let frames = st.frames();
        let time_base_s = rational(st.time_base()).unwrap_or(0.0);
        let start = st.start_time();
        let start_pts = if start == ff::ffi::AV_NOPTS_VALUE {
            0
        } else {
            start
        };
        let sidecar = opts
            .timestamps
            .as_ref()
            .map(|p| super::timing::read_sidecar(p))
            .transpose()?;
        let time_source = if sidecar.is_some() {
            TimeSource::Sidecar
        } else if opts.fps_override.is_some() {
            TimeSource::Rate
        } else {
            TimeSource::Container
        };
        let codec_name = format!("{codec:?}").to_ascii_lowercase();
        let fps = container_fps.or(opts.fps_default);
        Ok(VideoSource {
            info: SourceInfo {
                path: path.to_path_buf(),
                kind: SourceKind::Video,
                width: w,
                height: h,
                frames_hint: (frames > 0).then_some(frames as u64),
                nominal_fps: opts.fps_override.or(fps),
                time_source,
                decoder: if raw_jpeg {
                    "ffmpeg packets, JPEG decoded by image-rs".into()
                } else {
                    format!("ffmpeg/{codec_name}")
                },
            },
            path: path.to_path_buf(),
            input,
            stream,
            decoding,
            time_base_s,
            start_pts,
            packet: ff::Packet::empty(),
            frame: AvFrame::empty(),
            scaler: None,
            index: 0,
            clock: Clock {
                period_s: fps.map(|f| 1.0 / f),
                ..Clock::default()
            },
            fps,
            override_fps: opts.fps_override,
            sidecar,
            channel: opts.channel,
            opts: opts.clone(),
            size: None,
            eof_sent: false,
            done: false,
            errors_in_a_row: 0,
        })
    }

    fn frame_error(&self, frame: u64, problem: FrameProblem) -> Error {
        Error::Frame {
            path: self.path.clone(),
            frame,
            problem,
        }
    }

    /// The next packet of the video stream into `self.packet`.
    fn read_packet(&mut self) -> bool {
        read_packet(&mut self.input, &mut self.packet, self.stream)
    }

    /// The time of frame `frame` whose container time is `container_s`.
    fn time_of(&mut self, frame: u64, container_s: Option<f64>) -> Result<f64> {
        let t = self.clock.next(container_s);
        if let Some(sc) = &self.sidecar {
            sc.get(&frame)
                .copied()
                .ok_or_else(|| self.frame_error(frame, FrameProblem::NoTimestamp))
        } else if let Some(f) = self.override_fps {
            Ok(frame as f64 / f)
        } else {
            Ok(t)
        }
    }

    /// The next MJPG packet, to be decoded by image-rs on a worker.
    fn next_jpeg_packet(&mut self) -> Option<Pending> {
        if !self.read_packet() {
            self.done = true;
            return None;
        }
        let frame = self.index;
        self.index += 1;
        // an AVI's time is its packet index over the stream rate
        let container = self.fps.map(|f| frame as f64 / f);
        let time_s = match self.time_of(frame, container) {
            Ok(t) => t,
            Err(e) => return Some(Pending::Ready(Err(e))),
        };
        let Some(bytes) = self.packet.data().map(<[u8]>::to_vec) else {
            let e = FrameProblem::UnreadablePacket("empty packet".into());
            return Some(Pending::Ready(Err(self.frame_error(frame, e))));
        };
        let path = self.path.clone();
        let expect = ((self.info.width, self.info.height), "video's");
        let opts = self.opts.clone();
        Some(Pending::Decode(Box::new(move || {
            let images = super::images::decode_bytes(&bytes, &path, frame, Some(expect), &opts)?;
            Ok(Frame::from_images(frame, time_s, images))
        })))
    }

    /// Decode until a frame is in `self.frame` (Ok(true)), the stream ends
    /// (Ok(false)), or a frame fails to decode (Err: its message).
    fn decode_next(&mut self) -> std::result::Result<bool, String> {
        let Decoding::Ffmpeg(dec) = &mut self.decoding else {
            return Ok(false);
        };
        loop {
            match dec.receive_frame(&mut self.frame) {
                Ok(()) => return Ok(true),
                Err(ff::Error::Eof) => return Ok(false),
                Err(ff::Error::Other { errno }) if errno == ff::util::error::EAGAIN => {}
                Err(e) => return Err(e.to_string()),
            }
            if self.eof_sent {
                return Ok(false);
            }
            let more = read_packet(&mut self.input, &mut self.packet, self.stream);
            let sent = if more {
                dec.send_packet(&self.packet)
            } else {
                self.eof_sent = true;
                dec.send_eof()
            };
            if let Err(e) = sent {
                if !matches!(e, ff::Error::Eof) {
                    return Err(e.to_string());
                }
            }
        }
    }

    /// A frame of an unusual pixel format (10-bit, NV12, ...) through
    /// libswscale to RGB, then the requested channel.
    fn convert_scaled(&mut self, frame: u64) -> Result<super::FrameImages> {
        let (w, h) = (self.frame.width(), self.frame.height());
        let fmt = self.frame.format();
        let stale = self.scaler.as_ref().is_none_or(|(s, _)| {
            s.input().format != fmt || s.input().width != w || s.input().height != h
        });
        let undecodable =
            |e: ff::Error| FrameProblem::Undecodable(format!("pixel format {fmt:?}: {e}"));
        if stale {
            use ff::software::scaling::{Context, Flags};
            let ctx = Context::get(fmt, w, h, Pixel::RGB24, w, h, Flags::POINT)
                .map_err(|e| self.frame_error(frame, undecodable(e)))?;
            self.scaler = Some((ctx, AvFrame::empty()));
        }
        let Some((ctx, rgb)) = self.scaler.as_mut() else {
            return Err(self.frame_error(frame, FrameProblem::Buffer("no scaler".into())));
        };
        if let Err(e) = ctx.run(&self.frame, rgb) {
            return Err(self.frame_error(frame, undecodable(e)));
        }
        let p = Planes::Packed {
            plane: Plane {
                data: rgb.data(0),
                stride: rgb.stride(0),
                width: w,
                height: h,
            },
            bytes_per_pixel: 3,
            rgb: [0, 1, 2],
        };
        channel_of(
            &p,
            (self.channel, self.opts.colors.as_ref()),
            &self.path,
            frame,
        )
    }

    /// The frame just decoded: its time and its size checked here, its
    /// channel made on a worker (the decoded frame moves there; FFmpeg's
    /// buffers are reference-counted, so nothing is copied on the way).
    fn deliver(&mut self) -> Pending {
        let frame = self.index;
        self.index += 1;
        let container = self
            .frame
            .timestamp()
            .map(|ts| (ts - self.start_pts) as f64 * self.time_base_s);
        let time_s = match self.time_of(frame, container) {
            Ok(t) => t,
            Err(e) => return Pending::Ready(Err(e)),
        };
        let got = (self.frame.width(), self.frame.height());
        if self.size.is_none_or(|(s, _)| s != got) {
            self.size = Some((got, frame));
        }
        let expected = (self.info.width, self.info.height);
        if got != expected {
            let from_frame = self.size.map_or(frame, |s| s.1);
            let problem = FrameProblem::StreamSizeChange {
                got,
                from_frame,
                expected,
            };
            return Pending::Ready(Err(self.frame_error(frame, problem)));
        }
        if let Err(e) = check_dimensions(&self.path, frame, got.0, got.1, &self.opts) {
            return Pending::Ready(Err(e));
        }
        if planes_of(&self.frame).is_none() {
            let r = self
                .convert_scaled(frame)
                .map(|images| Frame::from_images(frame, time_s, images));
            return Pending::Ready(r);
        }
        let decoded = std::mem::replace(&mut self.frame, AvFrame::empty());
        let (path, channel) = (self.path.clone(), self.channel);
        let colors = self.opts.colors.clone();
        Pending::Decode(Box::new(move || {
            let planes = planes_of(&decoded).ok_or_else(|| Error::Frame {
                path: path.clone(),
                frame,
                problem: FrameProblem::Buffer("pixel format changed".into()),
            })?;
            let images = channel_of(&planes, (channel, colors.as_ref()), &path, frame)?;
            Ok(Frame::from_images(frame, time_s, images))
        }))
    }
}

/// The decoded frame's planes as they lie, or None for a pixel format
/// read through libswscale (into `self.scaler`).
fn planes_of(frame: &AvFrame) -> Option<Planes<'_>> {
    let (w, h) = (frame.width(), frame.height());
    let plane = |i: usize, pw: u32, ph: u32| Plane {
        data: frame.data(i),
        stride: frame.stride(i),
        width: pw,
        height: ph,
    };
    let fmt = frame.format();
    let shift = match fmt {
        Pixel::YUV420P | Pixel::YUVJ420P => (1, 1),
        Pixel::YUV422P | Pixel::YUVJ422P => (1, 0),
        Pixel::YUV444P | Pixel::YUVJ444P => (0, 0),
        Pixel::GRAY8 => return Some(Planes::Gray(plane(0, w, h))),
        Pixel::RGB24 | Pixel::BGR24 => {
            return Some(Planes::Packed {
                plane: plane(0, w, h),
                bytes_per_pixel: 3,
                rgb: if fmt == Pixel::RGB24 {
                    [0, 1, 2]
                } else {
                    [2, 1, 0]
                },
            })
        }
        _ => return None,
    };
    let (cw, ch) = (w.div_ceil(1 << shift.0), h.div_ceil(1 << shift.1));
    let full = matches!(fmt, Pixel::YUVJ420P | Pixel::YUVJ422P | Pixel::YUVJ444P)
        || frame.color_range() == ff::util::color::Range::JPEG;
    use ff::util::color::Space;
    let matrix = match frame.color_space() {
        Space::BT709 => Matrix::Bt709,
        Space::BT2020NCL | Space::BT2020CL => Matrix::Bt2020,
        _ => Matrix::Bt601,
    };
    Some(Planes::Yuv {
        y: plane(0, w, h),
        cb: plane(1, cw, ch),
        cr: plane(2, cw, ch),
        chroma_shift: shift,
        limited: !full,
        matrix,
    })
}

/// The requested channel (or colour images) of consistent planes (else a
/// named frame error).
fn channel_of(
    p: &Planes,
    (channel, colors): (ImageChannel, Option<&crate::rig::TargetColors>),
    path: &Path,
    frame: u64,
) -> Result<super::FrameImages> {
    if !p.is_consistent() {
        return Err(Error::Frame {
            path: path.to_path_buf(),
            frame,
            problem: FrameProblem::Buffer("short frame buffer".into()),
        });
    }
    Ok(super::planes::frame_images(p, channel, colors))
}

impl FrameSource for VideoSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn notes(&self) -> Vec<Warning> {
        let mut n = Vec::new();
        if self.clock.repaired > 0 {
            n.push(Warning::TimestampsRepaired {
                count: self.clock.repaired,
            });
        }
        n
    }

    fn next_pending(&mut self) -> Option<Pending> {
        if self.done {
            return None;
        }
        if matches!(self.decoding, Decoding::JpegPackets) {
            return self.next_jpeg_packet();
        }
        match self.decode_next() {
            Ok(true) => {
                self.errors_in_a_row = 0;
                Some(self.deliver())
            }
            Ok(false) => {
                self.done = true;
                None
            }
            Err(msg) => {
                // one frame lost; the decoder goes on with the next packet
                let frame = self.index;
                self.index += 1;
                self.errors_in_a_row += 1;
                let problem = if self.errors_in_a_row >= MAX_ERRORS_IN_A_ROW {
                    self.done = true;
                    FrameProblem::DecoderStopped(msg)
                } else {
                    FrameProblem::Undecodable(msg)
                };
                Some(Pending::Ready(Err(self.frame_error(frame, problem))))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_container_times_are_repaired_and_counted() {
        let mut c = Clock {
            period_s: Some(0.1),
            ..Clock::default()
        };
        assert_eq!(c.next(Some(0.0)), 0.0);
        assert_eq!(c.next(Some(0.1)), 0.1);
        // no time, or 0 after the first frame: previous + period
        assert!((c.next(None) - 0.2).abs() < 1e-12);
        assert!((c.next(Some(0.0)) - 0.3).abs() < 1e-12);
        assert!((c.next(Some(f64::NAN)) - 0.4).abs() < 1e-12);
        assert_eq!(c.repaired, 3);
        // a real time again is taken as it is
        assert_eq!(c.next(Some(0.5)), 0.5);
        assert_eq!(c.repaired, 3);
        // no time at all for the first frame: 0
        let mut c = Clock::default();
        assert_eq!(c.next(None), 0.0);
        assert_eq!(c.repaired, 0);
    }
}
