//! Debug frames: PNG images of what a stage saw, written atomically. The
//! detector's (threshold, blobs, fits: [`super::names::detect_debug_frame`])
//! are written by the pipeline's workers; the tracker's (identities:
//! [`super::names::track_debug_frame`]) by `modecap track`; `inspect`'s
//! annotated frame ([`super::names::INSPECT_PNG`]) by [`write_inspect_png`].

use super::atomic::write_atomic;
use crate::error::{Error, Result};
use std::path::Path;

/// Encode `img` as PNG and write it to `path` atomically.
pub fn write_png<P, C>(path: &Path, img: &image::ImageBuffer<P, C>) -> Result<()>
where
    P: image::PixelWithColorType,
    [P::Subpixel]: image::EncodableLayout,
    C: std::ops::Deref<Target = [P::Subpixel]>,
{
    let mut bytes = Vec::new();
    img.write_to(
        &mut std::io::Cursor::new(&mut bytes),
        image::ImageFormat::Png,
    )
    .map_err(|e| Error::input(path, format!("cannot encode the debug frame: {e}")))?;
    write_atomic(path, &bytes)
}

/// `inspect`'s annotated frame in `dir` (the detector's debug drawing of
/// the proposal run on the frame); returns its path.
pub fn write_inspect_png(
    dir: &Path,
    inspection: &crate::detect::inspect::Inspection,
) -> Result<std::path::PathBuf> {
    let path = dir.join(super::names::INSPECT_PNG);
    let img = crate::detect::debug::render(&inspection.image, &inspection.analysis);
    write_png(&path, &img)?;
    Ok(path)
}
