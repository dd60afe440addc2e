//! Line plots as self-contained SVG (plotters), for reports and sweeps.

use crate::error::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// One named series of (x, y) points.
#[derive(Debug, Clone)]
pub(crate) struct Series {
    /// The legend's entry (a line plot draws a legend from two series on).
    pub(crate) name: String,
    /// (x, y) in the axes' units, drawn in order; non-finite values are
    /// left out of the axis ranges.
    pub(crate) points: Vec<(f64, f64)>,
}

/// A vertical marker line with a label (a predicted frequency, a posture).
#[derive(Debug, Clone)]
pub(crate) struct Marker {
    /// Where the line stands, in x units.
    pub(crate) x: f64,
    /// Text drawn at its top.
    pub(crate) label: String,
}

/// What to draw.
#[derive(Debug, Clone, Default)]
pub(crate) struct LinePlot {
    /// Caption above the plot.
    pub(crate) title: String,
    /// The x axis' description (with its unit).
    pub(crate) x_label: String,
    /// The y axis' description (with its unit).
    pub(crate) y_label: String,
    /// The lines, one colour each (the palette repeats after six).
    pub(crate) series: Vec<Series>,
    /// Vertical marker lines.
    pub(crate) markers: Vec<Marker>,
    /// A logarithmic y axis (points with y <= 0 are not drawn).
    pub(crate) log_y: bool,
    /// SVG width; 0: 720 px.
    pub(crate) width_px: u32,
    /// SVG height; 0: 360 px.
    pub(crate) height_px: u32,
}

const PALETTE: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

fn range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return None;
    }
    if hi - lo < 1e-300 {
        let pad = if lo.abs() > 0.0 { lo.abs() * 0.05 } else { 1.0 };
        return Some((lo - pad, hi + pad));
    }
    let pad = (hi - lo) * 0.05;
    Some((lo - pad, hi + pad))
}

/// The series' legend, in a white box with a black border.
fn draw_legend<'a, DB: DrawingBackend + 'a, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'a, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
) -> Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_err)
}

/// Vertical lines at the markers across `ys` (black at opacity `shade`),
/// each labelled at its top.
fn draw_markers<DB: DrawingBackend, Y: Ranged<ValueType = f64>>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<plotters::coord::types::RangedCoordf64, Y>>,
    markers: &[Marker],
    ys: (f64, f64),
    shade: f64,
) -> Result<()> {
    for m in markers {
        chart
            .draw_series(LineSeries::new(
                vec![(m.x, ys.0), (m.x, ys.1)],
                BLACK.mix(shade).stroke_width(1),
            ))
            .map_err(plot_err)?;
        chart
            .draw_series(std::iter::once(Text::new(
                m.label.clone(),
                (m.x, ys.1),
                ("sans-serif", 11),
            )))
            .map_err(plot_err)?;
    }
    Ok(())
}

fn plot_err<E: std::fmt::Debug>(e: E) -> Error {
    Error::Numerical(format!("plot: {e:?}"))
}

impl LinePlot {
    /// Render to an SVG document.
    pub(crate) fn to_svg(&self) -> Result<String> {
        let (w, h) = (
            if self.width_px == 0 {
                720
            } else {
                self.width_px
            },
            if self.height_px == 0 {
                360
            } else {
                self.height_px
            },
        );
        let xs = range(
            self.series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.0))
                .chain(self.markers.iter().map(|m| m.x)),
        )
        .unwrap_or((0.0, 1.0));
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_err)?;
            if self.log_y {
                self.draw_log_y(&root, xs)?;
            } else {
                self.draw_linear_y(&root, xs)?;
            }
            root.present().map_err(plot_err)?;
        }
        Ok(svg)
    }

    /// The y values of every series.
    fn ys(&self) -> impl Iterator<Item = f64> + '_ {
        self.series
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.1))
    }

    /// Draw on a log y axis (only positive values, decades labelled).
    fn draw_log_y(&self, root: &DrawingArea<SVGBackend<'_>, Shift>, xs: (f64, f64)) -> Result<()> {
        let (lo, hi) =
            range(self.ys().filter(|v| *v > 0.0).map(|v| v.log10())).unwrap_or((-1.0, 0.0));
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(xs.0..xs.1, (10f64.powf(lo)..10f64.powf(hi)).log_scale())
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()
            .map_err(plot_err)?;
        for (i, s) in self.series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied().filter(|p| p.1 > 0.0),
                    c.stroke_width(1),
                ))
                .map_err(plot_err)?
                .label(&s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
        }
        draw_markers(
            &mut chart,
            &self.markers,
            (10f64.powf(lo), 10f64.powf(hi)),
            0.5,
        )?;
        if self.series.len() > 1 {
            draw_legend(&mut chart)?;
        }
        Ok(())
    }

    /// Draw on a linear y axis spanning the values.
    fn draw_linear_y(
        &self,
        root: &DrawingArea<SVGBackend<'_>, Shift>,
        xs: (f64, f64),
    ) -> Result<()> {
        let ys = range(self.ys()).unwrap_or((0.0, 1.0));
        let mut chart = ChartBuilder::on(root)
            .caption(&self.title, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(64)
            .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(&self.x_label)
            .y_desc(&self.y_label)
            .draw()
            .map_err(plot_err)?;
        for (i, s) in self.series.iter().enumerate() {
            let c = PALETTE[i % PALETTE.len()];
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), c.stroke_width(1)))
                .map_err(plot_err)?
                .label(&s.name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c));
        }
        draw_markers(&mut chart, &self.markers, ys, 0.5)?;
        if self.series.len() > 1 {
            draw_legend(&mut chart)?;
        }
        Ok(())
    }
}

