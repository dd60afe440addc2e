//! modecap's errors as Python exceptions: a `ModecapError` base and one
//! subclass per layer, each carrying the message the CLI prints (file,
//! frame or key named). A panic in the library never crosses into Python:
//! [`guard`] catches it and raises a `ModecapError`.

use modecap::Error;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;

create_exception!(modecap, ModecapError, PyException, "Any error of modecap.");
create_exception!(
    modecap,
    RigError,
    ModecapError,
    "A rig file (or TOML string) is malformed or holds an impossible value; the key is named."
);
create_exception!(modecap, SourceError, ModecapError, "An input (video, image sequence, record, file) is missing or unusable; the path (and frame) is named.");
create_exception!(
    modecap,
    DetectError,
    ModecapError,
    "Target detection failed."
);
create_exception!(
    modecap,
    TrackError,
    ModecapError,
    "Tracking failed (frame order, identities); the frame is named."
);
create_exception!(
    modecap,
    ModalError,
    ModecapError,
    "Modal identification failed."
);
create_exception!(
    modecap,
    ModelError,
    ModecapError,
    "The dynamic model failed (bad posture, integrator, eigen-solver)."
);
create_exception!(
    modecap,
    AnalyzeError,
    ModecapError,
    "The analysis of a recording failed."
);
create_exception!(
    modecap,
    SynthError,
    ModecapError,
    "The digital twin could not be rendered."
);

/// The layer a call belongs to: where an error that names no layer of its
/// own (a bad argument, a numerical failure) is raised.
#[derive(Debug, Clone, Copy)]
pub enum Layer {
    Rig,
    Source,
    Detect,
    Track,
    Modal,
    Model,
    Analyze,
    Synth,
}

fn raise(layer: Layer, message: String) -> PyErr {
    match layer {
        Layer::Rig => RigError::new_err(message),
        Layer::Source => SourceError::new_err(message),
        Layer::Detect => DetectError::new_err(message),
        Layer::Track => TrackError::new_err(message),
        Layer::Modal => ModalError::new_err(message),
        Layer::Model => ModelError::new_err(message),
        Layer::Analyze => AnalyzeError::new_err(message),
        Layer::Synth => SynthError::new_err(message),
    }
}

/// The message the CLI prints for `e` (without its `error: ` prefix):
/// the error and each cause it does not already contain.
pub fn message(e: &(dyn std::error::Error + 'static)) -> String {
    let mut msg = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !msg.contains(&text) {
            msg.push_str(&format!(": {text}"));
        }
        cause = c.source();
    }
    msg
}

/// A library error as the exception of its layer.
pub fn to_py(layer: Layer, e: Error) -> PyErr {
    if matches!(e, Error::Cancelled) {
        // the library stops on request only when Ctrl-C asked it to
        return pyo3::exceptions::PyKeyboardInterrupt::new_err(e.to_string());
    }
    let text = message(&e);
    let layer = match &e {
        // reading a rig: a missing file too is the rig's error
        _ if matches!(layer, Layer::Rig) => Layer::Rig,
        Error::Rig { .. } => Layer::Rig,
        Error::Io { .. } | Error::Input { .. } | Error::Frame { .. } => Layer::Source,
        Error::Stage { .. } if e.stage_error::<modecap::modal::ModalError>().is_some() => {
            Layer::Modal
        }
        Error::Stage { .. }
            if e.stage_error::<modecap::modal::planner::PlannerError>()
                .is_some() =>
        {
            Layer::Modal
        }
        Error::Stage { .. } if e.stage_error::<modecap::track::TrackError>().is_some() => {
            Layer::Track
        }
        Error::Stage { .. } if e.stage_error::<modecap::model::ModelError>().is_some() => {
            Layer::Model
        }
        Error::Stage { .. } if e.stage_error::<modecap::synth::SynthError>().is_some() => {
            Layer::Synth
        }
        Error::Stage { .. } if e.stage_error::<modecap::analyze::AnalyzeError>().is_some() => {
            Layer::Analyze
        }
        // the detection workers
        Error::Stage { .. }
            if e.stage_error::<modecap::pipeline::PipelineError>()
                .is_some() =>
        {
            Layer::Detect
        }
        // the camera's scale and lens are the rig's
        Error::Stage { .. } if e.stage_error::<modecap::camera::CameraError>().is_some() => {
            Layer::Rig
        }
        // the joint angles, the output layer, the batch: the call's layer
        Error::Stage { .. } => layer,
        Error::Invalid(_) | Error::Numerical(_) | Error::Cancelled => layer,
    };
    raise(layer, text)
}

/// Run `f`, turning a library error into its exception and a panic into a
/// `ModecapError` (never an abort of the interpreter).
pub fn guard<T>(layer: Layer, f: impl FnOnce() -> modecap::Result<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(to_py(layer, e)),
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(ModecapError::new_err(format!(
                "internal error in modecap (please report it): {what}"
            )))
        }
    }
}

/// A bad argument of the binding itself, raised as the layer's error.
pub fn invalid(layer: Layer, message: impl Into<String>) -> PyErr {
    raise(layer, message.into())
}

/// Add the exception classes to the module.
pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("ModecapError", py.get_type::<ModecapError>())?;
    m.add("RigError", py.get_type::<RigError>())?;
    m.add("SourceError", py.get_type::<SourceError>())?;
    m.add("DetectError", py.get_type::<DetectError>())?;
    m.add("TrackError", py.get_type::<TrackError>())?;
    m.add("ModalError", py.get_type::<ModalError>())?;
    m.add("ModelError", py.get_type::<ModelError>())?;
    m.add("AnalyzeError", py.get_type::<AnalyzeError>())?;
    m.add("SynthError", py.get_type::<SynthError>())?;
    Ok(())
}
