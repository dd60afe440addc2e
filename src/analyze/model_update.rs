//! The model updated from the video: the rig's joint stiffnesses and
//! damping ratios fitted ([`crate::model::update`]) so that the model's
//! modes at the measured posture and amplitude
//! ([`super::predict::predict_at_amplitude`]) match the measured ones.

use super::predict::{predict_at_amplitude, Prediction};
use crate::error::Result;
use crate::modal::ModalResult;
use crate::model::arm::Arm;
use crate::model::update::{
    update_model, JointUpdate, ModePrediction, ModeTarget, Posture, UpdatedModel,
};
use crate::report::UnobservableMode;
use crate::warning::Warning;
use nalgebra::DMatrix;

/// The updated model for the measured modes paired in `prediction`, and
/// for the modes above the Nyquist frequency seen through their aliases
/// (`unobservable`: each alias's implied frequency and damping ratio, with
/// their stds, is one more target), or None (with a warning) where no mode
/// was paired or the fit failed; a warning names the parameters the modes
/// do not determine, another the damping ratios fitted only loosely.
/// `posture_cov_rad2`: the covariance of `posture_rad`'s error
/// ([`super::posture`]), carried into the stds.
pub(crate) fn updated_model(
    arm: &Arm,
    posture_rad: &[f64],
    posture_cov_rad2: Option<&DMatrix<f64>>,
    modal: &ModalResult,
    prediction: &Prediction,
    unobservable: &[UnobservableMode],
    warnings: &mut Vec<Warning>,
) -> Option<UpdatedModel> {
    if prediction.pairs.is_empty() {
        return None;
    }
    let rate_hz = modal.rate_hz;
    let measured = prediction.pairs.iter().map(|&(m, j)| {
        let e = &modal.modes[m];
        let target = ModeTarget {
            frequency_hz: e.frequency_hz,
            frequency_std_hz: e.frequency_std_hz,
            damping_ratio: e.damping_ratio,
            damping_ratio_std: e.damping_ratio_std,
        };
        (target, j)
    });
    let aliased = unobservable.iter().filter_map(|u| {
        let a = u.alias.as_ref()?;
        let target = ModeTarget {
            frequency_hz: a.implied_hz,
            frequency_std_hz: a.implied_std_hz,
            damping_ratio: a.damping_ratio,
            damping_ratio_std: a.damping_ratio_std,
        };
        Some((target, u.mode.checked_sub(1)?))
    });
    let (targets, model_modes): (Vec<ModeTarget>, Vec<usize>) = measured
        .chain(aliased)
        .filter(|(_, j)| *j < prediction.modes.len())
        .unzip();
    let predict = |a: &Arm, posture: &[f64]| -> Result<Vec<ModePrediction>> {
        let p = predict_at_amplitude(a, posture, modal, rate_hz)?;
        Ok(model_modes
            .iter()
            .map(|&j| ModePrediction {
                frequency_hz: p.modes[j].frequency_hz,
                damping_ratio: p.modes[j].damping_ratio,
            })
            .collect())
    };
    let posture = Posture {
        rad: posture_rad,
        covariance_rad2: posture_cov_rad2,
    };
    match update_model(arm, &targets, &predict, posture) {
        Ok(u) => {
            let held = |determined: fn(&JointUpdate) -> bool| -> Vec<usize> {
                u.joints
                    .iter()
                    .enumerate()
                    .filter(|(_, j)| !determined(j))
                    .map(|(i, _)| i + 1)
                    .collect()
            };
            let (stiffness, damping) = (
                held(|j| j.stiffness_determined),
                held(|j| j.damping_determined),
            );
            if !stiffness.is_empty() || !damping.is_empty() {
                warnings.push(Warning::ParametersNotDetermined {
                    modes: targets.len(),
                    stiffness,
                    damping,
                });
            }
            let (joints, relative_std) = u.poorly_determined_damping();
            if !joints.is_empty() {
                warnings.push(Warning::DampingPoorlyDetermined {
                    joints,
                    relative_std,
                });
            }
            Some(u)
        }
        Err(e) => {
            warnings.push(Warning::UpdateFailed {
                message: e.to_string(),
            });
            None
        }
    }
}
