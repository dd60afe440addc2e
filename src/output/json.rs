//! Pretty JSON written atomically; the error names the file.

use super::OutputError;
use crate::error::Result;
use crate::files::atomic::write_atomic;
use serde::Serialize;
use std::path::Path;

/// Write `value` as pretty JSON to `path`, atomically, with a final newline
/// when `newline` (NaN and infinities become null).
pub(crate) fn write_json<T: Serialize + ?Sized>(
    path: &Path,
    value: &T,
    newline: bool,
) -> Result<()> {
    let name = path.file_name().map_or_else(
        || path.display().to_string(),
        |f| f.to_string_lossy().into(),
    );
    let mut text = json_text(value, &name)?;
    if newline {
        text.push('\n');
    }
    write_atomic(path, text.as_bytes())
}

/// `value` as pretty JSON (NaN and infinities become null); an error names
/// `what` (the file or the command).
pub(crate) fn json_text<T: Serialize + ?Sized>(value: &T, what: &str) -> Result<String> {
    serde_json::to_string_pretty(value).map_err(|e| {
        OutputError::Json {
            what: what.to_string(),
            message: e.to_string(),
        }
        .into()
    })
}
