//! Video files through OpenCV's `VideoCapture` (FFmpeg backend): AVI
//! (MJPG), MP4/MOV (H.264, mp4v), MKV.
//!
//! Frame times come from the container (`CAP_PROP_POS_MSEC` after each
//! read), not from n / fps. Two quirks are handled:
//! - with H.264 and B-frames, `CAP_PROP_POS_MSEC` returns 0 for the last
//!   frames (the decoder is being flushed): a time of 0 after the first frame
//!   is replaced by the previous time plus the nominal period, and the
//!   report says how many times were repaired;
//! - frames come back as 3-channel BGR even from grey files: the chosen
//!   channel (or BT.601 luma, which leaves grey exactly grey) is taken.
//!
//! MJPG streams in AVI files are read as raw packets (`CAP_PROP_FORMAT` =
//! -1), each packet a JPEG that is decoded by image-rs on the pipeline's
//! workers, like a JPEG image sequence. Three reasons: OpenCV hands every
//! frame back at the stream's declared size, silently cropping or padding
//! a frame whose JPEG is of another size (measured: a 96x48 packet in a
//! 64x48 stream comes back as its left 64 columns), while here it is
//! reported and skipped; a cut-off packet is refused instead of
//! concealed; and decoding runs in parallel. If the first packet does not
//! decode this way (an MJPEG variant image-rs does not read), the file is
//! reopened and OpenCV decodes it. An AVI has no per-frame timestamps (its
//! time is the packet index over the stream rate, which is what OpenCV
//! reports for it too), so nothing is lost; OpenCV gives no time for raw
//! packets, so MJPG in MKV or MOV, whose frames carry their own times, is
//! decoded by OpenCV. Other codecs (H.264, mp4v) are decoded by OpenCV.
//! For them a second, raw reading of the packets follows the picture size
//! each parameter header declares (H.264 SPS, MPEG-4 part 2 VOL:
//! [`super::stream_params`]), so a frame of another size is reported and
//! skipped there too (where the stream carries its headers in band, as
//! joined streams do). The report's decoder field says which path was taken.
//!
//! Why OpenCV and not `ffmpeg-next`: OpenCV is already a dependency of the
//! default feature (calibration), and its timestamps, with the repair above,
//! are exact on the fixtures; `ffmpeg-next` would add a second native
//! binding for the same decoder.

use super::FrameProblem;
use super::{
    channel_value, check_dimensions, Frame, FrameSource, Pending, SourceInfo, SourceKind,
    SourceOptions, TimeSource,
};
use crate::error::{Error, Result};
use crate::rig::Channel;
use crate::warning::Warning;
use opencv::core::{Mat, MatTraitConst, MatTraitConstManual};
use opencv::videoio::{self, VideoCapture, VideoCaptureTrait, VideoCaptureTraitConst};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A video file being decoded in order.
pub struct VideoSource {
    info: SourceInfo,
    cap: VideoCapture,
    path: PathBuf,
    index: u64,
    last_time_s: Option<f64>,
    repaired: u64,
    fps: Option<f64>,
    override_fps: Option<f64>,
    sidecar: Option<BTreeMap<u64, f64>>,
    channel: Channel,
    done: bool,
    mat: Mat,
    /// MJPG packets decoded here (see the module documentation).
    raw_jpeg: bool,
    opts: SourceOptions,
    /// A second, raw reading of the packets, for their declared sizes.
    size_watch: Option<SizeWatch>,
}

/// Follows a stream's declared picture size packet by packet, one packet
/// per decoded frame (see [`super::stream_params`]).
struct SizeWatch {
    cap: VideoCapture,
    mat: Mat,
    packets: u64,
    /// The size in effect and the packet (= frame) it took effect at.
    size: Option<((u32, u32), u64)>,
    ended: bool,
}

