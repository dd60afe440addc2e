//! Frame sources: image sequences and video files, streaming, with real
//! frame timing.
//!
//! [`open`] picks the source from the path: a directory or a glob pattern
//! is an image sequence ([`images`]), any other file a video (`video`,
//! FFmpeg's libraries, with the `ffmpeg` feature). Whatever decoded a
//! frame, its planes become the detector's channel in one place:
//! [`planes::to_channel`]. A source hands out frames one at a time as
//! [`Pending`] work: an image sequence defers the decoding (so that the
//! pipeline can decode in parallel), a video decodes in order. A frame that
//! cannot be used comes back as an [`crate::Error::Frame`] naming the file,
//! the frame and why; the caller records it and goes on.
//!
//! ```no_run
//! use modecap::source::{open, FrameSource, SourceOptions};
//! let mut src = open("frames/".as_ref(), &SourceOptions::default()).unwrap();
//! while let Some(p) = src.next_pending() {
//!     match p.resolve() {
//!         Ok(frame) => println!("{} {} {}x{}", frame.frame, frame.time_s, frame.image.width(), frame.image.height()),
//!         Err(e) => eprintln!("skipped: {e}"),
//!     }
//! }
//! ```

pub mod images;
pub mod planes;
pub mod timing;
#[cfg(feature = "ffmpeg")]
pub(crate) mod video;

pub use crate::error::FrameProblem;

use crate::error::{Error, Result};
use crate::rig::ImageChannel;
use crate::warning::Warning;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// One decoded frame as a single 8-bit channel (grey or the chosen colour channel).
#[derive(Debug, Clone)]
pub struct Frame {
    /// Frame number: from the file name (image sequences) or the position in
    /// the container (videos). Gaps mean dropped frames.
    pub frame: u64,
    /// Presentation time in seconds.
    pub time_s: f64,
    /// The frame as one 8-bit channel: grey or the chosen colour channel
    /// ([`SourceOptions::channel`]), or the colour images' brightest.
    pub image: image::GrayImage,
    /// With per-target colours (`[targets] order` of colours): each
    /// colour's image, in the order given (`image` is then their brightest);
    /// else empty.
    pub colors: Vec<image::GrayImage>,
    /// With colour targets (`[targets] color` or an `order` of colours):
    /// the frame's grey image (the channel), where the detector measures a
    /// target found in a colour image when the target stands out more
    /// there; else None.
    pub grey: Option<image::GrayImage>,
}

impl Frame {
    /// A frame of one image (no colour images).
    pub fn from_image(frame: u64, time_s: f64, image: image::GrayImage) -> Frame {
        Frame {
            frame,
            time_s,
            image,
            colors: Vec::new(),
            grey: None,
        }
    }

    /// A frame of the images [`planes::frame_images`] read.
    pub fn from_images(frame: u64, time_s: f64, images: FrameImages) -> Frame {
        Frame {
            frame,
            time_s,
            image: images.image,
            colors: images.colors,
            grey: images.grey,
        }
    }
}

pub use planes::FrameImages;

/// How to read a source.
#[derive(Debug, Clone)]
pub struct SourceOptions {
    /// Which channel becomes the grey frame.
    pub channel: ImageChannel,
    /// Colour targets (`[targets] color` or an `order` of colours): the
    /// frame is then made of colour images instead of the channel
    /// ([`planes::frame_images`]).
    pub colors: Option<crate::rig::TargetColors>,
    /// Frame rate override (`--fps`): time = frame / fps for every source.
    pub fps_override: Option<f64>,
    /// Rate for sources without timing (image sequences), e.g. `[camera] fps`.
    pub fps_default: Option<f64>,
    /// `frame,time_s` CSV sidecar: its times win over everything else.
    pub timestamps: Option<PathBuf>,
    /// Largest accepted frame, pixels (refused before decoding).
    pub max_pixels: u64,
    /// Largest accepted width or height.
    pub max_side_px: u32,
}

impl Default for SourceOptions {
    fn default() -> Self {
        SourceOptions {
            channel: ImageChannel::Gray,
            colors: None,
            fps_override: None,
            fps_default: None,
            timestamps: None,
            max_pixels: 100_000_000,
            max_side_px: 32_768,
        }
    }
}

impl SourceOptions {
    /// The options a rig implies (`[targets] channel`, `[camera] fps` as the
    /// default rate), with the command line's rate override and sidecar.
    pub fn for_rig(
        rig: &crate::rig::Rig,
        fps_override: Option<f64>,
        timestamps: Option<PathBuf>,
    ) -> Self {
        SourceOptions {
            channel: rig.targets_or_default().channel,
            colors: rig.targets_or_default().colors,
            fps_override,
            fps_default: rig.camera.as_ref().and_then(|c| c.fps),
            timestamps,
            ..SourceOptions::default()
        }
    }
}

