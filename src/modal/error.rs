//! What can go wrong in the modal layer: reading a record, choosing the
//! segment, finding lines, fitting. [`ModalError`] says what is wrong; the
//! crate error wraps it with the record's path
//! ([`crate::Error::Stage`], rendered `"{path}: {error}"`;
//! [`crate::Error::stage_error`] gives it back).

/// A numerical method of the modal layer failed (a singular system, a pole
/// out of range). Outside a record (the planner) it becomes
/// [`crate::Error::Numerical`] with the same text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("numerical failure: {0}")]
pub struct NumericalFailure(pub String);

impl From<NumericalFailure> for crate::Error {
    fn from(e: NumericalFailure) -> Self {
        crate::Error::Numerical(e.0)
    }
}

/// Why a record could not be read or identified.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModalError {
    // ---- reading a file -----------------------------------------------------
    /// No header line followed by numeric rows.
    #[error("no header line followed by numeric rows (expected CSV or TSV with a header)")]
    NoHeader,
    /// The requested time column is not in the header.
    #[error("no time column `{name}` (columns: {available})")]
    NoTimeColumn { name: String, available: String },
    /// Neither `time_s` nor `t` is in the header.
    #[error(
        "no time column `time_s` or `t` (columns: {available}); choose one with --time-column"
    )]
    NoDefaultTimeColumn { available: String },
    /// A requested signal column is not in the header.
    #[error("no column `{name}` (columns: {available})")]
    NoColumn { name: String, available: String },
    /// No column asked for and no `q*_rad` column.
    #[error("no signal columns (no `q*_rad` column; choose with --columns; columns: {available})")]
    NoSignalColumns { available: String },
    /// No row carries a time.
    #[error("no data rows with a time")]
    NoDataRows,
    /// A file of a lab format (LabVIEW `.lvm`, NumPy `.npy`, UFF type 58)
    /// that breaks its format: `at` names the line, key or dataset.
    #[error("{format}: {at}: {what}")]
    Format {
        format: &'static str,
        at: String,
        what: String,
    },
    /// A record whose file holds no sample times (plain columns, a NumPy
    /// array) read without `--rate-hz`.
    #[error("{what} holds no sample times: give the sampling rate with --rate-hz{hint}")]
    NeedsRate { what: String, hint: String },
    /// A sampling rate that is not a positive finite number.
    #[error("sampling rate {rate_hz} Hz: must be positive and finite")]
    BadRate { rate_hz: f64 },

    // ---- the record ---------------------------------------------------------
    /// A record without channels.
    #[error("no signal channels")]
    NoChannels,
    /// A channel whose length differs from the time column's.
    #[error("channel `{channel}` has {values} values for {times} times")]
    ChannelLength {
        channel: String,
        values: usize,
        times: usize,
    },
    /// Times that repeat, go backwards or are not finite.
    #[error("time is not strictly increasing at sample {sample} ({before} then {after})")]
    TimeNotIncreasing {
        sample: usize,
        before: f64,
        after: f64,
    },
    /// Fewer than 16 samples in the whole record.
    #[error("{samples} samples: too short to analyse (need at least 16)")]
    TooFewSamples { samples: usize },
    /// The uniform grid of the median interval would be absurdly long.
    #[error(
        "{samples} samples spread over {span_s:.6e} s with a median interval of {dt_s:.3e} s: \
         the record is mostly gaps (a stray time value?)"
    )]
    MostlyGaps {
        samples: usize,
        span_s: f64,
        dt_s: f64,
    },

    // ---- the segment --------------------------------------------------------
    /// The requested window lies outside the record.
    #[error(
        "the analysis window {} .. {} s does not overlap the record {:.3} .. {:.3} s",
        bound(.from_s, "start"),
        bound(.to_s, "end"),
        .record_s[0],
        .record_s[1]
    )]
    WindowOutsideRecord {
        from_s: Option<f64>,
        to_s: Option<f64>,
        record_s: [f64; 2],
    },
    /// Fewer than 16 samples in the segment.
    #[error("segment {from_s:.3} .. {to_s:.3} s holds {samples} samples: too short to analyse")]
    SegmentTooShort {
        from_s: f64,
        to_s: f64,
        samples: usize,
    },
    /// A channel with fewer than 16 finite values in the segment.
    #[error(
        "channel `{channel}` has {values} values in {from_s:.3} .. {to_s:.3} s: too short to analyse"
    )]
    ChannelTooShort {
        channel: String,
        values: usize,
        from_s: f64,
        to_s: f64,
    },

    // ---- lines and fit ------------------------------------------------------
    /// No spectral line stands above the noise.
    #[error("no spectral line above the noise in {from_s:.3} .. {to_s:.3} s")]
    NoLine { from_s: f64, to_s: f64 },
    /// Fewer finite samples than the fit has parameters (plus ten).
    #[error("{samples} samples for {params} parameters: too short to analyse")]
    TooFewSamplesForParameters { samples: usize, params: usize },
    /// Too few samples for the output-only estimator's covariances.
    #[error(
        "segment {from_s:.3} .. {to_s:.3} s: {samples} samples after decimation, the output-only \
         estimator needs {needed} (a record of many periods of its lowest line)"
    )]
    TooShortForOutputOnly {
        from_s: f64,
        to_s: f64,
        samples: usize,
        needed: usize,
    },
    /// No column of stable poles in the output-only stabilization diagram.
    #[error(
        "segment {from_s:.3} .. {to_s:.3} s: no mode stable over the output-only estimator's \
         model orders (is the motion a free decay? try --method free-decay)"
    )]
    NoStableMode { from_s: f64, to_s: f64 },
    /// The fit or its uncertainty failed numerically on the segment.
    #[error("segment {from_s:.3} .. {to_s:.3} s: {source}")]
    Fit {
        from_s: f64,
        to_s: f64,
        #[source]
        source: NumericalFailure,
    },
}

/// A window bound as the user gave it, or the record's own.
fn bound(v: &Option<f64>, open: &str) -> String {
    v.map_or(open.to_string(), |v| format!("{v}"))
}

impl ModalError {
    /// This error on the record at `path` (the crate error).
    pub(crate) fn at(self, path: impl Into<std::path::PathBuf>) -> crate::Error {
        crate::Error::stage(Some(path.into()), self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn renders_as_before_with_the_path_in_front() {
        let e = ModalError::WindowOutsideRecord {
            from_s: Some(50.0),
            to_s: None,
            record_s: [0.0, 19.966666],
        }
        .at("synthetic.csv");
        assert_eq!(
            e.to_string(),
            "synthetic.csv: the analysis window 50 .. end s does not overlap the record 0.000 .. 19.967 s"
        );
        let e = ModalError::Fit {
            from_s: 1.0,
            to_s: 2.5,
            source: NumericalFailure("covariance: non-finite information matrix".into()),
        }
        .at("q.csv");
        assert_eq!(
            e.to_string(),
            "q.csv: segment 1.000 .. 2.500 s: numerical failure: covariance: non-finite information matrix"
        );
    }
}