impl SizeWatch {
    /// A raw reading of the stream's packets (any codec but MJPG: the tag
    /// OpenCV reports is not always the codec's, e.g. 27 in MPEG-TS; only
    /// packets holding a valid H.264 SPS or MPEG-4 VOL header set a size).
    fn open(path: &Path) -> Option<Self> {
        let mut cap = VideoCapture::from_file(path, videoio::CAP_FFMPEG).ok()?;
        if !cap.is_opened().unwrap_or(false)
            || !cap.set(videoio::CAP_PROP_FORMAT, -1.0).unwrap_or(false)
        {
            return None;
        }
        Some(SizeWatch {
            cap,
            mat: Mat::default(),
            packets: 0,
            size: None,
            ended: false,
        })
    }

    /// The declared size for frame `frame` and the frame it started at:
    /// reads packets up to and including packet `frame`.
    fn size_at(&mut self, frame: u64) -> Option<((u32, u32), u64)> {
        while !self.ended && self.packets <= frame {
            if !self.cap.read(&mut self.mat).unwrap_or(false) || self.mat.empty() {
                self.ended = true;
                break;
            }
            if let Some(wh) = self
                .mat
                .data_bytes()
                .ok()
                .and_then(super::stream_params::packet_picture_size)
            {
                if self.size.map(|s| s.0) != Some(wh) {
                    self.size = Some((wh, self.packets));
                }
            }
            self.packets += 1;
        }
        self.size
    }
}

// VideoCapture is used from one thread at a time (the pipeline's reader).
unsafe impl Send for VideoSource {}

fn cv(path: &Path, e: opencv::Error) -> Error {
    Error::input(path, format!("opencv: {e}"))
}

/// Is the stream's codec tag one of the motion-JPEG tags?
fn is_mjpeg(fourcc: f64) -> bool {
    if !(fourcc.is_finite() && fourcc > 0.0) {
        return false;
    }
    let tag = (fourcc as u32).to_le_bytes();
    matches!(
        &tag.map(|c| c.to_ascii_uppercase()),
        b"MJPG" | b"JPEG" | b"AVRN" | b"DMB1"
    )
}

/// Does the file start like a RIFF AVI?
fn is_avi(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; 12];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && &head[0..4] == b"RIFF"
        && &head[8..12] == b"AVI "
}

/// Switch `cap` to raw packets if its stream is MJPG and its first packet
/// decodes here; the capture is reopened either way so that reading starts
/// at the first frame.
fn open_capture(path: &Path, opts: &SourceOptions) -> Result<(VideoCapture, bool)> {
    // FFmpeg first (the backend every format above goes through; asking
    // for it avoids probing the image-sequence and camera backends), then
    // whatever else this OpenCV has
    let open = || -> Result<VideoCapture> {
        let cap = VideoCapture::from_file(path, videoio::CAP_FFMPEG).map_err(|e| cv(path, e))?;
        if cap.is_opened().unwrap_or(false) {
            return Ok(cap);
        }
        VideoCapture::from_file(path, videoio::CAP_ANY).map_err(|e| cv(path, e))
    };
    let mut cap = open()?;
    if !is_avi(path) || !cap.is_opened().map_err(|e| cv(path, e))? {
        return Ok((cap, false));
    }
    let fourcc = cap.get(videoio::CAP_PROP_FOURCC).unwrap_or(0.0);
    if !is_mjpeg(fourcc) || !cap.set(videoio::CAP_PROP_FORMAT, -1.0).unwrap_or(false) {
        return Ok((cap, false));
    }
    let mut m = Mat::default();
    let probe_ok = cap.read(&mut m).unwrap_or(false)
        && m.data_bytes()
            .is_ok_and(|b| super::images::decode_bytes(b, path, 0, None, opts).is_ok());
    let mut cap = open()?;
    let raw = probe_ok && cap.set(videoio::CAP_PROP_FORMAT, -1.0).unwrap_or(false);
    Ok((cap, raw))
}

