//! Match measured modes to predicted ones (by MAC and frequency) and compute
//! the thesis's error figure (A3.4): (predicted - measured) / predicted x 100 %.

use crate::modal::shapes::mac_real as mac;
use crate::numeric::json_nan::nan_if_null;
use serde::{Deserialize, Serialize};

/// A measured mode as the modal stage reports it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct MeasuredMode {
    pub(crate) frequency_hz: f64,
    pub(crate) frequency_std_hz: f64,
    pub(crate) damping_ratio: f64,
    pub(crate) damping_ratio_std: f64,
    /// Real, normalised shape over the joint channels (may be empty).
    pub(crate) shape: Vec<f64>,
}

/// A predicted mode of the model at the measured posture.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PredictedMode {
    /// At the measured amplitude (the backbone, as the fit over the
    /// analysed segment sees it); the linear frequency where no amplitude
    /// is known.
    pub frequency_hz: f64,
    /// The small-amplitude (linear) natural frequency of the damped arm,
    /// |lambda| / 2 pi of its pole (what a fit of a vanishing free decay
    /// measures).
    pub linear_frequency_hz: f64,
    pub(crate) damping_ratio: f64,
    pub(crate) shape: Vec<f64>,
}

/// One row of the measured-vs-predicted table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeComparison {
    #[serde(deserialize_with = "nan_if_null")]
    pub measured_hz: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub measured_std_hz: f64,
    /// The model at the measured amplitude (what the error compares with).
    #[serde(deserialize_with = "nan_if_null")]
    pub predicted_hz: f64,
    /// The model at vanishing amplitude (the linear model's damped pole,
    /// |lambda| / 2 pi).
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub predicted_linear_hz: f64,
    /// The prediction's std (Hz) from the error of the measured posture it
    /// is made at (NaN, null in JSON: a posture given as exact, or none
    /// known).
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub(crate) predicted_std_hz: f64,
    /// (predicted_hz - measured) / predicted_hz x 100 %.
    #[serde(deserialize_with = "nan_if_null")]
    pub(crate) error_percent: f64,
    /// (measured - predicted_hz) over the combined std of the measurement
    /// and (where known) the prediction.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub(crate) error_sigma: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub damping_ratio: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub(crate) damping_ratio_std: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub(crate) predicted_damping_ratio: f64,
    /// Modal assurance criterion between the shapes (NaN, null in JSON, without shapes).
    #[serde(deserialize_with = "nan_if_null")]
    pub mac: f64,
    pub(crate) shape_measured: Vec<f64>,
    pub(crate) shape_predicted: Vec<f64>,
}

impl ModeComparison {
    /// The same row with the prediction's std `sd_hz`, and the error in
    /// sigma over both stds.
    pub(crate) fn with_predicted_std(mut self, sd_hz: f64) -> Self {
        self.predicted_std_hz = sd_hz;
        let sp = if sd_hz.is_finite() { sd_hz } else { 0.0 };
        self.error_sigma = (self.measured_hz - self.predicted_hz) / self.measured_std_hz.hypot(sp);
        self
    }
}

fn nan() -> f64 {
    f64::NAN
}

/// Pairing cost: frequency distance in octaves plus shape disagreement.
fn cost(m: &MeasuredMode, p: &PredictedMode) -> f64 {
    let df = (m.frequency_hz / p.frequency_hz).log2().abs();
    let shape = mac(&m.shape, &p.shape);
    df + if shape.is_finite() { 1.0 - shape } else { 0.0 }
}

/// Exhaustive search over injective maps of measured into predicted modes.
struct Search<'a> {
    measured: &'a [MeasuredMode],
    predicted: &'a [PredictedMode],
    k: usize,
    used: Vec<bool>,
    stack: Vec<(usize, usize)>,
    best: Option<(f64, Vec<(usize, usize)>)>,
}

impl Search<'_> {
    fn run(&mut self, i: usize, acc: f64) {
        if self.stack.len() == self.k {
            if self.best.as_ref().is_none_or(|(c, _)| acc < *c) {
                self.best = Some((acc, self.stack.clone()));
            }
            return;
        }
        if i == self.measured.len() || self.measured.len() - i < self.k - self.stack.len() {
            return;
        }
        // leave measured mode i unpaired (more measured than predicted)
        self.run(i + 1, acc);
        for j in 0..self.predicted.len() {
            if !self.used[j] {
                self.used[j] = true;
                self.stack.push((i, j));
                let c = cost(&self.measured[i], &self.predicted[j]);
                self.run(i + 1, acc + c);
                self.stack.pop();
                self.used[j] = false;
            }
        }
    }
}

/// Pair each measured mode with a distinct predicted mode minimising the
/// total cost (exhaustive over assignments: a handful of modes); pairs
/// `(measured index, predicted index)` in measured order. Measured modes
/// left over (more measured than predicted) are not paired.
pub(crate) fn pair_modes(
    measured: &[MeasuredMode],
    predicted: &[PredictedMode],
) -> Vec<(usize, usize)> {
    let (nm, np) = (measured.len(), predicted.len());
    if nm == 0 || np == 0 {
        return Vec::new();
    }
    let k = nm.min(np);
    let mut pairs = if nm <= 8 && np <= 8 {
        let mut search = Search {
            measured,
            predicted,
            k,
            used: vec![false; np],
            stack: Vec::new(),
            best: None,
        };
        search.run(0, 0.0);
        search.best.map(|(_, p)| p).unwrap_or_default()
    } else {
        // many modes: pair in frequency order
        (0..k).map(|i| (i, i)).collect()
    };
    pairs.sort_unstable();
    pairs
}