/// What kind of source it is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// A directory, a glob pattern or a single image file.
    ImageSequence,
    /// A video file, decoded with FFmpeg.
    Video,
}

/// Where the frame times come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeSource {
    /// The video container's presentation timestamps.
    Container,
    /// frame / fps with a given or default rate.
    Rate,
    /// The `frame,time_s` sidecar file.
    Sidecar,
    /// No timing known: time_s is the frame number (rate 1).
    FrameNumber,
}

/// Facts about a source, known once it is open.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SourceInfo {
    /// The path the source was opened from.
    pub path: PathBuf,
    /// Image sequence or video.
    pub kind: SourceKind,
    /// Frame width (px); every frame must have it.
    pub width: u32,
    /// Frame height (px); every frame must have it.
    pub height: u32,
    /// Frames announced (files found, or the container's count, which can be wrong).
    pub frames_hint: Option<u64>,
    /// The rate used or announced, frames/s.
    pub nominal_fps: Option<f64>,
    /// Where the frames' `time_s` come from.
    pub time_source: TimeSource,
    /// Decoder used (e.g. "image-rs", "ffmpeg/h264").
    pub decoder: String,
}

/// Work for one frame: either done, or a decode that may run on any thread.
pub enum Pending {
    /// Already decoded (a video), or already refused.
    Ready(Result<Frame>),
    /// A decode still to run, on any thread (an image file).
    Decode(Box<dyn FnOnce() -> Result<Frame> + Send>),
}

impl Pending {
    /// Decode (if needed) and return the frame or why it was skipped.
    pub fn resolve(self) -> Result<Frame> {
        match self {
            Pending::Ready(r) => r,
            Pending::Decode(f) => f(),
        }
    }
}

/// A stream of frames. `next_pending` is called from one thread, in order.
pub trait FrameSource: Send {
    /// Facts about the source, known once it is open.
    fn info(&self) -> &SourceInfo;
    /// The next frame's work, or `None` at the end.
    fn next_pending(&mut self) -> Option<Pending>;
    /// Notes gathered while reading (e.g. timestamps repaired), for the report.
    fn notes(&self) -> Vec<Warning> {
        Vec::new()
    }
}

/// Frames from any iterator (rendered frames, a camera, a test), with
/// the frame size of the first frame and an optional nominal rate.
///
/// ```
/// use modecap::source::{Frame, FrameSource, IterSource};
/// let frames = (0..3u64).map(|i| Frame::from_image(i, i as f64 / 10.0, image::GrayImage::new(8, 8)));
/// let mut src = IterSource::new(frames, 8, 8, Some(10.0));
/// assert_eq!(src.next_pending().unwrap().resolve().unwrap().frame, 0);
/// ```
pub struct IterSource<I> {
    info: SourceInfo,
    iter: I,
}

impl<I: Iterator<Item = Frame> + Send> IterSource<I> {
    /// A source of `iter`'s frames, each `width` x `height` px (a frame of
    /// another size comes back as [`crate::Error::Frame`]), declaring
    /// `nominal_fps` as its rate; the frames keep their own times.
    pub fn new(iter: I, width: u32, height: u32, nominal_fps: Option<f64>) -> Self {
        IterSource {
            info: SourceInfo {
                path: PathBuf::from("(frames in memory)"),
                kind: SourceKind::ImageSequence,
                width,
                height,
                frames_hint: None,
                nominal_fps,
                time_source: TimeSource::Rate,
                decoder: "none".into(),
            },
            iter,
        }
    }
}

impl<I: Iterator<Item = Frame> + Send> FrameSource for IterSource<I> {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn next_pending(&mut self) -> Option<Pending> {
        let f = self.iter.next()?;
        let (w, h) = f.image.dimensions();
        if (w, h) != (self.info.width, self.info.height) {
            return Some(Pending::Ready(Err(Error::Frame {
                path: self.info.path.clone(),
                frame: f.frame,
                problem: FrameProblem::WrongSize {
                    got: (w, h),
                    expected: (self.info.width, self.info.height),
                    whose: "source's",
                },
            })));
        }
        Some(Pending::Ready(Ok(f)))
    }
}

fn has_glob_chars(s: &str) -> bool {
    s.contains(['*', '?', '['])
}

