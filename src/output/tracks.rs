//! `tracks.csv`: `frame,time_s,target,x_px,y_px[,x_m,y_m],flag`, one row per
//! frame and target (empty coordinates when missing). With a camera model
//! the world coordinates are added, after undistorting through the lens
//! when given.

use super::angles::PostureReport;
use crate::camera::{HomographyFit, LensModel, PlaneMap};
use crate::error::Result;
use crate::files::atomic::write_atomic_with;
use crate::track::Tracks;
use std::io::Write;
use std::path::Path;

/// Write `tracks.csv` atomically to `path`.
pub fn write_tracks(
    path: &Path,
    tracks: &Tracks,
    camera: Option<&PlaneMap>,
    lens: Option<&LensModel>,
) -> Result<()> {
    write_atomic_with(path, |w| {
        write!(w, "frame,time_s,target,x_px,y_px")?;
        if camera.is_some() {
            write!(w, ",x_m,y_m")?;
        }
        writeln!(w, ",flag")?;
        for (k, (&frame, &t)) in tracks.frames.iter().zip(&tracks.times_s).enumerate() {
            for (id, track) in tracks.points.iter().enumerate() {
                let p = track[k];
                write!(w, "{frame},{t:.6},{id},")?;
                match p.position_px() {
                    Some(xy) => write!(w, "{:.6},{:.6}", xy[0], xy[1])?,
                    None => write!(w, ",")?,
                }
                if let Some(cam) = camera {
                    match p.position_px() {
                        Some(xy) => {
                            let u = lens.map_or(xy, |l| l.undistort_px(xy));
                            let m = cam.image_to_world(u);
                            write!(w, ",{:.9},{:.9}", m[0], m[1])?;
                        }
                        None => write!(w, ",,")?,
                    }
                }
                writeln!(w, ",{}", p.flag.as_str())?;
            }
        }
        Ok(())
    })
}

/// What `modecap track` says on standard error when done, one line: the
/// frames (`frames_skipped` of them skipped), the targets and how their
/// points were found; with an arm its `posture` (deg, to 0.001), the link
/// length spread (px, to 0.0001) and the frames with a link-length jump;
/// the `debug_frames` written; the plane calibration's fit; the wall time
/// `elapsed_s` and the output directory `out`.
pub fn track_text(
    tracks: &Tracks,
    frames_skipped: u64,
    posture: Option<&PostureReport>,
    debug_frames: Option<u64>,
    plane_fit: Option<&HomographyFit>,
    elapsed_s: f64,
    out: &Path,
) -> String {
    let counts = tracks.flag_counts();
    let mut s = format!(
        "track: {} frames ({} skipped), {} targets; points measured {}, interpolated {}, missing {}",
        tracks.frame_count(),
        frames_skipped,
        tracks.target_count(),
        counts.measured,
        counts.bridged,
        counts.missing
    );
    if let Some(report) = posture {
        s.push_str(&format!(
            "; posture {:?} deg; link length spread {:?} px; {} frames with a link-length jump",
            report
                .posture_deg
                .iter()
                .map(|q| (q * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>(),
            report
                .link_length_spread_px
                .iter()
                .map(|s| (s * 10000.0).round() / 10000.0)
                .collect::<Vec<_>>(),
            report.link_length_jump_frames.len()
        ));
    }
    if let Some(n) = debug_frames {
        s.push_str(&format!("; {n} debug frames"));
    }
    if let Some(f) = plane_fit {
        s.push_str(&format!(
            "; plane calibration: {} points, residual {:.3} px RMS ({:.3} max)",
            f.points, f.rms_px, f.max_px
        ));
    }
    s.push_str(&format!(" ({elapsed_s:.1} s) -> {}\n", out.display()));
    s
}
