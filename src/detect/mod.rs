//! Detection: candidates -> label -> filter -> sub-pixel centroid, per frame.
//!
//! One step per file: [`contrast`] (candidates by local contrast at the
//! targets' scale: each pixel against the closing of the frame with an
//! element larger than the disk, its ring), [`threshold`] (the levels map
//! it fills, the noise, or a fixed level), [`label`] (8-connected
//! run-length components with stats), [`split`] (a component larger than
//! a target opened at the disk's scale, so that a disk joined to a seam or
//! a dark region is measured alone), [`faint`] (the same at a fainter
//! level, a region taken from there where its shape is a target's and the
//! strict level has none there), [`hue_level`] (the level of a colour
//! image: half its brightest region's chroma), [`in_grey`] (a target found
//! in a colour image measured in the grey image where it stands out more
//! there), [`filter`] (size, shape,
//! contrast, ROI, count), [`centroid`] (blurred-disk least squares on the
//! grey levels), [`debug_frame`] (annotated PNG frames).
//!
//! ```
//! use modecap::detect::Detector;
//! use modecap::rig::Rig;
//! let rig = Rig::from_toml_str("[camera]\npixels_per_meter = 1000.0\n[targets]\ndiameter_m = 0.02\n", "r.toml").unwrap();
//! let det = Detector::from_rig(&rig).unwrap();
//! let img = image::GrayImage::from_fn(64, 64, |x, y| {
//!     let d = (x as f64 - 30.3).hypot(y as f64 - 33.6);
//!     image::Luma([if d < 10.0 { 20 } else { 200 }])
//! });
//! let found = det.detect(&img);
//! assert_eq!(found.targets.len(), 1);
//! assert!((found.targets[0].x_px - 30.3).abs() < 0.1);
//! ```

pub mod centroid;
pub mod contrast;
pub mod debug_frame;
pub mod faint;
pub mod filter;
pub mod hue_level;
pub mod in_grey;
pub mod label;
pub mod ring;
pub mod split;
pub mod threshold;

use crate::error::{Error, Result};
use crate::rig::{Polarity, Rig, TargetShape, Threshold};
use crate::source::Frame;
use image::GrayImage;
use label::{Blob, Rect, Run};
use serde::Serialize;

pub use filter::Reason;

/// One accepted target in one frame, in image coordinates (pixel centres at
/// integers, y down).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Detection {
    /// Sub-pixel centre.
    pub x_px: f64,
    pub y_px: f64,
    /// Area of the thresholded blob.
    pub area_px: f64,
    /// Equivalent (or fitted) diameter.
    pub diameter_px: f64,
    /// 4 pi area / perimeter^2, or a moment-based equivalent: 1 for a disk.
    pub circularity: f64,
    /// Mean grey-level difference between background and target (>= 0).
    pub contrast: f64,
    /// With per-target colours: the target's colour (its number in
    /// `[targets] order`, 0 = the base pivot's), which fixes its identity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub color: Option<usize>,
}

#[cfg(test)]
impl Detection {
    /// A round 20 px detection at (x, y), for unit tests.
    pub(crate) fn at(x_px: f64, y_px: f64) -> Self {
        Detection {
            x_px,
            y_px,
            area_px: 300.0,
            diameter_px: 20.0,
            circularity: 1.0,
            contrast: 100.0,
            color: None,
        }
    }
}

/// A blob that was not accepted, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rejected {
    /// Blob-moment centre.
    pub x_px: f64,
    pub y_px: f64,
    pub area_px: f64,
    pub circularity: f64,
    pub contrast: f64,
    pub reason: Reason,
    /// Bounding box `[x0, y0, x1, y1]` (exclusive ends).
    pub bbox_px: [u32; 4],
}

/// Everything detected in one frame.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameDetections {
    /// Frame number (from the file name or the container), not the read index.
    pub frame: u64,
    pub time_s: f64,
    pub targets: Vec<Detection>,
    /// Blobs that were not targets (only those of at least `min_area_px`).
    pub rejected: Vec<Rejected>,
    /// How far the accepted targets are from the expected size and shape.
    pub summary: FrameSummary,
}

impl FrameDetections {
    /// One frame's detection result, stamped with the frame's number and time.
    pub fn from_analysis(frame: &Frame, a: Analysis) -> Self {
        FrameDetections {
            frame: frame.frame,
            time_s: frame.time_s,
            targets: a.targets,
            rejected: a.rejected,
            summary: a.summary,
        }
    }

