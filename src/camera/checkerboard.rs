//! Lens calibration from checkerboard images (OpenCV: findChessboardCorners,
//! cornerSubPix, calibrateCamera), giving the [`LensModel`] that
//! `[camera] distortion_file` points to. Only with the `opencv` feature.
//!
//! The board is given by its **inner** corners, columns x rows (OpenCV's
//! convention: a board of 10 x 7 squares has 9 x 6 inner corners), and the
//! side of a square.

use super::{CameraError, LensModel};
use crate::error::{Error, Result};
use image::GrayImage;
use opencv::core::{Mat, Point2f, Point3f, Size, TermCriteria, Vector};
use opencv::prelude::*;

/// The result of a calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// The fitted lens model (what `modecap calibrate` writes).
    pub lens: LensModel,
    /// For each input image: whether the board was found in it.
    pub board_found: Vec<bool>,
}

fn cv(e: opencv::Error) -> Error {
    Error::Numerical(format!("opencv: {e}"))
}

/// Find the inner corners of a `cols x rows` board (sub-pixel, pixel centres
/// at integers), in OpenCV's row-major order; None if the board is not seen.
pub(crate) fn find_corners(
    image: &GrayImage,
    cols: u32,
    rows: u32,
) -> Result<Option<Vec<[f64; 2]>>> {
    let mat =
        Mat::new_rows_cols_with_data(image.height() as i32, image.width() as i32, image.as_raw())
            .map_err(cv)?;
    let size = Size::new(cols as i32, rows as i32);
    let mut corners: Vector<Point2f> = Vector::new();
    let flags =
        opencv::calib3d::CALIB_CB_ADAPTIVE_THRESH | opencv::calib3d::CALIB_CB_NORMALIZE_IMAGE;
    let found =
        opencv::calib3d::find_chessboard_corners(&mat, size, &mut corners, flags).map_err(cv)?;
    if !found || corners.len() != (cols * rows) as usize {
        return Ok(None);
    }
    let criteria = TermCriteria::new(
        opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
        100,
        1e-4,
    )
    .map_err(cv)?;
    opencv::imgproc::corner_sub_pix(
        &mat,
        &mut corners,
        Size::new(7, 7),
        Size::new(-1, -1),
        criteria,
    )
    .map_err(cv)?;
    Ok(Some(
        corners.iter().map(|p| [p.x as f64, p.y as f64]).collect(),
    ))
}

/// Calibrate the lens from views of a flat checkerboard (at least 3 views
/// with the board found, all of the same size). `fit_k3` frees the
/// sixth-order radial term: only for strong (wide-angle) distortion and views
/// that reach the image corners; otherwise it extrapolates badly there.
pub fn calibrate(
    images: &[GrayImage],
    cols: u32,
    rows: u32,
    square_m: f64,
    fit_k3: bool,
) -> Result<Calibration> {
    if cols < 2 || rows < 2 {
        return Err(CameraError::BoardTooSmall.into());
    }
    if !(square_m.is_finite() && square_m > 0.0) {
        return Err(CameraError::SquareSize.into());
    }
    let first = images.first().ok_or(CameraError::NoImages)?;
    let (w, h) = first.dimensions();
    let BoardViews {
        object_points,
        image_points,
        board_found,
    } = board_views(images, cols, rows, square_m)?;
    let used = board_found.iter().filter(|b| **b).count();
    if used < 3 {
        return Err(CameraError::TooFewBoards {
            cols,
            rows,
            used,
            images: images.len(),
        }
        .into());
    }
    let mut k = Mat::default();
    let mut dist = Mat::default();
    let mut rvecs: Vector<Mat> = Vector::new();
    let mut tvecs: Vector<Mat> = Vector::new();
    let criteria = TermCriteria::new(
        opencv::core::TermCriteria_COUNT + opencv::core::TermCriteria_EPS,
        100,
        f64::EPSILON,
    )
    .map_err(cv)?;
    let rms = opencv::calib3d::calibrate_camera(
        &object_points,
        &image_points,
        Size::new(w as i32, h as i32),
        &mut k,
        &mut dist,
        &mut rvecs,
        &mut tvecs,
        if fit_k3 {
            0
        } else {
            opencv::calib3d::CALIB_FIX_K3
        },
        criteria,
    )
    .map_err(cv)?;
    let lens = lens_model(&k, &dist, [w, h], rms, used)?;
    Ok(Calibration { lens, board_found })
}

/// The views' corner lists, one per image where the board is found (with
/// the board's corners in metres on its plane, z = 0), and for each image
/// whether it was. An error when the images differ in size.
fn board_views(images: &[GrayImage], cols: u32, rows: u32, square_m: f64) -> Result<BoardViews> {
    let (w, h) = images.first().ok_or(CameraError::NoImages)?.dimensions();
    let board: Vector<Point3f> = (0..rows)
        .flat_map(|r| (0..cols).map(move |c| (c, r)))
        .map(|(c, r)| Point3f::new(c as f32 * square_m as f32, r as f32 * square_m as f32, 0.0))
        .collect();
    let mut object_points: Vector<Vector<Point3f>> = Vector::new();
    let mut image_points: Vector<Vector<Point2f>> = Vector::new();
    let mut board_found = Vec::with_capacity(images.len());
    for img in images {
        if img.dimensions() != (w, h) {
            return Err(CameraError::ImageSizes {
                width_px: w,
                height_px: h,
                other_width_px: img.width(),
                other_height_px: img.height(),
            }
            .into());
        }
        match find_corners(img, cols, rows)? {
            Some(c) => {
                board_found.push(true);
                object_points.push(board.clone());
                image_points.push(
                    c.iter()
                        .map(|p| Point2f::new(p[0] as f32, p[1] as f32))
                        .collect(),
                );
            }
            None => board_found.push(false),
        }
    }
    Ok(BoardViews {
        object_points,
        image_points,
        board_found,
    })
}

/// The board as OpenCV's calibration takes it: its corners on its plane
/// and in the image, one list per view where it was found.
struct BoardViews {
    object_points: Vector<Vector<Point3f>>,
    image_points: Vector<Vector<Point2f>>,
    board_found: Vec<bool>,
}

/// The lens model of OpenCV's camera matrix `k` and distortion row or
/// column `dist` (k1, k2, p1, p2 and k3 where given), for images of
/// `size_px`, with the calibration's RMS reprojection error and its number
/// of views.
fn lens_model(k: &Mat, dist: &Mat, size_px: [u32; 2], rms: f64, used: usize) -> Result<LensModel> {
    let at = |m: &Mat, r: i32, c: i32| -> Result<f64> { m.at_2d::<f64>(r, c).copied().map_err(cv) };
    let d: Vec<f64> = (0..dist.total() as i32)
        .map(|i| {
            if dist.rows() == 1 {
                at(dist, 0, i)
            } else {
                at(dist, i, 0)
            }
        })
        .collect::<Result<_>>()?;
    let dk = |i: usize| d.get(i).copied().unwrap_or(0.0);
    let lens = LensModel {
        image_size_px: size_px,
        fx_px: at(k, 0, 0)?,
        fy_px: at(k, 1, 1)?,
        cx_px: at(k, 0, 2)?,
        cy_px: at(k, 1, 2)?,
        k1: dk(0),
        k2: dk(1),
        p1: dk(2),
        p2: dk(3),
        k3: dk(4),
        rms_reprojection_px: Some(rms),
        images: Some(used),
    };
    Ok(lens)
}
