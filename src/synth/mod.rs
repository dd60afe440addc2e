//! The digital twin: synthetic lab recordings of the arm with exact truth.
//!
//! [`generate`] simulates the nonlinear model at the rig's parameters
//! ([`scenario`]), films it from above ([`render`]) and writes:
//!
//! - `DIR/frames/frame_000000.png ...` (or `.bmp`, `.tif`, `.jpg`): one file
//!   per recorded frame, numbered by frame; dropped frames leave gaps;
//! - optionally a video (feature `opencv`): MJPG `.avi`/`.mkv`, or
//!   `.mp4`/`.mov` (H.264 when opencv's backend has it, else MPEG-4 part 2);
//!   a dropped frame is a repeat of the previous one, as an analog capture
//!   card writes it;
//! - `DIR/timestamps.csv`: `frame,time_s` of every recorded frame (a timing
//!   sidecar);
//! - `DIR/truth.csv`: `frame,time_s,target,x_px,y_px` for every recorded
//!   frame (target 0 = base pivot, then each joint, the tip last);
//! - `DIR/truth_angles.csv`: `frame,time_s,q1_rad,...`, the simulated local
//!   joint angles at every frame time (dropped or not);
//! - `DIR/truth.json`: posture, the model's modes, the camera, the spec.
//!
//! Realism, each optional and off by default ([`SynthSpec::new`] is a clean
//! recording): sensor noise, optics blur, an illumination gradient, JPEG,
//! dropped frames, distractors (dark blob, faint smudge, small speck, never
//! near the arm), lab clutter (cables, a stopwatch, never near the arm),
//! vignetting, a burned-in overlay (date and time, frame counter, logo),
//! links lighter or darker than the table with round ends (a rim around
//! each disk when a link is wider than its disks), occlusions (a hand over a target for a few frames), motion
//! blur (exposure centred on the frame time) and interlacing (two fields a
//! quarter frame interval either side of the frame time). The truth is always
//! the target centres at the frame time.
//!
//! Every file is written atomically. Output is a function of the rig and the
//! spec alone: every frame's noise has its own seed, so the thread count does
//! not change a byte.
//!
//! ```no_run
//! use modecap::rig::Rig;
//! use modecap::synth::{generate, SynthSpec};
//! let rig = Rig::load("calibration/thesis-2link.toml")?;
//! let mut spec = SynthSpec::new(vec![0.0, 131.38f64.to_radians()], vec![0.05, 0.03], 4.0, 29.0);
//! spec.noise_grey = 2.0;
//! let summary = generate(&rig, &spec, std::path::Path::new("/tmp/twin"), &|_, _| {})?;
//! assert_eq!(summary.frames_written + summary.dropped_frames.len(), summary.frame_count);
//! # Ok::<(), modecap::Error>(())
//! ```

pub mod colour;
pub(crate) mod error;
pub mod lab;
pub(crate) mod noise;
pub mod overlay;
pub mod render;
pub mod scenario;

pub use error::SynthError;

use crate::camera::CameraModel;
use crate::error::{Error, Result};
use crate::files::atomic::write_atomic;
use crate::files::names;
use crate::model::modes::{modal_model, ModalModel};
use crate::model::simulate::Simulation;
use crate::output::json::write_json;
use crate::output::truth;
use crate::rig::Rig;
use image::GrayImage;
use overlay::Overlay;
use rayon::prelude::*;
use render::{Clutter, Distractor, Occluder, Palette, RenderParams, Renderer};
use scenario::{stream_seed, Scenario, Stream};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// File format of the frame images.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum FrameFormat {
    /// 8-bit grey PNG (lossless).
    #[default]
    Png,
    /// 8-bit grey BMP (the thesis's DIB files).
    Bmp,
    /// 8-bit grey TIFF.
    Tiff,
    /// Baseline JPEG at `SynthSpec::jpeg_quality` (default 90).
    Jpeg,
}

impl FrameFormat {
    pub fn extension(self) -> &'static str {
        match self {
            FrameFormat::Png => "png",
            FrameFormat::Bmp => "bmp",
            FrameFormat::Tiff => "tif",
            FrameFormat::Jpeg => "jpg",
        }
    }
}

/// Largest frame rendered (pixels): a few float copies of it stay in memory
/// per rendering thread.
pub(crate) const MAX_PIXELS: u64 = 40_000_000;

/// JPEG quality when the format is JPEG and no quality is given.
pub(crate) const DEFAULT_JPEG_QUALITY: u8 = 90;