    /// Detections without rejected blobs or a summary (for tests and for
    /// code that builds detections by other means).
    pub fn new(frame: u64, time_s: f64, targets: Vec<Detection>) -> Self {
        let summary = FrameSummary {
            accepted: targets.len(),
            ..FrameSummary::default()
        };
        FrameDetections {
            frame,
            time_s,
            targets,
            rejected: Vec::new(),
            summary,
        }
    }
}

/// Per-frame summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct FrameSummary {
    /// Connected components found (all sizes).
    pub blobs: usize,
    pub accepted: usize,
    /// Targets expected (`[targets] count`), if given.
    pub expected: Option<usize>,
    /// Largest |diameter / expected diameter - 1| among accepted targets.
    pub max_size_error: Option<f64>,
    /// Smallest circularity among accepted targets.
    pub min_circularity: Option<f64>,
    /// Accepted targets whose centre comes from the blob moments (fit failed).
    pub moment_fallbacks: usize,
    /// Threshold noise estimate, grey levels.
    pub noise_sigma: f64,
}

/// Settings of a [`Detector`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectorConfig {
    pub polarity: Polarity,
    pub threshold: Threshold,
    /// Region of interest `[x, y, width, height]`.
    pub roi_px: Option<[u32; 4]>,
    pub filter: filter::FilterConfig,
    /// Use the grey-level disk fit (else the background-subtracted
    /// grey-weighted centroid).
    pub fit: bool,
    /// Fit ellipses instead of disks (a camera at an angle to the plane;
    /// `[targets] shape`, by default on with a `[camera]` plane calibration).
    #[serde(skip_serializing_if = "is_false")]
    pub ellipse: bool,
    /// With a plane calibration: the image of the plane's horizon
    /// (homogeneous line, px), which moves each fitted ellipse's centre to
    /// the image of its disk's centre
    /// ([`crate::camera::homography::projected_centre`]). Computed from
    /// the calibration's points as given (lens distortion is not undone
    /// here: the shift is a few hundredths of a pixel, and the lens changes
    /// it by a fraction of that).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vanishing_line_px: Option<[f64; 3]>,
    /// With per-target colours (`[targets] order` of colours): how many;
    /// each colour's image ([`Frame::colors`]) then holds its one target.
    #[serde(skip_serializing_if = "is_zero")]
    pub per_target_colors: usize,
    /// The images are colour images (`[targets] color` or an `order` of
    /// colours, automatic threshold): each one's level is
    /// [`hue_level::hue_level`]'s, at most `threshold`'s fixed level.
    #[serde(skip_serializing_if = "is_false")]
    pub hue_image: bool,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl DetectorConfig {
    /// From a rig's `[targets]` and `[camera]` sections.
    pub fn from_rig(rig: &Rig) -> Result<Self> {
        let t = rig.targets_or_default();
        let scale = rig.nominal_scale_px_per_m();
        let plane = rig.plane_fit();
        let ellipse = match t.shape {
            Some(TargetShape::Ellipse) => true,
            Some(TargetShape::Disk) => false,
            None => plane.is_some(),
        };
        let vanishing_line_px = plane
            .filter(|_| ellipse)
            .map(|f| f.homography.vanishing_line_px());
        let expected = t.diameter_px.or(scale.map(|s| s * t.diameter_m));
        if let Some(d) = expected {
            if !(d.is_finite() && d >= 2.0) {
                return Err(Error::Rig {
                    path: rig.path.clone(),
                    key: "targets.diameter_m".into(),
                    message: format!(
                        "the expected target diameter is {d:.2} px: at least 2 px is needed"
                    ),
                });
            }
        }
        // a colour image's background is known (neutral pixels sit at
        // HUE_IMAGE_OFFSET): the automatic level is a chroma above it, not
        // half the span to white, which a target of moderate chroma never
        // reaches
        let threshold = match (&t.colors, t.threshold) {
            (Some(_), Threshold::Auto) => Threshold::Level(
                (crate::source::planes::HUE_IMAGE_OFFSET
                    + crate::source::planes::HUE_THRESHOLD_CHROMA)
                    .round() as u8,
            ),
            (_, th) => th,
        };
        Ok(DetectorConfig {
            polarity: t.polarity,
            threshold,
            roi_px: t.roi_px,
            filter: filter::FilterConfig {
                expected_diameter_px: expected,
                count: rig.expected_target_count(),
                ..filter::FilterConfig::default()
            },
            fit: true,
            ellipse,
            vanishing_line_px,
            per_target_colors: match &t.colors {
                Some(crate::rig::TargetColors::PerTarget(h)) => h.len(),
                _ => 0,
            },
            hue_image: t.colors.is_some() && t.threshold == Threshold::Auto,
        })
    }
}