/// The table row of one pair.
pub(crate) fn compare(m: &MeasuredMode, p: &PredictedMode) -> ModeComparison {
    ModeComparison {
        measured_hz: m.frequency_hz,
        measured_std_hz: m.frequency_std_hz,
        predicted_hz: p.frequency_hz,
        predicted_linear_hz: p.linear_frequency_hz,
        predicted_std_hz: f64::NAN,
        error_percent: (p.frequency_hz - m.frequency_hz) / p.frequency_hz * 100.0,
        error_sigma: (m.frequency_hz - p.frequency_hz) / m.frequency_std_hz,
        damping_ratio: m.damping_ratio,
        damping_ratio_std: m.damping_ratio_std,
        predicted_damping_ratio: p.damping_ratio,
        mac: mac(&m.shape, &p.shape),
        shape_measured: m.shape.clone(),
        shape_predicted: p.shape.clone(),
    }
}

/// The rows of the given pairs, in predicted-frequency order (the tests'
/// shorthand; the report passes the predictions' std).
#[cfg(test)]
fn rows(
    measured: &[MeasuredMode],
    predicted: &[PredictedMode],
    pairs: &[(usize, usize)],
) -> Vec<ModeComparison> {
    rows_with_predicted_std(measured, predicted, pairs, None)
}

/// The same with each prediction's std (`predicted_std_hz`, per predicted
/// mode; None: unknown) in the rows and their error in sigma.
pub(crate) fn rows_with_predicted_std(
    measured: &[MeasuredMode],
    predicted: &[PredictedMode],
    pairs: &[(usize, usize)],
    predicted_std_hz: Option<&[f64]>,
) -> Vec<ModeComparison> {
    let mut rows: Vec<ModeComparison> = pairs
        .iter()
        .filter(|(i, j)| *i < measured.len() && *j < predicted.len())
        .map(|&(i, j)| {
            let sd = predicted_std_hz
                .and_then(|s| s.get(j).copied())
                .unwrap_or(f64::NAN);
            compare(&measured[i], &predicted[j]).with_predicted_std(sd)
        })
        .collect();
    rows.sort_by(|a, b| a.predicted_hz.total_cmp(&b.predicted_hz));
    rows
}

/// Pair the modes ([`pair_modes`]) and compare each pair: the table's rows,
/// in predicted-frequency order (the tests' shorthand).
#[cfg(test)]
pub(crate) fn match_modes(
    measured: &[MeasuredMode],
    predicted: &[PredictedMode],
) -> Vec<ModeComparison> {
    rows(measured, predicted, &pair_modes(measured, predicted))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(f: f64, shape: &[f64]) -> MeasuredMode {
        MeasuredMode {
            frequency_hz: f,
            frequency_std_hz: 1e-4,
            damping_ratio: 0.002,
            damping_ratio_std: 1e-5,
            shape: shape.to_vec(),
        }
    }

    fn p(f: f64, shape: &[f64]) -> PredictedMode {
        PredictedMode {
            frequency_hz: f,
            linear_frequency_hz: f,
            damping_ratio: 0.00175,
            shape: shape.to_vec(),
        }
    }

    #[test]
    fn thesis_error_figures() {
        // A3.4: 5.73 vs 5.70 rad/s is 0.52 %, 9.97 vs 9.95 is 0.20 %
        let tau = std::f64::consts::TAU;
        let rows = match_modes(
            &[m(9.95 / tau, &[0.0, 1.0]), m(5.70 / tau, &[1.0, 0.0])],
            &[p(5.73 / tau, &[1.0, 0.0]), p(9.97 / tau, &[0.0, 1.0])],
        );
        assert_eq!(rows.len(), 2);
        assert!((rows[0].error_percent - (5.73 - 5.70) / 5.73 * 100.0).abs() < 1e-9);
        assert!((rows[0].error_percent - 0.52).abs() < 0.005);
        assert!((rows[1].error_percent - 0.20).abs() < 0.005);
        assert!((rows[0].mac - 1.0).abs() < 1e-12);
    }

    #[test]
    fn shapes_break_frequency_ties() {
        // two close predicted modes: the shape decides
        let rows = match_modes(
            &[m(1.01, &[0.0, 1.0])],
            &[p(1.0, &[1.0, 0.05]), p(1.02, &[0.05, 1.0])],
        );
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].predicted_hz, 1.02);
    }

    #[test]
    fn mac_is_scale_and_sign_invariant() {
        assert!((mac(&[1.0, 2.0], &[-2.0, -4.0]) - 1.0).abs() < 1e-15);
        assert!(mac(&[1.0, 0.0], &[0.0, 1.0]).abs() < 1e-15);
        assert!(mac(&[], &[]).is_nan());
    }
}