/// What to record.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SynthSpec {
    /// The arm's motion, as the model simulates it: posture Q (rad, base
    /// first), q(0), q'(0), an optional sine torque (then free decay), an
    /// optional random torque for the whole record (not a free decay: an
    /// arm shaken by hand or driven by its motors), the duration (s), the
    /// integrator's tolerances. Its `rate_hz` is not read: the twin
    /// simulates at `fps` (and at `fps` x the motion-blur substeps).
    #[serde(flatten)]
    pub motion: Simulation,
    /// Frame k is exposed at t = k / fps.
    pub fps: f64,
    pub width_px: u32,
    pub height_px: u32,
    /// Sensor noise sigma, grey levels.
    pub noise_grey: f64,
    /// Optics blur sigma, pixels.
    pub blur_px: f64,
    /// Total fractional change of the illumination across the frame.
    pub gradient: f64,
    /// Frame file format (a JPEG quality alone also selects JPEG).
    pub format: FrameFormat,
    /// JPEG quality 1-100: selects JPEG frames whatever `format` says.
    pub jpeg_quality: Option<u8>,
    /// Probability that a frame (other than frame 0) is dropped.
    pub drop_fraction: f64,
    /// Number of distractors (cycling blob, smudge, speck).
    pub distractors: usize,
    /// Number of occlusion events (a hand over a target for 4-12 frames).
    pub occlusions: usize,
    /// Exposure time as a fraction of the frame interval (0 = no motion blur).
    pub motion_blur: f64,
    /// Interlaced analog video: even rows are a field exposed a quarter frame
    /// interval before the frame time, odd rows a quarter after.
    pub interlace: bool,
    /// Fraction of the light lost in the frame's corners (0 = none).
    pub vignetting: f64,
    /// Burn a date and time, a frame counter and a logo into every frame.
    pub overlay: bool,
    /// Number of clutter objects (cycling cable, cable, stopwatch).
    pub clutter: usize,
    pub seed: u64,
    /// Also write an MJPG AVI here (feature `opencv`).
    pub video: Option<PathBuf>,
    /// Image scale overriding the rig's `[camera]` one (px/m); with neither,
    /// the scale makes the motion fill 80 % of the frame.
    pub scale_px_per_m: Option<f64>,
    /// Grey levels of background, links and disks.
    pub palette: Palette,
    /// Draw the links (off: targets only).
    pub draw_links: bool,
    /// A camera not square to the plane (None: square, as the thesis's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tilt: Option<Tilt>,
}

/// A pinhole camera tilted from the plane's normal. It looks at the world
/// point the square camera would see at the image centre (the aim point),
/// from `distance_m` along its optical axis, with the focal length that
/// gives the square camera's scale at that distance (f = scale x distance),
/// turned by `tilt_deg` about an axis through the aim point at `axis_deg`
/// from the image x axis. At `axis_deg = 0` the top of the image is the far
/// side: lengths along the image's y axis are foreshortened by about
/// cos(tilt), and the disks are ellipses, larger near the bottom.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tilt {
    pub tilt_deg: f64,
    pub axis_deg: f64,
    pub distance_m: f64,
}

impl Tilt {
    /// A tilt about the image x axis at a metre.
    pub fn new(tilt_deg: f64) -> Tilt {
        Tilt {
            tilt_deg,
            axis_deg: 0.0,
            distance_m: 1.0,
        }
    }
}

impl SynthSpec {
    /// A clean recording (no noise, blur, gradient, drops or distractors),
    /// 640x480, seed 0, free decay from `initial_rad` at rest.
    pub fn new(posture_rad: Vec<f64>, initial_rad: Vec<f64>, duration_s: f64, fps: f64) -> Self {
        SynthSpec {
            motion: Simulation::free(posture_rad, initial_rad, duration_s, fps),
            fps,
            width_px: 640,
            height_px: 480,
            noise_grey: 0.0,
            blur_px: 0.0,
            gradient: 0.0,
            format: FrameFormat::Png,
            jpeg_quality: None,
            drop_fraction: 0.0,
            distractors: 0,
            occlusions: 0,
            motion_blur: 0.0,
            interlace: false,
            vignetting: 0.0,
            overlay: false,
            clutter: 0,
            seed: 0,
            video: None,
            scale_px_per_m: None,
            palette: Palette::default(),
            draw_links: true,
            tilt: None,
        }
    }