/// A detector: configuration plus nothing mutable (share it across threads).
#[derive(Debug, Clone)]
pub struct Detector {
    pub config: DetectorConfig,
}

/// The full result of detecting in one image, with the intermediate data the
/// debug renderer needs.
#[derive(Debug, Clone)]
pub struct Analysis {
    pub targets: Vec<Detection>,
    pub rejected: Vec<Rejected>,
    pub summary: FrameSummary,
    pub levels: threshold::Levels,
    pub runs: Vec<Run>,
    /// Fitted radius of each target (for drawing).
    pub radii_px: Vec<f64>,
}

impl Detector {
    pub fn new(config: DetectorConfig) -> Self {
        Detector { config }
    }

    pub fn from_rig(rig: &Rig) -> Result<Self> {
        Ok(Detector::new(DetectorConfig::from_rig(rig)?))
    }

    fn tile_px(&self) -> u32 {
        match self.config.filter.expected_diameter_px {
            Some(d) => ((3.0 * d).round() as u32).clamp(24, 256),
            None => 64,
        }
    }

    /// Detect targets in a whole frame.
    pub fn detect_frame(&self, frame: &Frame) -> FrameDetections {
        FrameDetections::from_analysis(frame, self.analyse_frame(frame))
    }

    /// Detect in a frame: in its image, or with per-target colours in each
    /// colour's image (one target each, tagged with its colour).
    pub fn analyse_frame(&self, frame: &Frame) -> Analysis {
        let n = self.config.per_target_colors;
        if n == 0 || frame.colors.len() != n {
            let mut a = self.detect(&frame.image);
            if let (true, Some(grey)) = (self.config.hue_image, &frame.grey) {
                self.measure_in_grey(&frame.image, grey, &mut a.targets);
                a.radii_px = a.targets.iter().map(|t| 0.5 * t.diameter_px).collect();
            }
            return a;
        }
        let mut out: Option<Analysis> = None;
        for (k, img) in frame.colors.iter().enumerate() {
            let mut a = self.detect_counted(img, Some(1));
            for t in &mut a.targets {
                t.color = Some(k);
            }
            if let Some(grey) = &frame.grey {
                self.measure_in_grey(img, grey, &mut a.targets);
                a.radii_px = a.targets.iter().map(|t| 0.5 * t.diameter_px).collect();
            }
            match out.as_mut() {
                None => out = Some(a),
                Some(o) => {
                    o.targets.append(&mut a.targets);
                    o.rejected.append(&mut a.rejected);
                    o.runs.append(&mut a.runs);
                    o.radii_px.append(&mut a.radii_px);
                    o.summary.blobs += a.summary.blobs;
                    o.summary.moment_fallbacks += a.summary.moment_fallbacks;
                    o.summary.noise_sigma = o.summary.noise_sigma.max(a.summary.noise_sigma);
                }
            }
        }
        let mut a = out.unwrap_or_else(|| self.detect(&frame.image));
        a.summary.accepted = a.targets.len();
        self.summarise(&a.targets, &mut a.summary);
        a
    }

    /// Detect targets in an image.
    pub fn detect(&self, img: &GrayImage) -> Analysis {
        self.detect_counted(img, self.config.filter.count)
    }

    /// [`Detector::detect`] keeping at most `count` targets.
    fn detect_counted(&self, img: &GrayImage, count: Option<usize>) -> Analysis {
        let (w, h) = img.dimensions();
        let levels = self.levels(img, self.tile_px());
        let rect = match self.config.roi_px {
            Some(r) => Rect::from_xywh_clipped(r, w, h),
            None => Rect {
                x0: 0,
                y0: 0,
                x1: w,
                y1: h,
            },
        };
        self.detect_in(img, levels, rect, count)
    }