impl VideoSource {
    pub fn open(path: &Path, opts: &SourceOptions) -> Result<Self> {
        let (cap, raw_jpeg) = open_capture(path, opts)?;
        let size_watch = if raw_jpeg {
            None
        } else {
            SizeWatch::open(path)
        };
        if !cap.is_opened().map_err(|e| cv(path, e))? {
            return Err(Error::input(
                path,
                "cannot open as a video (unknown format or corrupt file)",
            ));
        }
        let w = cap
            .get(videoio::CAP_PROP_FRAME_WIDTH)
            .map_err(|e| cv(path, e))?;
        let h = cap
            .get(videoio::CAP_PROP_FRAME_HEIGHT)
            .map_err(|e| cv(path, e))?;
        let fps = cap.get(videoio::CAP_PROP_FPS).map_err(|e| cv(path, e))?;
        let count = cap
            .get(videoio::CAP_PROP_FRAME_COUNT)
            .map_err(|e| cv(path, e))?;
        let backend = cap.get_backend_name().unwrap_or_else(|_| "unknown".into());
        let (w, h) = (w.max(0.0) as u32, h.max(0.0) as u32);
        check_dimensions(path, 0, w, h, opts).map_err(|e| Error::input(path, e.to_string()))?;
        let container_fps = (fps.is_finite() && fps > 0.0).then_some(fps);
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
        let nominal = opts.fps_override.or(container_fps).or(opts.fps_default);
        Ok(VideoSource {
            info: SourceInfo {
                path: path.to_path_buf(),
                kind: SourceKind::Video,
                width: w,
                height: h,
                frames_hint: (count.is_finite() && count > 0.0).then_some(count as u64),
                nominal_fps: nominal,
                time_source,
                decoder: if raw_jpeg {
                    format!("opencv/{backend} packets, JPEG decoded by image-rs")
                } else {
                    format!("opencv/{backend}")
                },
            },
            cap,
            path: path.to_path_buf(),
            index: 0,
            last_time_s: None,
            repaired: 0,
            fps: container_fps.or(opts.fps_default),
            override_fps: opts.fps_override,
            sidecar,
            channel: opts.channel,
            done: false,
            mat: Mat::default(),
            raw_jpeg,
            opts: opts.clone(),
            size_watch,
        })
    }

    fn convert(&self, frame: u64) -> Result<image::GrayImage> {
        let m = &self.mat;
        let ferr = |problem: FrameProblem| Error::Frame {
            path: self.path.clone(),
            frame,
            problem,
        };
        let (w, h) = (m.cols().max(0) as u32, m.rows().max(0) as u32);
        if (w, h) != (self.info.width, self.info.height) {
            return Err(ferr(FrameProblem::WrongSize {
                got: (w, h),
                expected: (self.info.width, self.info.height),
                whose: "video's",
            }));
        }
        let ch = m.channels() as usize;
        if m.depth() != opencv::core::CV_8U {
            return Err(ferr(FrameProblem::NotEightBit));
        }
        if !(1..=4).contains(&ch) || ch == 2 {
            return Err(ferr(FrameProblem::Channels(ch)));
        }
        let mut out = Vec::with_capacity((w * h) as usize);
        let mut push_row = |row_bytes: &[u8]| match ch {
            1 => out.extend_from_slice(row_bytes),
            // OpenCV is BGR(A)
            _ => out.extend(
                row_bytes
                    .chunks_exact(ch)
                    .map(|p| channel_value(p[2], p[1], p[0], self.channel)),
            ),
        };
        let row_len = w as usize * ch;
        if m.is_continuous() {
            // one buffer for the whole frame
            let bytes = m
                .data_bytes()
                .map_err(|e| ferr(FrameProblem::Buffer(e.to_string())))?;
            for row in bytes.chunks_exact(row_len).take(h as usize) {
                push_row(row);
            }
        } else {
            for y in 0..h as i32 {
                let row = m
                    .row(y)
                    .map_err(|e| ferr(FrameProblem::Buffer(e.to_string())))?;
                let bytes = row
                    .data_bytes()
                    .map_err(|e| ferr(FrameProblem::Buffer(e.to_string())))?;
                push_row(&bytes[..row_len.min(bytes.len())]);
            }
        }
        image::GrayImage::from_raw(w, h, out)
            .ok_or_else(|| ferr(FrameProblem::Buffer("short frame buffer".into())))
    }
}

