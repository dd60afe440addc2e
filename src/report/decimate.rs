//! Series made light enough to plot, built from the record without copying
//! it: a plot a few hundred pixels wide shows at most a few points per
//! pixel column, so a 10-minute record (36 000 samples) is drawn from its
//! extremes per column, and a short one from every sample.
//!
//! - [`ColumnDecimator`] (time series, spectra): min/max per column, the
//!   "M4" decimation: of each run of consecutive points falling in one of
//!   `columns` equal columns of the x range, the first, the lowest, the
//!   highest and the last, in their order. A line through them reaches the
//!   same extremes in every column as the line through all points, and
//!   joins the columns where that one does; peaks are never lost (an
//!   evenly strided subset loses every peak between its samples).
//! - [`thin`] (the tip's path in x-y, where there is no column to take
//!   extremes in): every k-th point, at most `max`.

/// The columns a time series or a spectrum is decimated to: more than
/// the pixel columns of the report's plots (720 px wide, about 640 px of
/// plotting area), so that every pixel column holds its own extremes.
pub(crate) const PLOT_COLUMNS: usize = 1000;

/// The points of a path plot (the tip traces), evenly strided.
pub(crate) const PATH_POINTS: usize = 4000;

/// The column of `x` among `columns` equal columns of [x0, x1] (the last
/// column closed), clamped to the range.
pub(crate) fn column(x: f64, x0: f64, x1: f64, columns: usize) -> usize {
    let span = x1 - x0;
    if span.is_nan() || span <= 0.0 || columns == 0 {
        return 0;
    }
    let c = ((x - x0) / span * columns as f64).floor();
    if c <= 0.0 {
        0
    } else {
        (c as usize).min(columns - 1)
    }
}

/// One run of consecutive points in one column: (index, point) of its
/// first, lowest, highest and last point.
#[derive(Debug, Clone, Copy)]
struct Run {
    col: usize,
    first: (usize, (f64, f64)),
    min: (usize, (f64, f64)),
    max: (usize, (f64, f64)),
    last: (usize, (f64, f64)),
}

impl Run {
    fn new(col: usize, i: usize, p: (f64, f64)) -> Self {
        Run {
            col,
            first: (i, p),
            min: (i, p),
            max: (i, p),
            last: (i, p),
        }
    }

    fn add(&mut self, i: usize, p: (f64, f64)) {
        if p.1 < self.min.1 .1 {
            self.min = (i, p);
        }
        if p.1 > self.max.1 .1 {
            self.max = (i, p);
        }
        self.last = (i, p);
    }

    /// Its distinct points in their order.
    fn emit(&self, out: &mut Vec<(f64, f64)>) {
        let mut pts = [self.first, self.min, self.max, self.last];
        pts.sort_by_key(|p| p.0);
        let mut prev = None;
        for (i, p) in pts {
            if prev != Some(i) {
                out.push(p);
                prev = Some(i);
            }
        }
    }
}

/// Min/max-per-column decimation of a series whose length and x range are
/// known before its points arrive (see the module documentation). With at
/// most 4 x `columns` points it keeps every point as given (decimation
/// would keep as many); above that it keeps the first, lowest, highest and
/// last finite point of each run of points in one column, and leaves out
/// points whose x or y is not finite (they cannot be drawn).
#[derive(Debug, Clone)]
pub(crate) struct ColumnDecimator {
    range: Option<(f64, f64)>,
    columns: usize,
    next: usize,
    run: Option<Run>,
    out: Vec<(f64, f64)>,
}

impl ColumnDecimator {
    /// For `len` points with x in [x0, x1], to `columns` columns.
    pub(crate) fn new(len: usize, x0: f64, x1: f64, columns: usize) -> Self {
        let keep_all = len <= 4 * columns;
        ColumnDecimator {
            range: (!keep_all).then_some((x0, x1)),
            columns,
            next: 0,
            run: None,
            out: Vec::with_capacity(len.min(4 * columns)),
        }
    }

    pub(crate) fn push(&mut self, x: f64, y: f64) {
        let i = self.next;
        self.next += 1;
        let Some((x0, x1)) = self.range else {
            self.out.push((x, y));
            return;
        };
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        let col = column(x, x0, x1, self.columns);
        match &mut self.run {
            Some(r) if r.col == col => r.add(i, (x, y)),
            r => {
                if let Some(done) = r.replace(Run::new(col, i, (x, y))) {
                    done.emit(&mut self.out);
                }
            }
        }
    }

    /// The points kept, in their order.
    pub(crate) fn finish(mut self) -> Vec<(f64, f64)> {
        if let Some(r) = self.run.take() {
            r.emit(&mut self.out);
        }
        self.out
    }
}

/// [`ColumnDecimator`] over a series that can be walked twice (once for
/// its length and x range, once for its points).
pub(crate) fn min_max_columns<I>(points: I, columns: usize) -> Vec<(f64, f64)>
where
    I: Iterator<Item = (f64, f64)> + Clone,
{
    let (mut len, mut x0, mut x1) = (0usize, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in points.clone() {
        len += 1;
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
        }
    }
    let mut d = ColumnDecimator::new(len, x0, x1, columns);
    for (x, y) in points {
        d.push(x, y);
    }
    d.finish()
}

/// Every k-th of `len` points, k = ceil(len / max): all of them when
/// there are at most `max`.
pub(crate) fn thin<T>(points: impl Iterator<Item = T>, len: usize, max: usize) -> Vec<T> {
    points.step_by(thin_step(len, max)).collect()
}