    /// Check every value; errors name the option.
    pub(crate) fn validate(&self) -> Result<()> {
        self.check_timing_and_size()?;
        self.check_image()?;
        self.check_events()?;
        self.check_palette()?;
        self.check_camera()?;
        let frames = self.motion.duration_s * self.fps;
        if frames > 10_000_000.0 {
            return bad("duration", format!("{frames:.0} frames is too many"));
        }
        Ok(())
    }

    /// The duration, frame rate and frame size.
    fn check_timing_and_size(&self) -> Result<()> {
        if !(self.motion.duration_s.is_finite() && self.motion.duration_s > 0.0) {
            return bad(
                "duration",
                format!("must be positive, got {} s", self.motion.duration_s),
            );
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return bad("fps", format!("must be positive, got {}", self.fps));
        }
        if !(16..=16384).contains(&self.width_px) || !(16..=16384).contains(&self.height_px) {
            return bad(
                "size",
                format!(
                    "width and height must be 16 to 16384 px, got {}x{}",
                    self.width_px, self.height_px
                ),
            );
        }
        let pixels = self.width_px as u64 * self.height_px as u64;
        if pixels > MAX_PIXELS {
            return bad(
                "size",
                format!(
                    "{}x{} is {pixels} pixels; at most {MAX_PIXELS} (8K UHD and a bit)",
                    self.width_px, self.height_px
                ),
            );
        }
        Ok(())
    }

    /// The image's noise, blur, light gradient and JPEG quality.
    fn check_image(&self) -> Result<()> {
        if !(self.noise_grey.is_finite() && self.noise_grey >= 0.0) {
            return bad(
                "noise",
                format!("must be >= 0 grey levels, got {}", self.noise_grey),
            );
        }
        if !(self.blur_px.is_finite() && (0.0..=50.0).contains(&self.blur_px)) {
            return bad("blur", format!("must be 0 to 50 px, got {}", self.blur_px));
        }
        if !(self.gradient.is_finite() && (0.0..1.9).contains(&self.gradient)) {
            return bad(
                "gradient",
                format!(
                    "must be 0 to 1.9 (a fraction of the light), got {}",
                    self.gradient
                ),
            );
        }
        if let Some(q) = self.jpeg_quality {
            if !(1..=100).contains(&q) {
                return bad("jpeg-quality", format!("must be 1 to 100, got {q}"));
            }
        }
        Ok(())
    }

    /// What happens to the recording: dropped frames, occlusions, distractors, vignetting, clutter.
    fn check_events(&self) -> Result<()> {
        if !(self.drop_fraction.is_finite() && (0.0..1.0).contains(&self.drop_fraction)) {
            return bad(
                "drop-fraction",
                format!("must be 0 to below 1, got {}", self.drop_fraction),
            );
        }
        if self.occlusions > 1000 {
            return bad(
                "occlusions",
                format!("at most 1000, got {}", self.occlusions),
            );
        }
        if self.distractors > 60 {
            return bad(
                "distractors",
                format!("at most 60, got {}", self.distractors),
            );
        }
        if !(self.vignetting.is_finite() && (0.0..0.95).contains(&self.vignetting)) {
            return bad(
                "vignetting",
                format!(
                    "must be 0 to below 0.95 (the light lost in the corners), got {}",
                    self.vignetting
                ),
            );
        }
        if self.clutter > 30 {
            return bad("clutter", format!("at most 30, got {}", self.clutter));
        }
        Ok(())
    }

    /// The scene's grey levels, link width and motion blur.
    fn check_palette(&self) -> Result<()> {
        for (name, v) in [
            ("background-grey", self.palette.background_grey),
            ("link-grey", self.palette.link_grey),
            ("disk-grey", self.palette.disk_grey),
        ] {
            if !(v.is_finite() && (0.0..=255.0).contains(&v)) {
                return bad(name, format!("must be a grey level 0 to 255, got {v}"));
            }
        }
        if !(self.palette.link_width_frac.is_finite()
            && (0.0..=4.0).contains(&self.palette.link_width_frac))
        {
            return bad(
                "link-width",
                format!(
                    "must be 0 to 4 target diameters, got {}",
                    self.palette.link_width_frac
                ),
            );
        }
        if !(self.motion_blur.is_finite() && (0.0..=1.0).contains(&self.motion_blur)) {
            return bad(
                "motion-blur",
                format!(
                    "must be 0 to 1 (a fraction of the frame interval), got {}",
                    self.motion_blur
                ),
            );
        }
        Ok(())
    }

