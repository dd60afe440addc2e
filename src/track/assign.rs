//! Global assignment of detections to tracks: the cost matrix and the linear
//! assignment problem (Hungarian / shortest augmenting paths, O(n^2 m)) with
//! gating.
//!
//! [`CostMatrix::squared_distances`] builds the tracker's costs: squared
//! distances from each target's prediction to the detections within reach
//! of some prediction (the others take no part).
//! [`linear_assignment`] matches min(rows, cols) pairs of a dense cost matrix
//! at the least total cost. [`gated_assignment`] lets a row stay unmatched at
//! a price (its gate): a pair costing more than its row's gate is never
//! made, and the solver minimises `sum(matched costs) + sum(gates of the
//! unmatched rows)`. Both are tested against brute force.
//!
//! ```
//! use modecap::track::assign::gated_assignment;
//! // two tracks, three detections (row-major costs); row 1's only pair is too dear
//! let cost = [1.0, 5.0, 9.0,
//!             7.0, 8.0, 6.0];
//! let a = gated_assignment(&cost, 2, 3, &[4.0, 4.0]).unwrap();
//! assert_eq!(a, vec![Some(0), None]);
//! ```

use super::TrackError;
use crate::detect::Detection;

type Result<T> = std::result::Result<T, TrackError>;

/// A dense `rows x cols` row-major cost matrix of targets (rows) against
/// candidate detections (columns).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct CostMatrix {
    /// Targets (predictions), one row each.
    pub(crate) rows: usize,
    /// Candidate detections, one column each.
    pub(crate) cols: usize,
    /// `cost[i * cols + j]`: target i with column j.
    pub(crate) cost: Vec<f64>,
    /// The detection index of each column.
    pub(crate) candidates: Vec<usize>,
}

impl CostMatrix {
    /// Squared distances (px^2) from each prediction to each detection that
    /// lies within `reach_px` of some prediction.
    pub(crate) fn squared_distances(
        preds_px: &[[f64; 2]],
        detections: &[Detection],
        reach_px: f64,
    ) -> Self {
        // only detections within some gate take part
        let candidates: Vec<usize> = detections
            .iter()
            .enumerate()
            .filter(|(_, d)| {
                preds_px
                    .iter()
                    .any(|p| (d.x_px - p[0]).hypot(d.y_px - p[1]) <= reach_px)
            })
            .map(|(j, _)| j)
            .collect();
        let (n, m) = (preds_px.len(), candidates.len());
        let mut cost = vec![0.0; n * m];
        for (i, p) in preds_px.iter().enumerate() {
            for (jj, &j) in candidates.iter().enumerate() {
                let d = &detections[j];
                cost[i * m + jj] = (d.x_px - p[0]).powi(2) + (d.y_px - p[1]).powi(2);
            }
        }
        CostMatrix {
            rows: n,
            cols: m,
            cost,
            candidates,
        }
    }

    /// The cost of target `row` with column `col`.
    pub(crate) fn at(&self, row: usize, col: usize) -> f64 {
        self.cost[row * self.cols + col]
    }
}

/// Minimum-cost assignment of a `rows x cols` row-major cost matrix: returns,
/// for each row, the column it gets. Exactly min(rows, cols) rows are matched.
/// Costs must be finite.
#[cfg(test)]
pub(crate) fn linear_assignment(
    cost: &[f64],
    rows: usize,
    cols: usize,
) -> Result<Vec<Option<usize>>> {
    check(cost, rows, cols)?;
    if rows == 0 || cols == 0 {
        return Ok(vec![None; rows]);
    }
    if rows <= cols {
        Ok(hungarian(cost, rows, cols).into_iter().map(Some).collect())
    } else {
        // transpose so that rows <= cols
        let mut t = vec![0.0; rows * cols];
        for i in 0..rows {
            for j in 0..cols {
                t[j * rows + i] = cost[i * cols + j];
            }
        }
        let col_to_row = hungarian(&t, cols, rows);
        let mut out = vec![None; rows];
        for (j, i) in col_to_row.into_iter().enumerate() {
            out[i] = Some(j);
        }
        Ok(out)
    }
}

