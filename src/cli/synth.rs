//! `modecap synth ...`: a synthetic lab recording with exact truth.

use super::common::MotionArgs;
use anyhow::Context;
use clap::Args;
use modecap::synth::colour::{parse_colour, write_colour_frames, ColourScene};
use modecap::synth::{generate, FrameFormat, SynthSpec};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The motion (the rig's [camera] and [targets] are used when present).
    #[command(flatten)]
    pub motion: MotionArgs,
    /// Frame rate; frame k is exposed at t = k / F (default: the rig's [camera] fps).
    #[arg(long)]
    pub fps: Option<f64>,
    /// Frame size WxH in pixels.
    #[arg(long, default_value = "640x480")]
    pub size: String,
    /// Sensor noise sigma, grey levels.
    #[arg(long, default_value_t = 0.0)]
    pub noise: f64,
    /// Optics blur (Gaussian sigma), pixels.
    #[arg(long, default_value_t = 0.0)]
    pub blur: f64,
    /// Illumination gradient: total fractional change of the light across the frame.
    #[arg(long, default_value_t = 0.0)]
    pub gradient: f64,
    /// Frame file format: png, bmp (the thesis's DIB), tif or jpg.
    #[arg(long, default_value = "png")]
    pub format: String,
    /// JPEG quality 1-100 (implies --format jpg; default 90 for jpg).
    #[arg(long)]
    pub jpeg_quality: Option<u8>,
    /// Probability that a frame is dropped (never frame 0).
    #[arg(long, default_value_t = 0.0)]
    pub drop_fraction: f64,
    /// Distractors that are not targets (cycling: dark blob, faint smudge, small speck).
    #[arg(long, default_value_t = 0)]
    pub distractors: usize,
    /// Occlusion events: a hand hides a target for 4-12 frames (listed in truth.json).
    #[arg(long, default_value_t = 0)]
    pub occlusions: usize,
    /// Motion blur: exposure as a fraction of the frame interval (0 = none).
    #[arg(long, default_value_t = 0.0)]
    pub motion_blur: f64,
    /// Interlaced analog video: even rows a field a quarter frame interval
    /// before the frame time, odd rows a quarter after (combing on motion).
    #[arg(long)]
    pub interlace: bool,
    /// Draw the targets only, without link bars.
    #[arg(long)]
    pub no_links: bool,
    /// Grey level of the table (background), 0-255 [default: 200].
    #[arg(long)]
    pub background_grey: Option<f32>,
    /// Grey level of the links, 0-255 [default: 150].
    #[arg(long)]
    pub link_grey: Option<f32>,
    /// Grey level of the target disks, 0-255 [default: 30].
    #[arg(long)]
    pub disk_grey: Option<f32>,
    /// Link width in target diameters; above 1 the links have round ends,
    /// a rim of the link's grey around every disk [default: 0.45].
    #[arg(long)]
    pub link_width: Option<f64>,
    /// Coloured targets, one colour per target, base pivot first: names
    /// (red, orange, yellow, green, cyan, blue, purple, magenta) or
    /// #rrggbb, e.g. `blue,red,green`. The frames are then RGB PNGs of the
    /// same motion and truth: neutral links (--link-grey, default 215)
    /// over a neutral table (--background-grey, default 25), sharp, for a
    /// square camera.
    #[arg(long, value_delimiter = ',')]
    pub colors: Option<Vec<String>>,
    /// Vignetting: the fraction of the light lost in the frame's corners.
    #[arg(long, default_value_t = 0.0)]
    pub vignetting: f64,
    /// Burn a date and time, a frame counter and a logo into every frame
    /// (white with a black outline, in two corners).
    #[arg(long)]
    pub overlay: bool,
    /// Lab clutter that is not a target (cycling: cable, cable, stopwatch), away from the arm.
    #[arg(long, default_value_t = 0)]
    pub clutter: usize,
    /// Image scale, px/m (default: the rig's [camera] pixels_per_meter; with
    /// none, the motion fills 80 % of the frame).
    #[arg(long)]
    pub pixels_per_meter: Option<f64>,
    /// A camera not square to the plane: tilted by this many degrees from
    /// the plane's normal (0-70), looking at the point the square view has
    /// at the image centre; the top of the image is the far side. truth.json
    /// gives the plane -> image homography and calibration marks for a
    /// rig's `[camera] plane_points_px` / `plane_points_m`.
    #[arg(long)]
    pub tilt_deg: Option<f64>,
    /// With --tilt-deg: the axis the camera turns about, degrees from the
    /// image x axis.
    #[arg(long, default_value_t = 0.0)]
    pub tilt_axis_deg: f64,
    /// With --tilt-deg: the camera's distance from the point it looks at, m
    /// (the focal length keeps the scale there: f = scale x distance).
    #[arg(long, default_value_t = 1.0)]
    pub camera_distance_m: f64,
    /// Seed of everything random (noise, drops, distractors, occlusions,
    /// gradient direction): the same seed gives the same bytes.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Rendering threads (default: all cores); the output does not depend on it.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also write a video: .avi/.mkv (MJPG) or .mp4/.mov (H.264, else MPEG-4);
    /// a dropped frame repeats the previous one.
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// Output directory (frames/, truth.csv, truth_angles.csv, timestamps.csv, truth.json).
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_size(s: &str) -> anyhow::Result<(u32, u32)> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .with_context(|| format!("--size {s}: expected WxH, e.g. 640x480"))?;
    let w: u32 = w
        .trim()
        .parse()
        .with_context(|| format!("--size {s}: bad width"))?;
    let h: u32 = h
        .trim()
        .parse()
        .with_context(|| format!("--size {s}: bad height"))?;
    Ok((w, h))
}