    /// The camera's scale and tilt.
    fn check_camera(&self) -> Result<()> {
        if let Some(v) = self.scale_px_per_m {
            if !(v.is_finite() && v > 0.0) {
                return bad("pixels-per-meter", format!("must be positive, got {v}"));
            }
        }
        if let Some(t) = &self.tilt {
            if !(t.tilt_deg.is_finite() && (0.0..=70.0).contains(&t.tilt_deg)) {
                return bad(
                    "tilt",
                    format!("must be 0 to 70 degrees, got {}", t.tilt_deg),
                );
            }
            if !t.axis_deg.is_finite() {
                return bad("tilt-axis", format!("must be finite, got {}", t.axis_deg));
            }
            if !(t.distance_m.is_finite() && t.distance_m > 0.0) {
                return bad(
                    "camera-distance",
                    format!("must be positive, got {} m", t.distance_m),
                );
            }
        }
        Ok(())
    }

    /// The frame format in effect: JPEG when a quality is given.
    pub(crate) fn frame_format(&self) -> FrameFormat {
        if self.jpeg_quality.is_some() {
            FrameFormat::Jpeg
        } else {
            self.format
        }
    }

    /// File extension of the frames.
    pub(crate) fn frame_extension(&self) -> &'static str {
        self.frame_format().extension()
    }
}

/// The path of frame `frame` under `out_dir`.
pub(crate) fn frame_path(out_dir: &Path, frame: u64, extension: &str) -> PathBuf {
    names::twin_frame_path(out_dir, frame, extension)
}

/// What [`generate`] did.
#[derive(Debug, Clone, Serialize)]
pub struct SynthSummary {
    pub(crate) out_dir: PathBuf,
    /// Simulated frames (recorded + dropped).
    pub frame_count: usize,
    /// Frame files written.
    pub frames_written: usize,
    pub dropped_frames: Vec<u64>,
    pub camera: CameraModel,
    pub disk_radius_px: f64,
    /// (frame, target) pairs whose disk is not wholly inside the image: the
    /// truth still lists them, a detector cannot see them whole.
    pub targets_outside_frame: usize,
    pub distractors: Vec<Distractor>,
    pub occluders: Vec<Occluder>,
    pub video: Option<PathBuf>,
    /// The fourcc the video was written with.
    pub video_codec: Option<String>,
    /// A tilted camera: calibration marks on the plane (m) and their
    /// images (px), for `[camera] plane_points_m` / `plane_points_px`.
    pub plane_marks: Option<scenario::PlaneMarks>,
}

