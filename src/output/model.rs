//! What `modecap model` writes and prints: the modes at a posture and the
//! decoupling postures as text, the sweep's CSV and its plot, the
//! simulated response's CSV. The command line only parses its arguments,
//! calls the model and hands the result here.

use crate::error::Result;
use crate::files::atomic::{write_atomic, write_atomic_with};
use crate::model::decouple::Decoupling;
use crate::model::modes::ModalModel;
use crate::model::simulate::Response;
use crate::model::sweep::SweepRow;
use crate::report::plots::{LinePlot, Series};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// `model modes --json`: the modal model pretty-printed, with a final
/// newline.
pub fn modes_json_text(mm: &ModalModel) -> Result<String> {
    let mut s = super::json::json_text(mm, "model modes --json")?;
    s.push('\n');
    Ok(s)
}

/// `model decouple --json`: the decoupling postures pretty-printed, with a
/// final newline.
pub fn decouple_json_text(d: &Decoupling) -> Result<String> {
    let mut s = super::json::json_text(d, "model decouple --json")?;
    s.push('\n');
    Ok(s)
}

/// What `model sweep` says on standard error when done: the rows written to
/// `csv` and the plot `svg`.
pub fn sweep_written_text(rows: usize, csv: &Path, svg: &Path) -> String {
    format!(
        "wrote {rows} rows to {} and the plot to {}\n",
        csv.display(),
        svg.display()
    )
}

/// What `model simulate` says on standard error when done: the samples
/// written to `csv`.
pub fn response_written_text(samples: usize, csv: &Path) -> String {
    format!("wrote {samples} samples to {}\n", csv.display())
}

/// `model modes` as text: the rig, the posture, M, K, C and one row a mode
/// (natural, damped and pole frequencies, damping ratio, mass-normalised
/// shape).
pub fn modes_text(mm: &ModalModel, rig_name: &str, rig_path: &Path) -> String {
    let mut s = format!("rig: {rig_name} ({})\n", rig_path.display());
    let _ = writeln!(
        s,
        "posture Q (deg): {}\n",
        joined(&mm.posture_deg, 4, false)
    );
    s.push_str(&matrix_text("M (kg m^2)", &mm.mass_matrix));
    s.push_str(&matrix_text("K (N m/rad)", &mm.stiffness_matrix));
    s.push_str(&matrix_text("C (N m s/rad)", &mm.damping_matrix));
    s.push('\n');
    let _ = writeln!(
        s,
        "{:>4} {:>12} {:>12} {:>12} {:>13} {:>10}  shape (mass-normalised)",
        "mode", "f_n (Hz)", "w_n (rad/s)", "f_d (Hz)", "|s|/2pi (Hz)", "zeta"
    );
    for (i, m) in mm.modes.iter().enumerate() {
        let _ = writeln!(
            s,
            "{:>4} {:>12.6} {:>12.5} {:>12.6} {:>13.7} {:>10.6}  [{}]",
            i + 1,
            m.natural_frequency_hz,
            m.natural_frequency_rad_s,
            m.damped_frequency_hz,
            m.pole_natural_frequency_hz,
            m.damping_ratio,
            joined(&m.shape, 4, true)
        );
    }
    s
}

/// `model decouple` as text: the rig, the two-link closed form where it
/// applies (`closed_form_q2_rad`), the solver's message, the postures, the
/// solved link length and the remaining coupling.
pub fn decouple_text(
    d: &Decoupling,
    rig_name: &str,
    rig_path: &Path,
    closed_form_q2_rad: Option<f64>,
) -> String {
    let mut s = format!("rig: {rig_name} ({})\n", rig_path.display());
    if let Some(q2) = closed_form_q2_rad {
        let _ = writeln!(
            s,
            "closed form (2 links): Q2 = +-{:.4} deg",
            q2.to_degrees()
        );
    }
    let _ = writeln!(s, "{}", d.message);
    for p in &d.postures_deg {
        let _ = writeln!(s, "  Q (deg) = [{}]", joined(p, 4, false));
    }
    if let Some(l) = d.length_m {
        let _ = writeln!(s, "  link length = {l:.6} m");
    }
    let _ = writeln!(
        s,
        "  max |M_ij| = {:.3e} kg m^2, coupling index = {:.3e}",
        d.max_offdiagonal, d.coupling_index
    );
    s
}

