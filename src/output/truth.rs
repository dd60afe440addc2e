//! The digital twin's truth files (`modecap synth`): `truth.csv` (true
//! target positions), `timestamps.csv` (a `frame,time_s` sidecar of the
//! recorded frames) and `truth_angles.csv` (true joint angles of every
//! simulated frame). Plain data in, so that the twin, which writes them,
//! does not depend on anything above it. Numbers are written in full
//! (shortest round-trip form): they are the truth.

use crate::error::Result;
use crate::files::atomic::write_atomic_with;
use std::io::Write;
use std::path::Path;

/// One recorded frame of the twin: its number, time and true target
/// positions (px, base first).
pub(crate) struct TruthFrame<'a> {
    pub(crate) frame: u64,
    pub(crate) time_s: f64,
    pub(crate) targets_px: &'a [[f64; 2]],
}

/// Write `truth.csv`: `frame,time_s,target,x_px,y_px`.
pub(crate) fn write_truth_csv<'a>(
    path: &Path,
    frames: impl IntoIterator<Item = TruthFrame<'a>>,
) -> Result<()> {
    write_atomic_with(path, |w| {
        writeln!(w, "frame,time_s,target,x_px,y_px")?;
        for f in frames {
            for (j, p) in f.targets_px.iter().enumerate() {
                writeln!(w, "{},{},{j},{},{}", f.frame, f.time_s, p[0], p[1])?;
            }
        }
        Ok(())
    })
}

/// Write `timestamps.csv`: `frame,time_s`.
pub(crate) fn write_timestamps_csv(
    path: &Path,
    rows: impl IntoIterator<Item = (u64, f64)>,
) -> Result<()> {
    write_atomic_with(path, |w| {
        writeln!(w, "frame,time_s")?;
        for (k, t) in rows {
            writeln!(w, "{k},{t}")?;
        }
        Ok(())
    })
}

/// Write `truth_angles.csv`: `frame,time_s,q1_rad,...` for frames 0, 1, ...
pub(crate) fn write_truth_angles_csv(
    path: &Path,
    time_s: &[f64],
    q_rad: &[Vec<f64>],
    joints: usize,
) -> Result<()> {
    write_atomic_with(path, |w| {
        write!(w, "frame,time_s")?;
        for i in 1..=joints {
            write!(w, ",q{i}_rad")?;
        }
        writeln!(w)?;
        for (k, (t, q)) in time_s.iter().zip(q_rad).enumerate() {
            write!(w, "{k},{t}")?;
            for v in q {
                write!(w, ",{v}")?;
            }
            writeln!(w)?;
        }
        Ok(())
    })
}