impl SynthSummary {
    /// What `modecap synth` says on standard error when done: the frames
    /// written (of `width_px` x `height_px`) and the camera, the video, a
    /// tilted camera's plane calibration marks for the rig, and a warning
    /// when target disks fall outside the image. The twin sits above the
    /// output layer, so its summary renders itself here.
    pub fn text(&self, width_px: u32, height_px: u32) -> String {
        use std::fmt::Write as _;
        let mut t = String::new();
        let _ = writeln!(
            t,
            "wrote {} frames ({} dropped) of {}x{} to {}; camera {:.3} px/m, origin ({:.2}, {:.2}) px, rotation {:.3} deg; target diameter {:.2} px",
            self.frames_written,
            self.dropped_frames.len(),
            width_px,
            height_px,
            self.out_dir.join("frames").display(),
            self.camera.scale_px_per_m,
            self.camera.origin_px[0],
            self.camera.origin_px[1],
            self.camera.rotation_rad.to_degrees(),
            2.0 * self.disk_radius_px,
        );
        if let Some(v) = &self.video {
            let _ = writeln!(
                t,
                "wrote the video {} ({})",
                v.display(),
                self.video_codec.as_deref().unwrap_or("?")
            );
        }
        if let Some(marks) = &self.plane_marks {
            let (m, px) = (&marks.points_m, &marks.points_px);
            let list = |v: &[[f64; 2]], digits: usize| {
                v.iter()
                    .map(|p| format!("[{:.digits$}, {:.digits$}]", p[0], p[1]))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            let _ = writeln!(
                t,
                "tilted camera: plane calibration marks for the rig's [camera] section:\n  plane_points_px = [{}]\n  plane_points_m = [{}]",
                list(px, 3),
                list(m, 6)
            );
        }
        if self.targets_outside_frame > 0 {
            let _ = writeln!(
                t,
                "warning: {} target disks (frame x target) are not wholly inside the image",
                self.targets_outside_frame
            );
        }
        t
    }
}

#[derive(Serialize)]
struct TruthJson<'a> {
    generator: String,
    conventions: &'static str,
    rig_name: &'a str,
    rig_path: &'a Path,
    arm: &'a crate::model::Arm,
    posture_rad: &'a [f64],
    posture_deg: Vec<f64>,
    /// The linearised model at the posture: M, K, C, natural frequencies,
    /// damping ratios and mass-normalised shapes.
    model: &'a ModalModel,
    camera: &'a CameraModel,
    width_px: u32,
    height_px: u32,
    target_count: usize,
    target_diameter_px: f64,
    frame_count: usize,
    frames_pattern: String,
    dropped_frames: &'a [u64],
    targets_outside_frame: usize,
    gradient_angle_rad: f64,
    distractors: &'a [Distractor],
    clutter: &'a [Clutter],
    overlay: Option<&'a Overlay>,
    occluders: &'a [Occluder],
    motion_blur_samples: usize,
    /// A tilted camera: the plane -> image homography, and calibration
    /// marks (plane points and their images) for a rig's `[camera]
    /// plane_points_m` / `plane_points_px`.
    #[serde(skip_serializing_if = "Option::is_none")]
    plane_homography: Option<&'a crate::camera::Homography>,
    #[serde(skip_serializing_if = "Option::is_none")]
    plane_points_m: Option<&'a [[f64; 2]]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    plane_points_px: Option<&'a [[f64; 2]]>,
    video: Option<&'a Path>,
    /// The fourcc the video was written with (MJPG, avc1, mp4v).
    video_codec: Option<&'a str>,
    spec: &'a SynthSpec,
}

const CONVENTIONS: &str = "pixel centres at integer coordinates, pixel (0,0) covers [-0.5,0.5)^2, \
x right, y down in the image; world metres, x right, y up as seen from the camera; \
target 0 = base pivot, then each joint, the tip last; q = local relative joint angles about the posture";

/// Frames rendered together: bounds memory while keeping the video in order.
const CHUNK_FRAMES: usize = 64;

/// A [`SynthSpec`] value out of range, naming the option.
fn bad(name: &str, msg: String) -> Result<()> {
    Err(SynthError::Spec {
        option: name.to_string(),
        message: msg,
    }
    .into())
}