    /// The candidate levels of an image: its local contrast at the
    /// targets' scale ([`contrast::local_levels`]), the noise from tiles of
    /// `tile_px`.
    fn levels(&self, img: &GrayImage, tile_px: u32) -> threshold::Levels {
        let d = self.config.filter.expected_diameter_px;
        if self.config.hue_image {
            let auto =
                threshold::Levels::estimate(img, self.config.polarity, Threshold::Auto, tile_px);
            let l = hue_level::hue_level(img, d, auto.noise_sigma as f64);
            let l = match self.config.threshold {
                Threshold::Level(fixed) => l.min(fixed),
                Threshold::Auto => l,
            };
            return threshold::Levels {
                level: vec![l as f32; auto.level.len()],
                fixed: Some(l),
                ..auto
            };
        }
        contrast::local_levels(img, self.config.polarity, self.config.threshold, d, tile_px)
    }

    /// Tracker fast path: detect only inside the given windows (each of a
    /// few target diameters), with the background estimated per window and
    /// no count limit. Detections found in two overlapping windows are
    /// reported once.
    pub fn detect_in_windows(&self, frame: &Frame, windows: &[Rect]) -> FrameDetections {
        if self.config.per_target_colors > 0 {
            // each colour's image holds one target: no window needed
            return self.detect_frame(frame);
        }
        let img = &frame.image;
        let (w, h) = img.dimensions();
        let mut targets: Vec<Detection> = Vec::new();
        let mut rejected = Vec::new();
        let mut summary = FrameSummary::default();
        for win in windows {
            let r = Rect {
                x0: win.x0.min(w),
                y0: win.y0.min(h),
                x1: win.x1.min(w),
                y1: win.y1.min(h),
            };
            if r.is_empty() {
                continue;
            }
            let sub =
                image::imageops::crop_imm(img, r.x0, r.y0, r.x1 - r.x0, r.y1 - r.y0).to_image();
            let tile = (r.x1 - r.x0).max(r.y1 - r.y0);
            let levels = self.levels(&sub, tile);
            let a = self.detect_whole(&sub, levels);
            summary.blobs += a.summary.blobs;
            summary.noise_sigma = summary.noise_sigma.max(a.summary.noise_sigma);
            for mut d in a.targets {
                d.x_px += r.x0 as f64;
                d.y_px += r.y0 as f64;
                if !targets
                    .iter()
                    .any(|t| (t.x_px - d.x_px).hypot(t.y_px - d.y_px) < 0.5)
                {
                    targets.push(d);
                }
            }
            for mut j in a.rejected {
                j.x_px += r.x0 as f64;
                j.y_px += r.y0 as f64;
                j.bbox_px = [
                    j.bbox_px[0] + r.x0,
                    j.bbox_px[1] + r.y0,
                    j.bbox_px[2] + r.x0,
                    j.bbox_px[3] + r.y0,
                ];
                rejected.push(j);
            }
        }
        if let (true, Some(grey)) = (self.config.hue_image, &frame.grey) {
            self.measure_in_grey(img, grey, &mut targets);
        }
        summary.accepted = targets.len();
        self.summarise(&targets, &mut summary);
        FrameDetections {
            frame: frame.frame,
            time_s: frame.time_s,
            targets,
            rejected,
            summary,
        }
    }

    fn summarise(&self, targets: &[Detection], summary: &mut FrameSummary) {
        summary.expected = self.config.filter.count;
        if let Some(e) = self.config.filter.expected_diameter_px {
            summary.max_size_error = targets
                .iter()
                .map(|t| (t.diameter_px / e - 1.0).abs())
                .max_by(f64::total_cmp);
        }
        summary.min_circularity = targets.iter().map(|t| t.circularity).min_by(f64::total_cmp);
    }

    /// [`Detector::detect_in`] over the whole of `img` (a window cut from
    /// a frame), with no count limit.
    fn detect_whole(&self, img: &GrayImage, levels: threshold::Levels) -> Analysis {
        let (w, h) = img.dimensions();
        let whole = Rect {
            x0: 0,
            y0: 0,
            x1: w,
            y1: h,
        };
        self.detect_in(img, levels, whole, None)
    }