/// Open a directory / glob of images, or a video file.
pub fn open(path: &Path, opts: &SourceOptions) -> Result<Box<dyn FrameSource>> {
    let s = path.to_string_lossy();
    if path.is_dir() || has_glob_chars(&s) {
        return Ok(Box::new(images::ImageSequence::open(path, opts)?));
    }
    if !path.exists() {
        return Err(Error::input(path, "no such file or directory"));
    }
    if images::is_image_file(path) {
        return Ok(Box::new(images::ImageSequence::open(path, opts)?));
    }
    open_video(path, opts)
}

#[cfg(feature = "ffmpeg")]
fn open_video(path: &Path, opts: &SourceOptions) -> Result<Box<dyn FrameSource>> {
    Ok(Box::new(video::VideoSource::open(path, opts)?))
}

#[cfg(not(feature = "ffmpeg"))]
fn open_video(path: &Path, _opts: &SourceOptions) -> Result<Box<dyn FrameSource>> {
    Err(Error::input(
        path,
        "not an image sequence, and video files need modecap built with the `ffmpeg` feature",
    ))
}

/// Check a frame's dimensions before allocating for it.
pub(crate) fn check_dimensions(
    path: &Path,
    frame: u64,
    w: u32,
    h: u32,
    opts: &SourceOptions,
) -> Result<()> {
    if w == 0
        || h == 0
        || w > opts.max_side_px
        || h > opts.max_side_px
        || (w as u64) * (h as u64) > opts.max_pixels
    {
        return Err(Error::Frame {
            path: path.to_path_buf(),
            frame,
            problem: FrameProblem::TooLarge {
                size: (w, h),
                max_side_px: opts.max_side_px,
                max_pixels: opts.max_pixels,
            },
        });
    }
    Ok(())
}

/// Luma (BT.601, integer weights 77/150/29 that sum to 256, so a grey
/// pixel stays exactly itself) or one channel of an RGB pixel.
pub use planes::rgb_channel as channel_value;

/// A decoded image's frame images: the chosen channel, or with colour
/// targets their colour images ([`planes::frame_images`]).
pub(crate) fn to_frame_images(img: image::DynamicImage, opts: &SourceOptions) -> FrameImages {
    match &opts.colors {
        None => FrameImages {
            image: to_channel(img, opts.channel),
            colors: Vec::new(),
            grey: None,
        },
        Some(colors) => {
            let rgb = img.into_rgb8();
            let (w, h) = rgb.dimensions();
            let plane = planes::Plane {
                data: rgb.as_raw(),
                stride: w as usize * 3,
                width: w,
                height: h,
            };
            let packed = planes::Planes::Packed {
                plane,
                bytes_per_pixel: 3,
                rgb: [0, 1, 2],
            };
            planes::frame_images(&packed, opts.channel, Some(colors))
        }
    }
}

/// Convert a decoded image to the chosen channel (16-bit images are scaled
/// to 8 bits; alpha is ignored), through [`planes::to_channel`].
pub fn to_channel(img: image::DynamicImage, ch: ImageChannel) -> image::GrayImage {
    use image::DynamicImage as D;
    use planes::{Plane, Planes};
    match img {
        D::ImageLuma8(g) => g,
        D::ImageLumaA8(_) | D::ImageLuma16(_) | D::ImageLumaA16(_) => img.to_luma8(),
        other => {
            let rgb = other.into_rgb8();
            let (w, h) = rgb.dimensions();
            let plane = Plane {
                data: rgb.as_raw(),
                stride: w as usize * 3,
                width: w,
                height: h,
            };
            planes::to_channel(
                &Planes::Packed {
                    plane,
                    bytes_per_pixel: 3,
                    rgb: [0, 1, 2],
                },
                ch,
            )
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grey_stays_grey_and_channels_pick() {
        for v in [0u8, 1, 127, 254, 255] {
            assert_eq!(channel_value(v, v, v, ImageChannel::Gray), v);
        }
        assert_eq!(channel_value(10, 20, 30, ImageChannel::Red), 10);
        assert_eq!(channel_value(10, 20, 30, ImageChannel::Green), 20);
        assert_eq!(channel_value(10, 20, 30, ImageChannel::Blue), 30);
        // a blue ball is dark in red
        assert!(
            channel_value(30, 60, 200, ImageChannel::Red)
                < channel_value(30, 60, 200, ImageChannel::Gray)
        );
    }

    #[test]
    fn missing_input_is_named() {
        let e = match open(
            Path::new("/nonexistent/clip.mp4"),
            &SourceOptions::default(),
        ) {
            Err(e) => e.to_string(),
            Ok(_) => panic!("opened a missing file"),
        };
        assert!(e.contains("/nonexistent/clip.mp4"), "{e}");
    }
}