/// With `--colors`: the colours (one per target) and the scene's greys;
/// refused with the options the colour frames do not render.
fn colour_setup(
    a: &SynthArgs,
    rig: &modecap::rig::Rig,
) -> anyhow::Result<Option<(Vec<[u8; 3]>, ColourScene)>> {
    let Some(names) = &a.colors else {
        return Ok(None);
    };
    let colours = names
        .iter()
        .map(|n| parse_colour(n).with_context(|| format!("--colors {}", names.join(","))))
        .collect::<anyhow::Result<Vec<_>>>()?;
    if let Ok(arm) = rig.arm() {
        if colours.len() != arm.links.len() + 1 {
            anyhow::bail!(
                "--colors {}: {} colours for the {} targets of a {}-link arm (one per target, base pivot first)",
                names.join(","),
                colours.len(),
                arm.links.len() + 1,
                arm.links.len()
            );
        }
    }
    let refused = [
        (a.video.is_some(), "--video"),
        (a.tilt_deg.is_some(), "--tilt-deg"),
        (a.motion_blur > 0.0, "--motion-blur"),
        (a.interlace, "--interlace"),
        (a.distractors > 0, "--distractors"),
        (a.occlusions > 0, "--occlusions"),
        (a.clutter > 0, "--clutter"),
        (a.overlay, "--overlay"),
        (a.vignetting != 0.0, "--vignetting"),
        (a.gradient != 0.0, "--gradient"),
        (a.no_links, "--no-links"),
        (a.disk_grey.is_some(), "--disk-grey"),
        (a.jpeg_quality.is_some(), "--jpeg-quality"),
        (!a.format.eq_ignore_ascii_case("png"), "--format"),
    ];
    if let Some((_, flag)) = refused.iter().find(|(on, _)| *on) {
        anyhow::bail!(
            "--colors renders sharp RGB PNG frames of a square camera (links and table only): it cannot go with {flag}"
        );
    }
    let d = ColourScene::default();
    let scene = ColourScene {
        background_grey: a.background_grey.unwrap_or(d.background_grey),
        link_grey: a.link_grey.unwrap_or(d.link_grey),
        link_width_frac: a.link_width.unwrap_or(d.link_width_frac),
    };
    Ok(Some((colours, scene)))
}