impl FrameSource for VideoSource {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn notes(&self) -> Vec<Warning> {
        let mut n = Vec::new();
        if self.repaired > 0 {
            n.push(Warning::TimestampsRepaired {
                count: self.repaired,
            });
        }
        n
    }

    fn next_pending(&mut self) -> Option<Pending> {
        if self.done {
            return None;
        }
        let ok = match self.cap.read(&mut self.mat) {
            Ok(ok) => ok,
            Err(e) => {
                self.done = true;
                let frame = self.index;
                return Some(Pending::Ready(Err(Error::Frame {
                    path: self.path.clone(),
                    frame,
                    problem: FrameProblem::DecoderStopped(e.to_string()),
                })));
            }
        };
        if !ok || self.mat.empty() {
            self.done = true;
            return None;
        }
        let frame = self.index;
        self.index += 1;
        let pos_ms = if self.raw_jpeg {
            // an AVI's time is its packet index over the stream rate
            self.fps.map_or(f64::NAN, |f| frame as f64 / f * 1000.0)
        } else {
            self.cap.get(videoio::CAP_PROP_POS_MSEC).unwrap_or(f64::NAN)
        };
        let container = if pos_ms.is_finite() {
            pos_ms / 1000.0
        } else {
            f64::NAN
        };
        let mut t = container;
        if let Some(prev) = self.last_time_s {
            if t.is_nan() || t <= 0.0 {
                // the B-frame flush quirk (or no timestamp at all)
                t = prev + self.fps.map(|f| 1.0 / f).unwrap_or(0.0);
                self.repaired += 1;
            }
        } else if !t.is_finite() {
            t = 0.0;
        }
        self.last_time_s = Some(t);
        let time_s = if let Some(sc) = &self.sidecar {
            match sc.get(&frame) {
                Some(&s) => s,
                None => {
                    return Some(Pending::Ready(Err(Error::Frame {
                        path: self.path.clone(),
                        frame,
                        problem: FrameProblem::NoTimestamp,
                    })))
                }
            }
        } else if let Some(f) = self.override_fps {
            frame as f64 / f
        } else {
            t
        };
        if self.raw_jpeg {
            let bytes = match self.mat.data_bytes() {
                Ok(b) => b.to_vec(),
                Err(e) => {
                    return Some(Pending::Ready(Err(Error::Frame {
                        path: self.path.clone(),
                        frame,
                        problem: FrameProblem::UnreadablePacket(e.to_string()),
                    })))
                }
            };
            let path = self.path.clone();
            let expect = ((self.info.width, self.info.height), "video's");
            let opts = self.opts.clone();
            return Some(Pending::Decode(Box::new(move || {
                let image = super::images::decode_bytes(&bytes, &path, frame, Some(expect), &opts)?;
                Ok(Frame {
                    frame,
                    time_s,
                    image,
                })
            })));
        }
        let (w, h) = (self.info.width, self.info.height);
        if let Some(((sw, sh), from)) = self.size_watch.as_mut().and_then(|s| s.size_at(frame)) {
            if (sw, sh) != (w, h) {
                return Some(Pending::Ready(Err(Error::Frame {
                    path: self.path.clone(),
                    frame,
                    problem: FrameProblem::StreamSizeChange {
                        got: (sw, sh),
                        from_frame: from,
                        expected: (w, h),
                    },
                })));
            }
        }
        let r = self.convert(frame).map(|image| Frame {
            frame,
            time_s,
            image,
        });
        Some(Pending::Ready(r))
    }
}