/// Generate a recording into `out_dir`. `progress(done, total)` is called
/// after every rendered frame, from any thread. Cancellable (a
/// [`crate::progress::Cancel`] current on the calling thread): the run
/// stops within a chunk of frames and returns [`Error::Cancelled`], having
/// written no `truth.json` and no video.
pub fn generate(
    rig: &Rig,
    spec: &SynthSpec,
    out_dir: &Path,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<SynthSummary> {
    let sc = scenario::build(rig, spec)?;
    let arm = rig.arm()?;
    let modes = modal_model(arm, &spec.motion.posture_rad)?;
    #[cfg(not(feature = "opencv"))]
    if let Some(v) = &spec.video {
        return Err(Error::input(
            v,
            "writing a video needs the `opencv` feature (this build has none)",
        ));
    }
    let frames_dir = out_dir.join(names::FRAMES_DIR);
    std::fs::create_dir_all(&frames_dir).map_err(|e| Error::io(&frames_dir, e))?;
    let video_codec = render_frames(spec, &sc, out_dir, progress)?;

    write_truth(spec, &sc, out_dir)?;
    write_truth_json(rig, spec, &sc, &modes, video_codec.as_deref(), out_dir)?;

    Ok(SynthSummary {
        out_dir: out_dir.to_path_buf(),
        frame_count: sc.targets_px.len(),
        frames_written: sc.targets_px.len() - sc.dropped.len(),
        dropped_frames: sc.dropped.clone(),
        camera: sc.camera,
        disk_radius_px: sc.disk_radius_px,
        targets_outside_frame: sc.targets_outside_frame,
        distractors: sc.distractors.clone(),
        occluders: sc.occluders.clone(),
        video: spec.video.clone(),
        video_codec,
        plane_marks: sc.plane_marks.clone(),
    })
}

/// Render every frame of `sc` into `out_dir`'s frames folder (atomically,
/// in parallel chunks of [`CHUNK_FRAMES`]) and into the spec's video if it
/// names one: a dropped frame is absent from the folder and repeats the
/// previous frame in the video. Returns the video's codec. Stops with
/// [`Error::Cancelled`] when the caller's cancel token is set.
fn render_frames(
    spec: &SynthSpec,
    sc: &Scenario,
    out_dir: &Path,
    progress: &(dyn Fn(u64, u64) + Sync),
) -> Result<Option<String>> {
    let renderer = renderer_for(spec, sc);

    let total = sc.targets_px.len();
    let dropped: std::collections::HashSet<u64> = sc.dropped.iter().copied().collect();
    let ext = spec.frame_extension();
    let done = AtomicU64::new(0);
    #[cfg(feature = "opencv")]
    let mut video = match &spec.video {
        Some(p) => Some(video::Video::create(
            p,
            spec.fps,
            spec.width_px,
            spec.height_px,
        )?),
        None => None,
    };
    #[cfg(feature = "opencv")]
    let mut last_video_frame: Option<GrayImage> = None;

    // the caller's cancel token, read by the rendering threads too
    let cancel = crate::progress::Cancel::current().unwrap_or_default();
    for start in (0..total).step_by(CHUNK_FRAMES) {
        if cancel.is_cancelled() {
            // frames so far are on disk, but no truth.json: not a twin
            return Err(Error::Cancelled);
        }
        let end = (start + CHUNK_FRAMES).min(total);
        let keep_images = spec.video.is_some();
        let rendered: Vec<Result<Option<GrayImage>>> = (start..end)
            .into_par_iter()
            .map(|k| {
                let frame = k as u64;
                if cancel.is_cancelled() {
                    return Ok(None);
                }
                if dropped.contains(&frame) {
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1, total as u64);
                    return Ok(None);
                }
                let img = render_frame(&renderer, sc, k, spec.seed);
                let path = frame_path(out_dir, frame, ext);
                let bytes = encode(&img, spec, &path)?;
                write_atomic(&path, &bytes)?;
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total as u64);
                Ok(if keep_images { Some(img) } else { None })
            })
            .collect();
        #[cfg(feature = "opencv")]
        append_to_video(video.as_mut(), &mut last_video_frame, rendered)?;
        #[cfg(not(feature = "opencv"))]
        for r in rendered {
            r?;
        }
    }
    if cancel.is_cancelled() {
        return Err(Error::Cancelled);
    }
    #[allow(unused_mut)]
    let mut video_codec: Option<String> = None;
    #[cfg(feature = "opencv")]
    if let Some(v) = video {
        video_codec = Some(v.codec.clone());
        v.finish()?;
    }
    Ok(video_codec)
}

/// Append a chunk's rendered frames to the video (if one is written): a
/// dropped frame repeats the previous one (frame 0 is never dropped).
/// The chunk's first error is returned.
#[cfg(feature = "opencv")]
fn append_to_video(
    mut video: Option<&mut video::Video>,
    last_video_frame: &mut Option<GrayImage>,
    rendered: Vec<Result<Option<GrayImage>>>,
) -> Result<()> {
    for r in rendered {
        let img = r?;
        if let Some(v) = video.as_mut() {
            if let Some(img) = img {
                *last_video_frame = Some(img);
            }
            if let Some(img) = last_video_frame.as_ref() {
                v.write(img)?;
            }
        }
    }
    Ok(())
}

/// Write the twin's `truth.json`: the arm, its posture and modal model,
/// the camera, the scene's extras and the spec, for the tests and the
/// accuracy scripts to hold a measurement against.
fn write_truth_json(
    rig: &Rig,
    spec: &SynthSpec,
    sc: &Scenario,
    modes: &ModalModel,
    video_codec: Option<&str>,
    out_dir: &Path,
) -> Result<()> {
    let json = TruthJson {
        generator: format!("modecap {} synth", env!("CARGO_PKG_VERSION")),
        conventions: CONVENTIONS,
        rig_name: &rig.name,
        rig_path: &rig.path,
        arm: rig.arm()?,
        posture_rad: &spec.motion.posture_rad,
        posture_deg: spec
            .motion
            .posture_rad
            .iter()
            .map(|v| v.to_degrees())
            .collect(),
        model: modes,
        camera: &sc.camera,
        width_px: spec.width_px,
        height_px: spec.height_px,
        target_count: rig.arm()?.dof() + 1,
        target_diameter_px: 2.0 * sc.disk_radius_px,
        frame_count: sc.targets_px.len(),
        frames_pattern: names::twin_frames_pattern(spec.frame_extension()),
        dropped_frames: &sc.dropped,
        targets_outside_frame: sc.targets_outside_frame,
        gradient_angle_rad: sc.gradient_angle_rad,
        distractors: &sc.distractors,
        clutter: &sc.clutter,
        overlay: sc.overlay.as_ref(),
        occluders: &sc.occluders,
        motion_blur_samples: 2 * sc.exposure_half_substeps + 1,
        plane_homography: sc.projection.as_ref().map(|p| &p.homography),
        plane_points_m: sc.plane_marks.as_ref().map(|m| m.points_m.as_slice()),
        plane_points_px: sc.plane_marks.as_ref().map(|m| m.points_px.as_slice()),
        video: spec.video.as_deref(),
        video_codec,
        spec,
    };
    write_json(&out_dir.join(names::TRUTH_JSON), &json, false)
}

