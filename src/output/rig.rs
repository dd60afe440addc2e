//! An updated rig file (`analyze --write-rig F.toml`; the name is the
//! user's): the rig's own text with the fitted joint parameters
//! ([`crate::rig_write`]), written atomically.

use crate::error::{Error, Result};
use crate::files::atomic::write_atomic;
use crate::model::arm::Arm;
use std::path::Path;

/// Write the rig read from `rig_path` with `arm`'s joint parameters to `out`.
pub(crate) fn write_rig(out: &Path, rig_path: &Path, arm: &Arm, note: &str) -> Result<()> {
    let text = std::fs::read_to_string(rig_path).map_err(|e| Error::io(rig_path, e))?;
    let body = crate::rig_write::rig_with_joints(&text, rig_path, arm, note)?;
    write_atomic(out, body.as_bytes())
}