/// The sweep's CSV (`angle_deg, f1_hz, ..., coupling`) at `csv_path` and
/// its plot beside it (`.svg`), both atomically; returns the plot's path.
/// `joint` counts from 1.
pub fn write_sweep(
    csv_path: &Path,
    rows: &[SweepRow],
    rig_name: &str,
    joint: usize,
) -> Result<PathBuf> {
    let n = rows.first().map_or(0, |r| r.frequencies_hz.len());
    write_atomic(csv_path, sweep_csv(rows, n).as_bytes())?;
    let plot = LinePlot {
        title: format!("{rig_name}: natural frequencies against joint {joint}"),
        x_label: format!("Q{joint} (deg)"),
        y_label: "natural frequency (Hz)".into(),
        series: (0..n)
            .map(|i| Series {
                name: format!("f{}", i + 1),
                points: rows
                    .iter()
                    .map(|r| (r.angle_deg, r.frequencies_hz[i]))
                    .collect(),
            })
            .collect(),
        log_y: n > 2,
        ..Default::default()
    };
    let svg_path = csv_path.with_extension("svg");
    write_atomic(&svg_path, plot.to_svg()?.as_bytes())?;
    Ok(svg_path)
}

/// The sweep's rows as CSV, `n` frequencies a row.
fn sweep_csv(rows: &[SweepRow], n: usize) -> String {
    let mut csv = String::from("angle_deg");
    for i in 1..=n {
        let _ = write!(csv, ",f{i}_hz");
    }
    csv.push_str(",coupling\n");
    for r in rows {
        let _ = write!(csv, "{}", r.angle_deg);
        for f in &r.frequencies_hz {
            let _ = write!(csv, ",{f:.9}");
        }
        let _ = writeln!(csv, ",{:.9}", r.coupling);
    }
    csv
}

/// The simulated response at `path` (atomically): `time_s`, each joint's
/// angle (rad) and rate (rad/s), the tip's position (m, `tips_m`, one per
/// sample).
pub fn write_response(path: &Path, resp: &Response, tips_m: &[[f64; 2]]) -> Result<()> {
    let n = resp.q_rad.first().map_or(0, Vec::len);
    write_atomic_with(path, |w| {
        use std::io::Write;
        write!(w, "time_s")?;
        for i in 1..=n {
            write!(w, ",q{i}_rad")?;
        }
        for i in 1..=n {
            write!(w, ",q{i}_rad_s")?;
        }
        writeln!(w, ",tip_x_m,tip_y_m")?;
        for (k, t) in resp.time_s.iter().enumerate() {
            write!(w, "{t}")?;
            for v in &resp.q_rad[k] {
                write!(w, ",{v:.12e}")?;
            }
            for v in &resp.qd_rad_s[k] {
                write!(w, ",{v:.12e}")?;
            }
            writeln!(w, ",{:.12e},{:.12e}", tips_m[k][0], tips_m[k][1])?;
        }
        Ok(())
    })
}

/// A matrix as rows of `{:>13.6e}` under its name.
fn matrix_text(name: &str, m: &[Vec<f64>]) -> String {
    let mut s = format!("{name} =\n");
    for row in m {
        s.push_str("  [");
        s.push_str(
            &row.iter()
                .map(|v| format!("{v:>13.6e}"))
                .collect::<Vec<_>>()
                .join(" "),
        );
        s.push_str(" ]\n");
    }
    s
}

/// Values joined by ", " with `decimals` decimals (`signed`: always a sign).
fn joined(values: &[f64], decimals: usize, signed: bool) -> String {
    values
        .iter()
        .map(|v| {
            if signed {
                format!("{v:+.decimals$}")
            } else {
                format!("{v:.decimals$}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_csv_has_a_column_a_mode_and_the_coupling() {
        let rows = vec![
            SweepRow {
                angle_deg: -10.0,
                frequencies_hz: vec![1.5, 4.25],
                coupling: 0.125,
            },
            SweepRow {
                angle_deg: 0.0,
                frequencies_hz: vec![1.0, 4.0],
                coupling: 0.0,
            },
        ];
        assert_eq!(
            sweep_csv(&rows, 2),
            "angle_deg,f1_hz,f2_hz,coupling\n\
             -10,1.500000000,4.250000000,0.125000000\n\
             0,1.000000000,4.000000000,0.000000000\n"
        );
    }

    #[test]
    fn joined_keeps_the_sign_only_when_asked() {
        assert_eq!(joined(&[1.0, -0.5], 2, false), "1.00, -0.50");
        assert_eq!(joined(&[1.0, -0.5], 2, true), "+1.00, -0.50");
    }
}