pub fn run(a: SynthArgs) -> anyhow::Result<i32> {
    let m = a.motion.resolve()?;
    let rig = m.rig;
    let fps = match a.fps.or(rig.camera.as_ref().and_then(|c| c.fps)) {
        Some(f) => f,
        None => anyhow::bail!("--fps is needed (the rig's [camera] gives no fps)"),
    };
    let (w, h) = parse_size(&a.size)?;
    let mut spec = SynthSpec::new(m.posture_rad, m.initial_rad, a.motion.duration_s, fps);
    spec.motion.initial_rad_s = m.initial_rad_s;
    spec.motion.torque = m.torque;
    spec.motion.random_torque = m.random_torque;
    spec.width_px = w;
    spec.height_px = h;
    scene_from_args(&a, &mut spec)?;

    let colours = colour_setup(&a, &rig)?;

    let bar = rendering_bar();
    let progress = |done: u64, total: u64| {
        if bar.length() != Some(total) {
            bar.set_length(total);
        }
        bar.set_position(bar.position().max(done));
    };
    let s = match a.threads {
        Some(0) => anyhow::bail!("--threads must be at least 1"),
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .context("cannot start the rendering threads")?
            .install(|| generate(&rig, &spec, &a.out, &progress)),
        None => generate(&rig, &spec, &a.out, &progress),
    }
    .context("synth failed")?;
    if let Some((colours, scene)) = &colours {
        write_colour_frames(&rig, &spec, colours, *scene, &a.out)
            .context("synth failed: the colour frames")?;
    }
    bar.finish_and_clear();
    eprint!("{}", s.text(w, h));
    Ok(0)
}

/// The scene's look and the recording's imperfections from the arguments.
fn scene_from_args(a: &SynthArgs, spec: &mut SynthSpec) -> anyhow::Result<()> {
    spec.noise_grey = a.noise;
    spec.blur_px = a.blur;
    spec.gradient = a.gradient;
    spec.jpeg_quality = a.jpeg_quality;
    spec.format = match a.format.to_ascii_lowercase().as_str() {
        "png" => FrameFormat::Png,
        "bmp" | "dib" => FrameFormat::Bmp,
        "tif" | "tiff" => FrameFormat::Tiff,
        "jpg" | "jpeg" => FrameFormat::Jpeg,
        f => anyhow::bail!("--format {f}: use png, bmp, tif or jpg"),
    };
    if a.jpeg_quality.is_some() && spec.format != FrameFormat::Jpeg && a.format != "png" {
        anyhow::bail!(
            "--jpeg-quality writes JPEG frames; it cannot go with --format {}",
            a.format
        );
    }
    spec.drop_fraction = a.drop_fraction;
    spec.distractors = a.distractors;
    spec.occlusions = a.occlusions;
    spec.motion_blur = a.motion_blur;
    spec.interlace = a.interlace;
    spec.draw_links = !a.no_links;
    let p = &mut spec.palette;
    p.background_grey = a.background_grey.unwrap_or(p.background_grey);
    p.link_grey = a.link_grey.unwrap_or(p.link_grey);
    p.disk_grey = a.disk_grey.unwrap_or(p.disk_grey);
    p.link_width_frac = a.link_width.unwrap_or(p.link_width_frac);
    spec.vignetting = a.vignetting;
    spec.overlay = a.overlay;
    spec.clutter = a.clutter;
    spec.seed = a.seed;
    spec.scale_px_per_m = a.pixels_per_meter;
    spec.video = a.video.clone();
    spec.tilt = a.tilt_deg.map(|t| modecap::synth::Tilt {
        tilt_deg: t,
        axis_deg: a.tilt_axis_deg,
        distance_m: a.camera_distance_m,
    });
    Ok(())
}

/// The rendering's progress bar on a terminal, else a hidden one.
fn rendering_bar() -> indicatif::ProgressBar {
    if std::io::stderr().is_terminal() {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} frames ({per_sec}, {eta})",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
            .progress_chars("=> "),
        );
        b.set_message("rendering");
        b
    } else {
        indicatif::ProgressBar::hidden()
    }
}
