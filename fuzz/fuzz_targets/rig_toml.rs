//! Rig TOML: any text gives a rig or a typed error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(rig) = modecap::rig::Rig::from_toml_str(text, "fuzz.toml") {
            // an accepted rig must be usable by the model without panicking
            if let Some(arm) = &rig.arm {
                let q = vec![0.3; arm.dof()];
                let _ = modecap::model::modes::modal_model(arm, &q);
            }
        }
    }
});