/// Gated assignment: row `i` may stay unmatched at cost `gate[i]`, and a pair
/// costing more than `gate[i]` is forbidden. Returns each row's column.
pub fn gated_assignment(
    cost: &[f64],
    rows: usize,
    cols: usize,
    gate: &[f64],
) -> Result<Vec<Option<usize>>> {
    check(cost, rows, cols)?;
    if gate.len() != rows {
        return Err(TrackError::GateCount {
            gates: gate.len(),
            rows,
        });
    }
    if gate.iter().any(|g| !g.is_finite() || *g < 0.0) {
        return Err(TrackError::BadGate);
    }
    if rows == 0 {
        return Ok(Vec::new());
    }
    // Columns: the real ones, then one private "unmatched" column per row.
    // Any assignment avoiding `big` costs at most sum(gate) < big.
    let big = 2.0 * gate.iter().sum::<f64>() + 1.0;
    let width = cols + rows;
    let mut padded = vec![big; rows * width];
    for i in 0..rows {
        for j in 0..cols {
            let c = cost[i * cols + j];
            if c <= gate[i] {
                padded[i * width + j] = c;
            }
        }
        padded[i * width + cols + i] = gate[i];
    }
    let a = hungarian(&padded, rows, width);
    Ok(a.into_iter()
        .enumerate()
        .map(|(i, j)| (j < cols && cost[i * cols + j] <= gate[i]).then_some(j))
        .collect())
}

fn check(cost: &[f64], rows: usize, cols: usize) -> Result<()> {
    if cost.len() != rows * cols {
        return Err(TrackError::CostShape {
            costs: cost.len(),
            rows,
            cols,
        });
    }
    if cost.iter().any(|c| !c.is_finite()) {
        return Err(TrackError::NonFiniteCost);
    }
    Ok(())
}