/// [`thin`]'s stride: 1 up to `max` points, else ceil(len / max).
pub(crate) fn thin_step(len: usize, max: usize) -> usize {
    if len <= max {
        1
    } else {
        len.div_ceil(max.max(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The naive reference: per column, the lowest and highest y and the
    /// first and last point, over every finite point of a series in
    /// increasing x.
    fn reference(pts: &[(f64, f64)], columns: usize) -> Vec<[(f64, f64); 4]> {
        let finite: Vec<(f64, f64)> = pts
            .iter()
            .copied()
            .filter(|p| p.0.is_finite() && p.1.is_finite())
            .collect();
        let x0 = finite.iter().map(|p| p.0).fold(f64::INFINITY, f64::min);
        let x1 = finite.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
        let mut cols: Vec<Option<[(f64, f64); 4]>> = vec![None; columns];
        for &p in &finite {
            let c = column(p.0, x0, x1, columns);
            let e = cols[c].get_or_insert([p; 4]);
            if p.1 < e[1].1 {
                e[1] = p;
            }
            if p.1 > e[2].1 {
                e[2] = p;
            }
            e[3] = p;
        }
        cols.into_iter().flatten().collect()
    }

    /// A series in increasing x (steps >= 0, repeats allowed), with a few
    /// NaN samples.
    fn series() -> impl Strategy<Value = Vec<(f64, f64)>> {
        prop::collection::vec((0.0f64..2.0, -1e3f64..1e3, 0u8..40), 0..3000).prop_map(|v| {
            let mut x = -3.0;
            v.into_iter()
                .map(|(dx, y, nan)| {
                    x += dx;
                    (x, if nan == 0 { f64::NAN } else { y })
                })
                .collect()
        })
    }

    proptest! {
        #[test]
        fn every_columns_extremes_are_kept_in_order(pts in series(), columns in 1usize..300) {
            let got = min_max_columns(pts.iter().copied(), columns);
            if pts.len() <= 4 * columns {
                // short: every point as given (NaNs too)
                prop_assert_eq!(got.len(), pts.len());
                for (a, b) in got.iter().zip(&pts) {
                    prop_assert_eq!(a.0.to_bits(), b.0.to_bits());
                    prop_assert_eq!(a.1.to_bits(), b.1.to_bits());
                }
                return Ok(());
            }
            let want = reference(&pts, columns);
            // at most 4 points a column, a subsequence of the input
            prop_assert!(got.len() <= 4 * want.len());
            let mut rest = pts.iter();
            for g in &got {
                prop_assert!(rest.any(|p| p == g), "{:?} out of order or not an input point", g);
            }
            // each column's first, lowest, highest and last point is kept
            for e in &want {
                for p in e {
                    prop_assert!(got.contains(p), "{:?} of column {:?} lost", p, e);
                }
            }
            // and nothing else: every kept point is one of its column's four
            for g in &got {
                prop_assert!(want.iter().any(|e| e.contains(g)), "{:?} kept", g);
            }
        }
    }

    #[test]
    fn a_sine_of_36000_samples_keeps_its_envelope() {
        let pts: Vec<(f64, f64)> = (0..36_000)
            .map(|k| {
                let t = k as f64 / 60.0;
                (
                    t,
                    (std::f64::consts::TAU * 1.6 * t).sin() * (-t / 200.0).exp(),
                )
            })
            .collect();
        let got = min_max_columns(pts.iter().copied(), PLOT_COLUMNS);
        assert!(got.len() <= 4 * PLOT_COLUMNS, "{}", got.len());
        // the first and last sample, and the peak of the first column
        assert_eq!(got[0], pts[0]);
        assert_eq!(got.last(), pts.last());
        let peak = pts[..36].iter().map(|p| p.1).fold(f64::MIN, f64::max);
        assert!(got.iter().any(|p| p.1 == peak));
        let max = |v: &[(f64, f64)]| v.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        let min = |v: &[(f64, f64)]| v.iter().map(|p| p.1).fold(f64::MAX, f64::min);
        assert_eq!((min(&got), max(&got)), (min(&pts), max(&pts)));
    }

    #[test]
    fn x_going_back_starts_new_runs_and_loses_no_extreme() {
        // a path back and forth over the same columns
        let pts: Vec<(f64, f64)> = (0..5000)
            .map(|k| {
                let x = (k % 1000) as f64;
                (if (k / 1000) % 2 == 0 { x } else { 999.0 - x }, k as f64)
            })
            .collect();
        let got = min_max_columns(pts.iter().copied(), 10);
        assert!(got.len() <= 4 * 50, "{}", got.len());
        assert_eq!(got[0], pts[0]);
        assert_eq!(got.last(), pts.last());
    }

    #[test]
    fn thin_keeps_all_up_to_max_then_every_kth() {
        assert_eq!(thin(0..10, 10, 10), (0..10).collect::<Vec<_>>());
        assert_eq!(thin(0..10, 10, 4), vec![0, 3, 6, 9]);
        assert_eq!(thin(0..0, 0, 4), Vec::<i32>::new());
    }

    #[test]
    fn columns_cover_the_range_and_clamp() {
        assert_eq!(column(0.0, 0.0, 1.0, 10), 0);
        assert_eq!(column(0.999, 0.0, 1.0, 10), 9);
        assert_eq!(column(1.0, 0.0, 1.0, 10), 9);
        assert_eq!(column(-5.0, 0.0, 1.0, 10), 0);
        assert_eq!(column(5.0, 0.0, 1.0, 10), 9);
        assert_eq!(column(3.0, 2.0, 2.0, 10), 0);
    }
}
