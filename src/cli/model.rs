//! `modecap model ...`: modes, sweep, decouple, simulate.

use super::common::MotionArgs;
use anyhow::Context;
use clap::{Args, Subcommand};
use modecap::model::decouple::{decouple, two_link_decoupling_q2};
use modecap::model::modes::modal_model;
use modecap::model::simulate::{simulate, Simulation};
use modecap::model::sweep::sweep;
use modecap::output::model as output;
use modecap::rig::Rig;
use std::path::PathBuf;

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// M, K, C and the modes at a posture.
    Modes(ModesArgs),
    /// Natural frequencies against one joint angle (CSV + SVG plot).
    Sweep(SweepArgs),
    /// Postures (and optionally a link length) that make M diagonal.
    Decouple(DecoupleArgs),
    /// Nonlinear response from initial conditions and an optional joint torque.
    Simulate(SimulateArgs),
}

#[derive(Debug, Args)]
pub struct ModesArgs {
    /// Rig file with an [arm] section.
    #[arg(long)]
    pub rig: PathBuf,
    /// Posture Q, degrees, comma-separated (base first).
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub posture_deg: Vec<f64>,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SweepArgs {
    #[arg(long)]
    pub rig: PathBuf,
    /// Joint to sweep, counting from 1 (base first).
    #[arg(long)]
    pub joint: usize,
    #[arg(long, allow_hyphen_values = true)]
    pub from_deg: f64,
    #[arg(long, allow_hyphen_values = true)]
    pub to_deg: f64,
    #[arg(long)]
    pub step_deg: f64,
    /// The other joints' angles (default all zero); the swept one is ignored.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub posture_deg: Option<Vec<f64>>,
    /// CSV to write; the plot goes beside it with the extension .svg.
    #[arg(long)]
    pub out: PathBuf,
}

#[derive(Debug, Args)]
pub struct DecoupleArgs {
    #[arg(long)]
    pub rig: PathBuf,
    /// Also solve for the length of this link (counting from 1, base first).
    #[arg(long)]
    pub solve_length: Option<usize>,
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    pub motion: MotionArgs,
    /// Output rate; samples at exactly k / R.
    #[arg(long)]
    pub rate_hz: f64,
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(cmd: ModelCommand) -> anyhow::Result<i32> {
    match cmd {
        ModelCommand::Modes(a) => modes(a),
        ModelCommand::Sweep(a) => sweep_cmd(a),
        ModelCommand::Decouple(a) => decouple_cmd(a),
        ModelCommand::Simulate(a) => simulate_cmd(a),
    }
}

fn modes(a: ModesArgs) -> anyhow::Result<i32> {
    let rig = Rig::load(&a.rig)?;
    let arm = rig.arm()?;
    super::check_len("posture-deg", &a.posture_deg, arm.dof())?;
    let q: Vec<f64> = a.posture_deg.iter().map(|v| v.to_radians()).collect();
    let mut mm = modal_model(arm, &q)?;
    mm.posture_deg = a.posture_deg.clone(); // echo the input exactly
    if a.json {
        print!("{}", output::modes_json_text(&mm)?);
    } else {
        print!("{}", output::modes_text(&mm, &rig.name, &a.rig));
    }
    Ok(0)
}

fn sweep_cmd(a: SweepArgs) -> anyhow::Result<i32> {
    let rig = Rig::load(&a.rig)?;
    let arm = rig.arm()?;
    let n = arm.dof();
    if a.joint == 0 || a.joint > n {
        anyhow::bail!("--joint {}: the arm has joints 1 to {n}", a.joint);
    }
    let posture = a.posture_deg.clone().unwrap_or_else(|| vec![0.0; n]);
    super::check_len("posture-deg", &posture, n)?;
    let rows = sweep(arm, &posture, a.joint - 1, a.from_deg, a.to_deg, a.step_deg)?;
    let svg_path = output::write_sweep(&a.out, &rows, &rig.name, a.joint)?;
    eprint!(
        "{}",
        output::sweep_written_text(rows.len(), &a.out, &svg_path)
    );
    Ok(0)
}

fn decouple_cmd(a: DecoupleArgs) -> anyhow::Result<i32> {
    let rig = Rig::load(&a.rig)?;
    let arm = rig.arm()?;
    let solve = match a.solve_length {
        Some(0) => anyhow::bail!("--solve-length counts links from 1"),
        Some(l) => Some(l - 1),
        None => None,
    };
    let d = decouple(arm, 0.0, solve)?;
    if a.json {
        print!("{}", output::decouple_json_text(&d)?);
        return Ok(0);
    }
    let closed_form = two_link_decoupling_q2(arm).filter(|_| solve.is_none());
    print!(
        "{}",
        output::decouple_text(&d, &rig.name, &a.rig, closed_form)
    );
    Ok(0)
}

fn simulate_cmd(a: SimulateArgs) -> anyhow::Result<i32> {
    let m = a.motion.resolve()?;
    let arm = m.rig.arm()?;
    let posture = m.posture_rad.clone();
    let mut sim = Simulation::free(m.posture_rad, m.initial_rad, a.motion.duration_s, a.rate_hz);
    sim.initial_rad_s = m.initial_rad_s;
    sim.torque = m.torque;
    sim.random_torque = m.random_torque;
    let resp = simulate(arm, &sim).context("simulation failed")?;
    let tips = resp.tip_m(arm, &posture);
    output::write_response(&a.out, &resp, &tips)?;
    eprint!(
        "{}",
        output::response_written_text(resp.time_s.len(), &a.out)
    );
    Ok(0)
}