/// The renderer of a scenario (its static scene precomputed).
pub fn renderer_for(spec: &SynthSpec, sc: &Scenario) -> Renderer {
    let r = Renderer::new(RenderParams {
        width_px: spec.width_px,
        height_px: spec.height_px,
        disk_radius_px: sc.disk_radius_px,
        palette: spec.palette,
        draw_links: spec.draw_links,
        gradient: spec.gradient,
        gradient_angle_rad: sc.gradient_angle_rad,
        blur_px: spec.blur_px,
        noise_grey: spec.noise_grey,
        distractors: sc.distractors.clone(),
        vignetting: spec.vignetting,
        clutter: sc.clutter.clone(),
    });
    match sc.projection {
        Some(p) => r.with_projection(p),
        None => r,
    }
}

/// Render frame `k` of a scenario (noise seeded by the spec's seed and
/// `k`), with its overlay burned in.
pub fn render_frame(renderer: &Renderer, sc: &Scenario, k: usize, seed: u64) -> GrayImage {
    let occluders = sc.occluders_at(k);
    let mut img = if sc.interlace {
        let q = (scenario::MOTION_SUBSTEPS / 4) as i64;
        renderer.render_interlaced(
            &sc.exposure_poses_at(k, -q),
            &sc.exposure_poses_at(k, q),
            &occluders,
            stream_seed(seed, Stream::Noise, k as u64),
        )
    } else {
        let poses = sc.exposure_poses(k);
        renderer.render_with(
            &poses,
            &occluders,
            stream_seed(seed, Stream::Noise, k as u64),
        )
    };
    if let Some(o) = &sc.overlay {
        let t = sc.response.time_s.get(k).copied().unwrap_or(k as f64);
        o.draw(&mut img, k as u64, t);
    }
    img
}

fn encode(img: &GrayImage, spec: &SynthSpec, path: &Path) -> Result<Vec<u8>> {
    use image::codecs::{bmp::BmpEncoder, jpeg::JpegEncoder, png::PngEncoder, tiff::TiffEncoder};
    let mut bytes = Vec::new();
    let r = match spec.frame_format() {
        FrameFormat::Jpeg => {
            let q = spec.jpeg_quality.unwrap_or(DEFAULT_JPEG_QUALITY);
            JpegEncoder::new_with_quality(&mut bytes, q).encode_image(img)
        }
        FrameFormat::Png => img.write_with_encoder(PngEncoder::new(&mut bytes)),
        FrameFormat::Bmp => img.write_with_encoder(BmpEncoder::new(&mut bytes)),
        FrameFormat::Tiff => {
            img.write_with_encoder(TiffEncoder::new(std::io::Cursor::new(&mut bytes)))
        }
    };
    r.map_err(|e| Error::input(path, format!("encoding failed: {e}")))?;
    Ok(bytes)
}

fn write_truth(spec: &SynthSpec, sc: &Scenario, out_dir: &Path) -> Result<()> {
    let dropped: std::collections::HashSet<u64> = sc.dropped.iter().copied().collect();
    let resp = &sc.response;
    let time_of = |k: usize| resp.time_s.get(k).copied().unwrap_or(k as f64 / spec.fps);
    let recorded = || (0..sc.targets_px.len()).filter(|&k| !dropped.contains(&(k as u64)));
    truth::write_truth_csv(
        &out_dir.join(names::TRUTH_CSV),
        recorded().map(|k| truth::TruthFrame {
            frame: k as u64,
            time_s: time_of(k),
            targets_px: &sc.targets_px[k],
        }),
    )?;
    truth::write_timestamps_csv(
        &out_dir.join(names::TIMESTAMPS_CSV),
        recorded().map(|k| (k as u64, time_of(k))),
    )?;
    truth::write_truth_angles_csv(
        &out_dir.join(names::TRUTH_ANGLES_CSV),
        &resp.time_s,
        &resp.q_rad,
        spec.motion.posture_rad.len(),
    )
}