/// Points in groups, one colour and mark each (the stabilization diagram).
#[derive(Debug, Clone, Default)]
pub(crate) struct ScatterPlot {
    /// Caption above the plot.
    pub(crate) title: String,
    /// The x axis' description (with its unit).
    pub(crate) x_label: String,
    /// The y axis' description (with its unit).
    pub(crate) y_label: String,
    /// Each group's points; the first groups are drawn small and hollow,
    /// the last (`filled` of them) filled.
    pub(crate) groups: Vec<Series>,
    /// How many of the last groups are drawn filled.
    pub(crate) filled: usize,
    /// Vertical marker lines.
    pub(crate) markers: Vec<Marker>,
    /// The x range; None: from the points.
    pub(crate) x_range: Option<(f64, f64)>,
    /// SVG width; 0: 720 px.
    pub(crate) width_px: u32,
    /// SVG height; 0: 400 px.
    pub(crate) height_px: u32,
}

impl ScatterPlot {
    /// Render to an SVG document.
    pub(crate) fn to_svg(&self) -> Result<String> {
        let w = if self.width_px == 0 {
            720
        } else {
            self.width_px
        };
        let h = if self.height_px == 0 {
            400
        } else {
            self.height_px
        };
        let all = || self.groups.iter().flat_map(|g| g.points.iter());
        let xs = self
            .x_range
            .or_else(|| range(all().map(|p| p.0).chain(self.markers.iter().map(|m| m.x))))
            .unwrap_or((0.0, 1.0));
        let ys = range(all().map(|p| p.1)).unwrap_or((0.0, 1.0));
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            root.fill(&WHITE).map_err(plot_err)?;
            let mut chart = ChartBuilder::on(&root)
                .caption(&self.title, ("sans-serif", 16))
                .margin(8)
                .x_label_area_size(36)
                .y_label_area_size(48)
                .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc(&self.x_label)
                .y_desc(&self.y_label)
                .draw()
                .map_err(plot_err)?;
            let hollow = self.groups.len().saturating_sub(self.filled);
            for (i, g) in self.groups.iter().enumerate() {
                let c = if i < hollow {
                    RGBColor(150, 150, 150).mix(0.3 + 0.7 * i as f64 / hollow.max(1) as f64)
                } else {
                    PALETTE[(i - hollow) % PALETTE.len()].mix(1.0)
                };
                let (size, style) = if i < hollow {
                    (2, c.stroke_width(1))
                } else {
                    (3, c.filled())
                };
                let pts = g
                    .points
                    .iter()
                    .filter(|p| p.0 >= xs.0 && p.0 <= xs.1)
                    .map(move |&p| Circle::new(p, size, style));
                chart
                    .draw_series(pts)
                    .map_err(plot_err)?
                    .label(&g.name)
                    .legend(move |(x, y)| Circle::new((x + 8, y), 3, style));
            }
            draw_markers(&mut chart, &self.markers, ys, 0.4)?;
            draw_legend(&mut chart)?;
            root.present().map_err(plot_err)?;
        }
        Ok(svg)
    }
}

/// The stabilization diagram of a modal result (frequency against model
/// order, poles marked by their stability), the identified modes marked.
pub(crate) fn stabilization_plot(r: &crate::modal::ModalResult) -> ScatterPlot {
    use crate::modal::stabilization::Stability;
    let st = &r.stabilization;
    let f_top = r.modes.iter().map(|m| m.frequency_hz).fold(0.0, f64::max);
    let x_max = (1.5 * f_top).clamp(1e-3, st.max_frequency_hz.max(1e-3));
    let group = |name: &str, want: &[Stability]| Series {
        name: name.into(),
        points: st
            .poles
            .iter()
            .filter(|p| want.contains(&p.stability))
            .map(|p| (p.frequency_hz, p.order as f64))
            .collect(),
    };
    ScatterPlot {
        title: "Stabilization diagram (matrix pencil)".into(),
        x_label: "natural frequency (Hz)".into(),
        y_label: "model order".into(),
        groups: vec![
            group("new", &[Stability::New]),
            group("frequency stable", &[Stability::Frequency]),
            group(
                "frequency + damping or shape",
                &[Stability::FrequencyDamping, Stability::FrequencyShape],
            ),
            group("stable (frequency, damping, shape)", &[Stability::Stable]),
        ],
        filled: 2,
        markers: r
            .modes
            .iter()
            .enumerate()
            .map(|(i, m)| Marker {
                x: m.frequency_hz,
                label: format!("f{}", i + 1),
            })
            .collect(),
        x_range: Some((0.0, x_max)),
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_an_svg_with_series_and_labels() {
        let p = LinePlot {
            title: "f against Q2".into(),
            x_label: "Q2 (deg)".into(),
            y_label: "f (Hz)".into(),
            series: vec![Series {
                name: "f1".into(),
                points: (0..10).map(|i| (i as f64, (i * i) as f64)).collect(),
            }],
            markers: vec![Marker {
                x: 4.0,
                label: "measured".into(),
            }],
            ..Default::default()
        };
        let svg = p.to_svg().unwrap();
        assert!(svg.starts_with("<svg") && svg.contains("Q2 (deg)") && svg.contains("measured"));
    }
}