    fn detect_in(
        &self,
        img: &GrayImage,
        levels: threshold::Levels,
        rect: Rect,
        count: Option<usize>,
    ) -> Analysis {
        let pol = self.config.polarity;
        let (runs, labels, n) = self.candidates(img, &levels, rect);
        let blobs = label::blob_stats(img, &runs, &labels, n);
        let fcfg = filter::FilterConfig {
            count,
            ..self.config.filter.clone()
        };
        let mut rejected = Vec::new();
        let mut passed: Vec<(usize, filter::Measures)> = Vec::new();
        for (i, b) in blobs.iter().enumerate() {
            let (cx, cy) = b.centroid();
            let bg = levels.background_at(cx, cy);
            let contrast_rel = match pol {
                Polarity::Dark => (bg - b.mean_grey()) / bg.max(1.0),
                Polarity::Light => (b.mean_grey() - bg) / (255.0 - bg).max(1.0),
            };
            // touching the image (or ROI, or search window) border: possibly cut off
            let touches = b.bbox.x0 <= rect.x0
                || b.bbox.y0 <= rect.y0
                || b.bbox.x1 >= rect.x1
                || b.bbox.y1 >= rect.y1;
            // cut off by the edge of the image itself: the blob reaches it and
            // its centre lies within a target radius of it (a disk merged with
            // something dark that runs to the edge keeps its centre far inside)
            let r_target = fcfg
                .expected_diameter_px
                .map_or((b.area as f64 / std::f64::consts::PI).sqrt(), |d| 0.5 * d)
                + 2.0;
            let (iw, ih) = (img.width(), img.height());
            let cut = (b.bbox.x0 == 0 && cx < r_target)
                || (b.bbox.y0 == 0 && cy < r_target)
                || (b.bbox.x1 >= iw && (iw as f64) - cx < r_target)
                || (b.bbox.y1 >= ih && (ih as f64) - cy < r_target);
            let m = filter::Measures {
                area_px: b.area as f64,
                circularity: b.circularity(),
                contrast: contrast_rel,
                touches_border: touches,
                cut_by_image_edge: cut,
            };
            match fcfg.check(&m) {
                None => passed.push((i, m)),
                Some(r) => {
                    if (b.area as f64) >= fcfg.min_area_px {
                        rejected.push(reject(b, &m, r, bg, pol));
                    }
                }
            }
        }
        // ranked by their contrast in grey levels (a fraction of the full
        // scale), not relative to their surround: a dim patch of a dark
        // table against its dim surround is as deep, relatively, as a
        // target against its light ring, but not in grey levels
        let ranked: Vec<filter::Measures> = passed
            .iter()
            .map(|(i, m)| {
                let (cx, cy) = blobs[*i].centroid();
                let span = match pol {
                    Polarity::Dark => levels.background_at(cx, cy),
                    Polarity::Light => 255.0 - levels.background_at(cx, cy),
                };
                filter::Measures {
                    contrast: m.contrast * span.max(1.0) / 255.0,
                    ..*m
                }
            })
            .collect();
        let keep = fcfg.select(&ranked);
        let rows = RowIndex::new(&runs);
        // label of each pixel's run, for "foreign" pixel tests in the fit
        let mut targets = Vec::new();
        let mut radii = Vec::new();
        let mut fallbacks = 0;
        for ((i, m), k) in passed.iter().zip(keep) {
            let b = &blobs[*i];
            let (cx, cy) = b.centroid();
            let bg = levels.background_at(cx, cy);
            if !k {
                rejected.push(reject(b, m, Reason::Surplus, bg, pol));
                continue;
            }
            let lab = Labelling {
                runs: &runs,
                labels: &labels,
                rows: &rows,
            };
            let (x, y, d, fell_back) = self.fit_blob(img, b, *i, bg, &levels, &lab);
            fallbacks += fell_back as usize;
            radii.push(d / 2.0);
            targets.push(Detection {
                x_px: x,
                y_px: y,
                area_px: b.area as f64,
                diameter_px: d,
                circularity: m.circularity,
                contrast: (m.contrast
                    * match pol {
                        Polarity::Dark => bg,
                        Polarity::Light => 255.0 - bg,
                    })
                .max(0.0),
                color: None,
            });
        }
        let mut summary = FrameSummary {
            blobs: blobs.len(),
            accepted: targets.len(),
            moment_fallbacks: fallbacks,
            noise_sigma: levels.noise_sigma as f64,
            ..FrameSummary::default()
        };
        self.summarise(&targets, &mut summary);
        summary.expected = count;
        Analysis {
            targets,
            rejected,
            summary,
            levels,
            runs,
            radii_px: radii,
        }
    }
}

