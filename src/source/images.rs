//! Image sequences: a directory, a glob pattern or a single file of PNG,
//! BMP/DIB, TIFF or JPEG images, in natural order (`img2` before `img10`).
//! The frame number is the last run of digits in the file name, so a
//! missing number is a dropped frame, and time = frame / fps (or the
//! sidecar's time). Decoding is deferred ([`Pending::Decode`]) so that it
//! can run on the pipeline's workers.

use super::FrameProblem;
use super::{
    check_dimensions, to_frame_images, Frame, FrameImages, FrameSource, Pending, SourceInfo,
    SourceKind, SourceOptions, TimeSource,
};
use crate::error::{Error, Result};
use crate::warning::Warning;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const EXTENSIONS: [&str; 7] = ["png", "bmp", "dib", "tif", "tiff", "jpg", "jpeg"];

/// Is the path's extension one of the supported image formats?
pub fn is_image_file(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// The last run of ASCII digits in a file name's stem.
pub(crate) fn frame_number(p: &Path) -> Option<u64> {
    let stem = p.file_stem()?.to_str()?;
    let b = stem.as_bytes();
    let end = b.iter().rposition(|c| c.is_ascii_digit())? + 1;
    let start = b[..end]
        .iter()
        .rposition(|c| !c.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

/// Natural-order key: digit runs compare as numbers.
fn natural_key(s: &str) -> Vec<(String, u128)> {
    let mut out = Vec::new();
    let mut text = String::new();
    let mut num: Option<u128> = None;
    for c in s.chars() {
        if let Some(d) = c.to_digit(10) {
            num = Some(
                num.unwrap_or(0)
                    .saturating_mul(10)
                    .saturating_add(d as u128),
            );
        } else {
            if let Some(n) = num.take() {
                out.push((std::mem::take(&mut text), n));
            }
            text.push(c);
        }
    }
    out.push((text, num.unwrap_or(0)));
    out
}

/// Sort paths in natural order of their file names.
pub fn natural_sort(paths: &mut [PathBuf]) {
    paths.sort_by_cached_key(|p| {
        (
            natural_key(
                &p.file_name()
                    .map(|f| f.to_string_lossy().into_owned())
                    .unwrap_or_default(),
            ),
            p.clone(),
        )
    });
}

/// An image sequence on disk.
pub(crate) struct ImageSequence {
    info: SourceInfo,
    files: Vec<(u64, PathBuf)>,
    next: usize,
    fps: Option<f64>,
    sidecar: Option<Arc<BTreeMap<u64, f64>>>,
    opts: SourceOptions,
    notes: Vec<Warning>,
}

fn list(path: &Path) -> Result<Vec<PathBuf>> {
    let s = path.to_string_lossy();
    let mut files = Vec::new();
    if path.is_dir() {
        let rd = std::fs::read_dir(path).map_err(|e| Error::io(path, e))?;
        for e in rd {
            let e = e.map_err(|e| Error::io(path, e))?;
            let p = e.path();
            if p.is_file() && is_image_file(&p) {
                files.push(p);
            }
        }
    } else if s.contains(['*', '?', '[']) {
        let g = glob::glob(&s).map_err(|e| Error::input(path, format!("bad glob pattern: {e}")))?;
        for p in g.flatten() {
            if p.is_file() {
                files.push(p);
            }
        }
    } else {
        files.push(path.to_path_buf());
    }
    Ok(files)
}

impl ImageSequence {
    pub fn open(path: &Path, opts: &SourceOptions) -> Result<Self> {
        let mut files = list(path)?;
        if files.is_empty() {
            return Err(Error::input(
                path,
                "no images found (PNG, BMP/DIB, TIFF or JPEG files are read)",
            ));
        }
        natural_sort(&mut files);
        let mut notes = Vec::new();
        let numbered: Vec<Option<u64>> = files.iter().map(|p| frame_number(p)).collect();
        let mut out: Vec<(u64, PathBuf)> = Vec::with_capacity(files.len());
        if numbered.iter().all(|n| n.is_some()) {
            let mut seen = std::collections::BTreeSet::new();
            for (p, n) in files.into_iter().zip(numbered) {
                let n = n.unwrap_or(0);
                if !seen.insert(n) {
                    notes.push(Warning::DuplicateFrameNumber { file: p, frame: n });
                    continue;
                }
                out.push((n, p));
            }
            out.sort_by_key(|(n, _)| *n);
        } else {
            notes.push(Warning::UnnumberedFiles);
            out = files
                .into_iter()
                .enumerate()
                .map(|(i, p)| (i as u64, p))
                .collect();
        }
        // the frame size, from the first readable header
        let mut size = None;
        let mut first_err = None;
        for (_, p) in &out {
            match header_dimensions(p) {
                Ok(wh) => {
                    size = Some(wh);
                    break;
                }
                Err(e) => {
                    first_err.get_or_insert(e);
                }
            }
        }
        let Some((width, height)) = size else {
            let why = first_err
                .map(|e| format!(" (first: {e})"))
                .unwrap_or_default();
            return Err(Error::input(
                path,
                format!("none of the images can be read{why}"),
            ));
        };
        check_dimensions(&out[0].1, out[0].0, width, height, opts)
            .map_err(|e| Error::input(path, e.to_string()))?;
        let sidecar = opts
            .timestamps
            .as_ref()
            .map(|p| super::timing::read_sidecar(p))
            .transpose()?
            .map(Arc::new);
        let fps = opts.fps_override.or(opts.fps_default);
        let time_source = if sidecar.is_some() {
            TimeSource::Sidecar
        } else if fps.is_some() {
            TimeSource::Rate
        } else {
            notes.push(Warning::NoFrameRate);
            TimeSource::FrameNumber
        };
        Ok(ImageSequence {
            info: SourceInfo {
                path: path.to_path_buf(),
                kind: SourceKind::ImageSequence,
                width,
                height,
                frames_hint: Some(out.len() as u64),
                nominal_fps: fps,
                time_source,
                decoder: "image-rs".into(),
            },
            files: out,
            next: 0,
            fps,
            sidecar,
            opts: opts.clone(),
            notes,
        })
    }
}

fn header_dimensions(p: &Path) -> Result<(u32, u32)> {
    let r = image::ImageReader::open(p).map_err(|e| Error::io(p, e))?;
    let r = r.with_guessed_format().map_err(|e| Error::io(p, e))?;
    r.into_dimensions()
        .map_err(|e| Error::input(p, e.to_string()))
}

/// A JPEG (SOI marker first) without an EOI marker (FF D9) near its end.
fn jpeg_is_truncated(bytes: &[u8]) -> bool {
    if !bytes.starts_with(&[0xFF, 0xD8]) {
        return false;
    }
    // some writers pad after EOI; look in the last 64 bytes
    let tail = &bytes[bytes.len().saturating_sub(64)..];
    !tail.windows(2).any(|w| w == [0xFF, 0xD9])
}

/// Decode one file into the chosen channel, checking its size first.
pub(crate) fn decode_file(
    p: &Path,
    frame: u64,
    expect: Option<(u32, u32)>,
    opts: &SourceOptions,
) -> Result<FrameImages> {
    // one read of the file: header, truncation check and decode from memory
    let bytes = std::fs::read(p).map_err(|e| Error::Frame {
        path: p.to_path_buf(),
        frame,
        problem: FrameProblem::Unreadable(e.to_string()),
    })?;
    decode_bytes(&bytes, p, frame, expect.map(|e| (e, "sequence's")), opts)
}

/// Decode one encoded image (a file's bytes, or a video's JPEG packet) into
/// the chosen channel: its header is read first, and a frame of the wrong
/// size (`expect`: the size and whose it is, for the message), of absurd
/// dimensions or cut off is refused before anything is decoded.
pub(crate) fn decode_bytes(
    bytes: &[u8],
    p: &Path,
    frame: u64,
    expect: Option<((u32, u32), &'static str)>,
    opts: &SourceOptions,
) -> Result<FrameImages> {
    let ferr = |problem: FrameProblem| Error::Frame {
        path: p.to_path_buf(),
        frame,
        problem,
    };
    let reader = || {
        image::ImageReader::new(std::io::Cursor::new(bytes))
            .with_guessed_format()
            .map_err(|e| ferr(FrameProblem::UnknownFormat(e.to_string())))
    };
    let (w, h) = reader()?
        .into_dimensions()
        .map_err(|e| ferr(FrameProblem::Unreadable(e.to_string())))?;
    check_dimensions(p, frame, w, h, opts)?;
    if let Some(((ew, eh), whose)) = expect {
        if (w, h) != (ew, eh) {
            return Err(ferr(FrameProblem::WrongSize {
                got: (w, h),
                expected: (ew, eh),
                whose,
            }));
        }
    }
    if jpeg_is_truncated(bytes) {
        // the JPEG decoder fills a cut-off image with grey and says nothing:
        // that would be a silently wrong frame
        return Err(ferr(FrameProblem::TruncatedJpeg));
    }
    let mut r = reader()?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(opts.max_side_px);
    limits.max_image_height = Some(opts.max_side_px);
    limits.max_alloc = Some(opts.max_pixels.saturating_mul(8));
    r.limits(limits);
    let img = r
        .decode()
        .map_err(|e| ferr(FrameProblem::Undecodable(e.to_string())))?;
    Ok(to_frame_images(img, opts))
}

impl FrameSource for ImageSequence {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn notes(&self) -> Vec<Warning> {
        self.notes.clone()
    }

    fn next_pending(&mut self) -> Option<Pending> {
        let (frame, path) = self.files.get(self.next)?.clone();
        self.next += 1;
        let time_s = match (&self.sidecar, self.fps) {
            (Some(sc), _) => match sc.get(&frame) {
                Some(&t) => t,
                None => {
                    return Some(Pending::Ready(Err(Error::Frame {
                        path,
                        frame,
                        problem: FrameProblem::NoTimestamp,
                    })))
                }
            },
            (None, Some(fps)) => frame as f64 / fps,
            (None, None) => frame as f64,
        };
        let expect = Some((self.info.width, self.info.height));
        let opts = self.opts.clone();
        Some(Pending::Decode(Box::new(move || {
            let images = decode_file(&path, frame, expect, &opts)?;
            Ok(Frame::from_images(frame, time_s, images))
        })))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_numbers_and_natural_order() {
        assert_eq!(frame_number(Path::new("IMG00042.jpg")), Some(42));
        assert_eq!(frame_number(Path::new("run2_frame_0007.png")), Some(7));
        assert_eq!(frame_number(Path::new("a.png")), None);
        let mut v: Vec<PathBuf> = ["f10.png", "f2.png", "f1.png"]
            .iter()
            .map(PathBuf::from)
            .collect();
        natural_sort(&mut v);
        assert_eq!(
            v,
            ["f1.png", "f2.png", "f10.png"]
                .iter()
                .map(PathBuf::from)
                .collect::<Vec<_>>()
        );
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod truncation_tests {
    use super::*;

    #[test]
    fn a_cut_off_jpeg_is_a_skipped_frame_not_a_grey_one() {
        let dir = tempfile::tempdir().unwrap();
        let img = image::GrayImage::from_fn(64, 48, |x, y| image::Luma([(x * 3 + y) as u8]));
        let p = dir.path().join("frame_000001.jpg");
        img.save(&p).unwrap();
        let whole = std::fs::read(&p).unwrap();
        assert!(!jpeg_is_truncated(&whole));
        assert!(decode_file(&p, 1, Some((64, 48)), &SourceOptions::default()).is_ok());
        std::fs::write(&p, &whole[..whole.len() * 2 / 3]).unwrap();
        let e = decode_file(&p, 1, Some((64, 48)), &SourceOptions::default()).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("frame_000001.jpg")
                && msg.contains("frame 1")
                && msg.contains("truncated"),
            "{msg}"
        );
        assert!(!jpeg_is_truncated(b"\\x89PNG not a jpeg"));
    }
}