/// Shortest augmenting paths with potentials (Kuhn-Munkres, Jonker-Volgenant
/// style); `rows <= cols`, finite costs. Returns row -> column.
fn hungarian(a: &[f64], n: usize, m: usize) -> Vec<usize> {
    let inf = f64::INFINITY;
    let mut u = vec![0.0; n + 1];
    let mut v = vec![0.0; m + 1];
    let mut p = vec![0usize; m + 1]; // p[j] = row (1-based) matched to column j, 0 = none
    let mut way = vec![0usize; m + 1];
    let mut minv = vec![inf; m + 1];
    let mut used = vec![false; m + 1];
    for i in 1..=n {
        p[0] = i;
        let mut j0 = 0usize;
        minv.iter_mut().for_each(|x| *x = inf);
        used.iter_mut().for_each(|x| *x = false);
        loop {
            used[j0] = true;
            let i0 = p[j0];
            let mut delta = inf;
            let mut j1 = 0usize;
            for j in 1..=m {
                if !used[j] {
                    let cur = a[(i0 - 1) * m + (j - 1)] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            if j1 == 0 {
                // cannot happen with finite costs and n <= m; stay safe
                break;
            }
            for j in 0..=m {
                if used[j] {
                    u[p[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if p[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            p[j0] = p[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut out = vec![0usize; n];
    for j in 1..=m {
        if p[j] != 0 {
            out[p[j] - 1] = j - 1;
        }
    }
    out
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Brute force: the least `sum(matched) + sum(gates of unmatched rows)`
    /// over all partial matchings that use only pairs within their gate.
    fn brute_gated(cost: &[f64], rows: usize, cols: usize, gate: &[f64]) -> f64 {
        fn rec(
            i: usize,
            used: &mut Vec<bool>,
            cost: &[f64],
            rows: usize,
            cols: usize,
            gate: &[f64],
        ) -> f64 {
            if i == rows {
                return 0.0;
            }
            let mut best = gate[i] + rec(i + 1, used, cost, rows, cols, gate);
            for j in 0..cols {
                let c = cost[i * cols + j];
                if !used[j] && c <= gate[i] {
                    used[j] = true;
                    best = best.min(c + rec(i + 1, used, cost, rows, cols, gate));
                    used[j] = false;
                }
            }
            best
        }
        rec(0, &mut vec![false; cols], cost, rows, cols, gate)
    }

    /// Brute force for the full assignment of min(rows, cols) pairs.
    fn brute_full(cost: &[f64], rows: usize, cols: usize) -> f64 {
        let big = 1e6;
        // a gated problem where leaving a row out costs `big` finds the
        // matching of maximum cardinality first, then the least cost
        let gate = vec![big; rows];
        let b = brute_gated(cost, rows, cols, &gate);
        b - big * (rows - rows.min(cols)) as f64
    }

    fn total(cost: &[f64], cols: usize, a: &[Option<usize>], gate: Option<&[f64]>) -> f64 {
        a.iter()
            .enumerate()
            .map(|(i, j)| match (j, gate) {
                (Some(j), _) => cost[i * cols + j],
                (None, Some(g)) => g[i],
                (None, None) => 0.0,
            })
            .sum()
    }

    fn valid(a: &[Option<usize>], cols: usize) -> bool {
        let mut seen = vec![false; cols];
        for j in a.iter().flatten() {
            if *j >= cols || seen[*j] {
                return false;
            }
            seen[*j] = true;
        }
        true
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

        #[test]
        fn full_matches_brute_force(rows in 0usize..6, cols in 0usize..6, seed in prop::collection::vec(0u32..1000, 36)) {
            let cost: Vec<f64> = seed.iter().take(rows * cols).map(|&s| s as f64 / 10.0).collect();
            let a = linear_assignment(&cost, rows, cols).unwrap();
            prop_assert!(valid(&a, cols));
            prop_assert_eq!(a.iter().flatten().count(), rows.min(cols));
            let got = total(&cost, cols, &a, None);
            let want = brute_full(&cost, rows, cols);
            prop_assert!((got - want).abs() < 1e-6, "got {} want {}", got, want);
        }

        #[test]
        fn gated_matches_brute_force(rows in 0usize..6, cols in 0usize..6,
                                     seed in prop::collection::vec(0u32..1000, 36),
                                     gates in prop::collection::vec(0u32..800, 6)) {
            let cost: Vec<f64> = seed.iter().take(rows * cols).map(|&s| s as f64 / 10.0).collect();
            let gate: Vec<f64> = gates.iter().take(rows).map(|&g| g as f64 / 10.0).collect();
            let a = gated_assignment(&cost, rows, cols, &gate).unwrap();
            prop_assert!(valid(&a, cols));
            for (i, j) in a.iter().enumerate() {
                if let Some(j) = j {
                    prop_assert!(cost[i * cols + j] <= gate[i]);
                }
            }
            let got = total(&cost, cols, &a, Some(&gate));
            let want = brute_gated(&cost, rows, cols, &gate);
            prop_assert!((got - want).abs() < 1e-6, "got {} want {}", got, want);
        }
    }

    #[test]
    fn greedy_would_be_wrong() {
        // greedy takes (0,0)=1 and then must pay (1,1)=10; optimal is 2 + 3
        let cost = [1.0, 2.0, 3.0, 10.0];
        let a = linear_assignment(&cost, 2, 2).unwrap();
        assert_eq!(a, vec![Some(1), Some(0)]);
    }

    #[test]
    fn rejects_bad_input() {
        assert!(matches!(
            linear_assignment(&[1.0, f64::NAN], 1, 2),
            Err(TrackError::NonFiniteCost)
        ));
        assert!(matches!(
            linear_assignment(&[1.0], 1, 2),
            Err(TrackError::CostShape {
                costs: 1,
                rows: 1,
                cols: 2
            })
        ));
        assert!(matches!(
            gated_assignment(&[1.0, 2.0], 1, 2, &[]),
            Err(TrackError::GateCount { gates: 0, rows: 1 })
        ));
        assert!(matches!(
            gated_assignment(&[1.0, 2.0], 1, 2, &[-1.0]),
            Err(TrackError::BadGate)
        ));
    }

    #[test]
    fn cost_matrix_keeps_the_detections_within_reach() {
        let det = Detection::at;
        let dets = [
            det(0.0, 0.0),
            det(100.0, 0.0),
            det(13.0, 0.0),
            det(0.0, 4.0),
        ];
        let cm = CostMatrix::squared_distances(&[[0.0, 0.0], [10.0, 0.0]], &dets, 5.0);
        assert_eq!(cm.candidates, vec![0, 2, 3]);
        assert_eq!((cm.rows, cm.cols), (2, 3));
        assert_eq!(cm.at(0, 1), 169.0);
        assert_eq!(cm.at(1, 0), 100.0);
        assert_eq!(cm.at(1, 2), 116.0);
    }
}