impl Detector {
    /// The candidate regions of `img` in `rect`: the labelled runs at the
    /// levels, and with an expected diameter split ([`split`]) and merged
    /// with the faint level's by shape ([`faint`]). The faint level's runs
    /// are extracted first and the strict ones found among them
    /// ([`label::extract_runs_within`]: the faint level holds every strict
    /// pixel), one scan of the frame for both.
    fn candidates(
        &self,
        img: &GrayImage,
        levels: &threshold::Levels,
        rect: Rect,
    ) -> faint::Labelled {
        let mut runs = Vec::new();
        let Some(d) = self.config.filter.expected_diameter_px else {
            label::extract_runs(img, levels, rect, &mut runs);
            let (labels, n) = label::label_runs(&runs);
            return (runs, labels, n);
        };
        let Some(faint_levels) = contrast::faint_levels(levels) else {
            label::extract_runs(img, levels, rect, &mut runs);
            let (labels, n) = label::label_runs(&runs);
            return split::separate(runs, labels, n, d);
        };
        let mut faint = Vec::new();
        label::extract_runs(img, &faint_levels, rect, &mut faint);
        label::extract_runs_within(img, levels, &faint, &mut runs);
        let (labels, n) = label::label_runs(&runs);
        let strict = split::separate(runs, labels, n, d);
        let (fl, fnum) = label::label_runs(&faint);
        faint::choose(strict, split::separate(faint, fl, fnum, d), d)
    }
}

/// A frame's labelled runs, for the fits' "own" and "foreign" pixels.
struct Labelling<'a> {
    runs: &'a [Run],
    labels: &'a [u32],
    rows: &'a RowIndex,
}

impl Detector {
    /// The centre of blob `i` (`b`): the grey-level fit (disk or ellipse),
    /// or its moments where that fails. Returns (x, y, diameter, whether it
    /// fell back to the moments).
    fn fit_blob(
        &self,
        img: &GrayImage,
        b: &Blob,
        i: usize,
        bg: f64,
        levels: &threshold::Levels,
        lab: &Labelling,
    ) -> (f64, f64, f64, bool) {
        let r_eq = (b.area as f64 / std::f64::consts::PI).sqrt();
        let (cx, cy) = b.centroid();
        let pol = self.config.polarity;
        if self.config.fit {
            let req = centroid::FitRequest {
                x_px: cx,
                y_px: cy,
                radius_px: r_eq,
                background: bg,
                noise_sigma: levels.noise_sigma as f64,
                polarity: pol,
                blob_extent_px: Some([
                    b.bbox.x0 as f64,
                    b.bbox.y0 as f64,
                    b.bbox.x1 as f64 - 1.0,
                    b.bbox.y1 as f64 - 1.0,
                ]),
            };
            let class = |px: u32, py: u32| match lab.rows.label(lab.runs, lab.labels, px, py) {
                None => centroid::PixelClass::Background,
                Some(l) if l as usize == i => centroid::PixelClass::Own,
                Some(_) => centroid::PixelClass::Foreign,
            };
            if self.config.ellipse {
                self.fit_ellipse(img, &req, b, r_eq, &class)
            } else {
                match centroid::fit_disk(img, &req, &class) {
                    Ok(f) => (f.x_px, f.y_px, 2.0 * f.radius_px, false),
                    Err(_) => (cx, cy, 2.0 * r_eq, true),
                }
            }
        } else {
            match centroid::weighted_centroid(img, cx, cy, r_eq + 2.0, bg, pol) {
                Some((x, y)) => (x, y, 2.0 * r_eq, false),
                None => (cx, cy, 2.0 * r_eq, false),
            }
        }
    }
}

impl Detector {
    /// The centre of an elliptical target: the fitted ellipse's (or, if
    /// the fit fails, the blob's moment ellipse), moved to the image of the
    /// disk's centre when the horizon is known. Returns (x, y, equivalent
    /// diameter, whether the fit fell back to the moments).
    fn fit_ellipse(
        &self,
        img: &GrayImage,
        req: &centroid::FitRequest,
        b: &Blob,
        r_eq: f64,
        class: &dyn Fn(u32, u32) -> centroid::PixelClass,
    ) -> (f64, f64, f64, bool) {
        let moments =
            centroid::moment_shape(b.covariance(), r_eq).unwrap_or([[r_eq, 0.0], [0.0, r_eq]]);
        let (c, shape, d, fell_back) = match centroid::fit_ellipse(img, req, moments, class) {
            Ok(f) => (
                [f.x_px, f.y_px],
                f.shape_px,
                2.0 * f.equivalent_radius_px(),
                false,
            ),
            Err(_) => ([req.x_px, req.y_px], moments, 2.0 * r_eq, true),
        };
        let p = match self.config.vanishing_line_px {
            Some(l) => crate::camera::homography::projected_centre(c, shape, l),
            None => c,
        };
        (p[0], p[1], d, fell_back)
    }
}

