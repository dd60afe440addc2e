//! `modecap calibrate IMAGES... --board COLSxROWS --square-mm S --out FILE`:
//! a lens model from checkerboard views, for `[camera] distortion_file`.

use anyhow::Context;
use clap::Args;
use modecap::camera::checkerboard::calibrate;
use modecap::output::lens as lens_text;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct CalibrateArgs {
    /// Checkerboard images (any format the image crate reads), same size.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Inner corners of the board, columns x rows (10 x 7 squares: 9x6).
    #[arg(long, value_parser = parse_board)]
    pub board: (u32, u32),
    /// Side of one square, millimetres.
    #[arg(long)]
    pub square_mm: f64,
    /// Also fit k3 (the sixth-order radial term; wide-angle lenses only).
    #[arg(long)]
    pub fit_k3: bool,
    /// Lens file to write (TOML), e.g. calibration/NAME.toml.
    #[arg(long)]
    pub out: PathBuf,
}

fn parse_board(s: &str) -> Result<(u32, u32), String> {
    let (c, r) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected COLSxROWS (inner corners), got `{s}`"))?;
    let c: u32 = c
        .trim()
        .parse()
        .map_err(|_| format!("bad column count in `{s}`"))?;
    let r: u32 = r
        .trim()
        .parse()
        .map_err(|_| format!("bad row count in `{s}`"))?;
    if c < 2 || r < 2 {
        return Err(format!(
            "the board needs at least 2x2 inner corners, got `{s}`"
        ));
    }
    Ok((c, r))
}

pub fn run(a: CalibrateArgs) -> anyhow::Result<i32> {
    let mut images = Vec::with_capacity(a.images.len());
    for p in &a.images {
        let img = image::open(p)
            .with_context(|| format!("{}: cannot read the image", p.display()))?
            .to_luma8();
        images.push(img);
    }
    let c = calibrate(
        &images,
        a.board.0,
        a.board.1,
        a.square_mm / 1000.0,
        a.fit_k3,
    )?;
    eprint!("{}", lens_text::skipped_text(&a.images, &c.board_found));
    lens_text::write_lens(&a.out, &c.lens)?;
    print!(
        "{}",
        lens_text::calibration_text(&a.out, &c.lens, a.images.len())
    );
    Ok(0)
}