#[cfg(feature = "opencv")]
mod video {
    use crate::error::{Error, Result};
    use image::GrayImage;
    use opencv::core::{Mat, Size};
    use opencv::prelude::*;
    use opencv::{imgproc, videoio};
    use std::path::{Path, PathBuf};

    /// A video written under a temporary name and renamed when finished.
    pub(crate) struct Video {
        writer: videoio::VideoWriter,
        /// The fourcc in use.
        pub(crate) codec: String,
        tmp: PathBuf,
        path: PathBuf,
        bgr: Mat,
    }

    fn cv(path: &Path, e: opencv::Error) -> Error {
        Error::input(path, format!("opencv: {e}"))
    }

    /// Codecs to try for a file extension, best first.
    fn codecs_for(path: &Path) -> Result<(String, &'static [[char; 4]])> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        let c: &'static [[char; 4]] = match ext.as_str() {
            "avi" | "mkv" => &[['M', 'J', 'P', 'G']],
            "mp4" | "mov" | "m4v" => &[['a', 'v', 'c', '1'], ['m', 'p', '4', 'v']],
            _ => {
                return Err(Error::input(
                    path,
                    "unknown video extension: use .avi or .mkv (MJPG), .mp4 or .mov (H.264, else MPEG-4)",
                ))
            }
        };
        Ok((ext, c))
    }

    impl Video {
        pub(crate) fn create(path: &Path, fps: f64, w: u32, h: u32) -> Result<Video> {
            let (ext, codecs) = codecs_for(path)?;
            if let Some(dir) = path.parent() {
                if !dir.as_os_str().is_empty() {
                    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
                }
            }
            let name = path
                .file_name()
                .map(|f| f.to_string_lossy().into_owned())
                .unwrap_or_else(|| "video".into());
            let tmp = path.with_file_name(format!(".{name}.tmp-{}.{ext}", std::process::id()));
            for c in codecs {
                let fourcc = videoio::VideoWriter::fourcc(c[0], c[1], c[2], c[3])
                    .map_err(|e| cv(path, e))?;
                // a codec the backend lacks fails to open: try the next one
                let writer = videoio::VideoWriter::new(
                    tmp.as_os_str(),
                    fourcc,
                    fps,
                    Size::new(w as i32, h as i32),
                    true,
                );
                if let Ok(mut writer) = writer {
                    if writer.is_opened().unwrap_or(false) {
                        let _ = writer.set(videoio::VIDEOWRITER_PROP_QUALITY, 90.0);
                        return Ok(Video {
                            writer,
                            codec: c.iter().collect(),
                            tmp,
                            path: path.to_path_buf(),
                            bgr: Mat::default(),
                        });
                    }
                }
                let _ = std::fs::remove_file(&tmp);
            }
            Err(Error::input(
                path,
                format!("opencv could not open a video writer for .{ext}"),
            ))
        }

        pub(crate) fn write(&mut self, img: &GrayImage) -> Result<()> {
            let grey =
                Mat::new_rows_cols_with_data(img.height() as i32, img.width() as i32, img.as_raw())
                    .map_err(|e| cv(&self.path, e))?;
            imgproc::cvt_color(&grey, &mut self.bgr, imgproc::COLOR_GRAY2BGR, 0)
                .map_err(|e| cv(&self.path, e))?;
            self.writer.write(&self.bgr).map_err(|e| cv(&self.path, e))
        }

        pub(crate) fn finish(mut self) -> Result<()> {
            self.writer.release().map_err(|e| cv(&self.path, e))?;
            let f = std::fs::File::open(&self.tmp).map_err(|e| Error::io(&self.tmp, e))?;
            f.sync_all().map_err(|e| Error::io(&self.tmp, e))?;
            std::fs::rename(&self.tmp, &self.path).map_err(|e| {
                let _ = std::fs::remove_file(&self.tmp);
                Error::io(&self.path, e)
            })
        }
    }

    impl Drop for Video {
        fn drop(&mut self) {
            let _ = self.writer.release();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