/// The component label of pixel (x, y), if it is foreground (binary search
/// over all the row-major runs): the reference for [`RowIndex::label`].
#[cfg(test)]
fn pixel_label(runs: &[Run], labels: &[u32], x: u32, y: u32) -> Option<u32> {
    let i = runs.partition_point(|r| (r.y, r.x1) <= (y, x));
    let r = runs.get(i)?;
    (r.y == y && r.x0 <= x && x < r.x1).then(|| labels[i])
}

/// Where each row's runs start in the row-major runs, so that a pixel's
/// label is a search among its row's runs only (the fit asks for every
/// pixel of its window).
struct RowIndex {
    y0: u32,
    starts: Vec<usize>,
}

impl RowIndex {
    fn new(runs: &[Run]) -> Self {
        let (Some(first), Some(last)) = (runs.first(), runs.last()) else {
            return RowIndex {
                y0: 0,
                starts: vec![0],
            };
        };
        let y0 = first.y;
        let starts = (y0..=last.y + 1)
            .map(|y| runs.partition_point(|r| r.y < y))
            .collect();
        RowIndex { y0, starts }
    }

    /// The component label of pixel (x, y), if it is foreground.
    fn label(&self, runs: &[Run], labels: &[u32], x: u32, y: u32) -> Option<u32> {
        let k = y.checked_sub(self.y0)? as usize;
        let (a, b) = (*self.starts.get(k)?, *self.starts.get(k + 1)?);
        let row = &runs[a..b];
        let i = row.partition_point(|r| r.x1 <= x);
        let r = row.get(i)?;
        (r.x0 <= x).then(|| labels[a + i])
    }
}

fn reject(b: &Blob, m: &filter::Measures, reason: Reason, bg: f64, pol: Polarity) -> Rejected {
    let (x, y) = b.centroid();
    Rejected {
        x_px: x,
        y_px: y,
        area_px: b.area as f64,
        circularity: m.circularity,
        contrast: (m.contrast
            * match pol {
                Polarity::Dark => bg,
                Polarity::Light => 255.0 - bg,
            })
        .max(0.0),
        reason,
        bbox_px: [b.bbox.x0, b.bbox.y0, b.bbox.x1, b.bbox.y1],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        /// The row index gives the same label as the search over all runs.
        #[test]
        fn row_index_matches_the_plain_search(
            raw in proptest::collection::vec((0u32..12, 0u32..30, 1u32..5), 0..40),
            qx in 0u32..40, qy in 0u32..14,
        ) {
            // row-major, non-overlapping runs
            let mut runs: Vec<Run> = Vec::new();
            let mut sorted = raw.clone();
            sorted.sort();
            for (y, x0, len) in sorted {
                if let Some(l) = runs.last() {
                    if l.y == y && x0 <= l.x1 {
                        continue;
                    }
                }
                runs.push(Run { y, x0, x1: x0 + len });
            }
            let labels: Vec<u32> = (0..runs.len() as u32).map(|i| 100 + i).collect();
            let rows = RowIndex::new(&runs);
            proptest::prop_assert_eq!(
                rows.label(&runs, &labels, qx, qy),
                pixel_label(&runs, &labels, qx, qy)
            );
        }
    }

    #[test]
    fn pixel_label_finds_runs() {
        let runs = [
            Run { y: 0, x0: 2, x1: 4 },
            Run { y: 0, x0: 6, x1: 7 },
            Run { y: 2, x0: 0, x1: 1 },
        ];
        let labels = [0, 1, 2];
        assert_eq!(pixel_label(&runs, &labels, 3, 0), Some(0));
        assert_eq!(pixel_label(&runs, &labels, 4, 0), None);
        assert_eq!(pixel_label(&runs, &labels, 6, 0), Some(1));
        assert_eq!(pixel_label(&runs, &labels, 0, 2), Some(2));
        assert_eq!(pixel_label(&runs, &labels, 0, 1), None);
    }
}
