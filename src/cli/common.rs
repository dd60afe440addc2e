//! Arguments shared between commands: a recording to read (detect, track,
//! analyze) and a motion of the arm to simulate (model simulate, synth).

use clap::Args;
use std::path::PathBuf;

/// A recording, its rig, where to write, and how to read it.
#[derive(Debug, Args)]
pub struct RecordingArgs {
    /// Video file, directory of images, or a quoted glob ("frames/*.png").
    pub input: PathBuf,
    /// Rig file ([arm], [camera], [targets]; each command uses what it needs).
    #[arg(long)]
    pub rig: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Write annotated debug frames (PNG) into this directory.
    #[arg(long)]
    pub debug_frames: Option<PathBuf>,
    /// Write a debug frame for every N-th frame.
    #[arg(long, default_value_t = 1)]
    pub debug_every: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Frame rate override: time = frame / fps, whatever the source says.
    #[arg(long)]
    pub fps: Option<f64>,
    /// `frame,time_s` CSV with the true frame times.
    #[arg(long)]
    pub timestamps: Option<PathBuf>,
    /// No progress bar or summary on stderr.
    #[arg(long)]
    pub quiet: bool,
}

impl RecordingArgs {
    /// `--threads`, or every core.
    pub fn threads(&self) -> usize {
        self.threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
            .max(1)
    }

    /// How to read the recording with this rig.
    pub fn source_options(&self, rig: &modecap::rig::Rig) -> modecap::source::SourceOptions {
        modecap::source::SourceOptions::for_rig(rig, self.fps, self.timestamps.clone())
    }

    /// Reject values clap cannot: a non-positive rate, a zero debug stride.
    pub fn validate(&self) -> anyhow::Result<()> {
        if let Some(f) = self.fps {
            if !(f.is_finite() && f > 0.0) {
                anyhow::bail!("--fps: must be a positive number, got {f}");
            }
        }
        if self.debug_every == 0 {
            anyhow::bail!("--debug-every: must be at least 1");
        }
        Ok(())
    }
}

/// A motion of the arm: posture, initial state, optional torque, length.
#[derive(Debug, Args)]
pub struct MotionArgs {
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
    /// q(0), rad, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        required = true
    )]
    pub initial_rad: Vec<f64>,
    /// q'(0), rad/s, comma-separated (default zero).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub initial_rad_s: Option<Vec<f64>>,
    /// Joint torque J,AMP_NM,FREQ_HZ,DURATION_S (J counts from 1), then free decay.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub torque: Option<Vec<f64>>,
    /// Random joint torque J,RMS_NM,KNOT_RATE_HZ[,SEED] (J counts from 1)
    /// for the whole record, as a hand or a motor shakes the arm: a smooth
    /// random torque (cubic B-spline through Gaussian knots, flat to about
    /// 0.2 KNOT_RATE_HZ), not a free decay (`modal` and `analyze` then pick
    /// output-only). SEED (default 1) picks the torque.
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    pub random_torque: Option<Vec<f64>>,
    /// Length, seconds (samples or frames at k / rate for k / rate <= T).
    #[arg(long)]
    pub duration_s: f64,
}

/// [`MotionArgs`] checked against the rig's arm.
pub struct Motion {
    pub rig: modecap::rig::Rig,
    pub posture_rad: Vec<f64>,
    pub initial_rad: Vec<f64>,
    pub initial_rad_s: Vec<f64>,
    pub torque: Option<modecap::model::simulate::Torque>,
    pub random_torque: Option<modecap::model::simulate::RandomTorque>,
}

impl MotionArgs {
    /// Load the rig and check every vector against its number of joints.
    pub fn resolve(&self) -> anyhow::Result<Motion> {
        let rig = modecap::rig::Rig::load(&self.rig)?;
        let n = rig.arm()?.dof();
        super::check_len("posture-deg", &self.posture_deg, n)?;
        super::check_len("initial-rad", &self.initial_rad, n)?;
        let initial_rad_s = self.initial_rad_s.clone().unwrap_or_else(|| vec![0.0; n]);
        super::check_len("initial-rad-s", &initial_rad_s, n)?;
        let torque = self.torque.as_deref().map(parse_torque).transpose()?;
        let random_torque = self
            .random_torque
            .as_deref()
            .map(parse_random_torque)
            .transpose()?;
        for t in [torque.map(|t| t.joint), random_torque.map(|t| t.joint)]
            .into_iter()
            .flatten()
        {
            if t >= n {
                anyhow::bail!("torque on joint {}: the arm has {n} joints", t + 1);
            }
        }
        Ok(Motion {
            rig,
            posture_rad: self.posture_deg.iter().map(|v| v.to_radians()).collect(),
            initial_rad: self.initial_rad.clone(),
            initial_rad_s,
            torque,
            random_torque,
        })
    }
}

/// A torque option's joint J (counting from 1) as a zero-based index.
fn joint_from_one(flag: &str, j: f64) -> anyhow::Result<usize> {
    if j < 1.0 || j.fract() != 0.0 {
        anyhow::bail!("{flag}: the joint counts from 1, got {j}");
    }
    Ok(j as usize - 1)
}

/// J,RMS_NM,KNOT_RATE_HZ[,SEED] with J counting from 1.
pub fn parse_random_torque(v: &[f64]) -> anyhow::Result<modecap::model::simulate::RandomTorque> {
    if !(3..=4).contains(&v.len()) {
        anyhow::bail!(
            "--random-torque needs J,RMS_NM,KNOT_RATE_HZ[,SEED] (3 or 4 values), got {}",
            v.len()
        );
    }
    let joint = joint_from_one("--random-torque", v[0])?;
    if !(v[1].is_finite() && v[1] >= 0.0) {
        anyhow::bail!(
            "--random-torque: RMS_NM must be finite and >= 0, got {}",
            v[1]
        );
    }
    if !(v[2].is_finite() && v[2] > 0.0) {
        anyhow::bail!("--random-torque: KNOT_RATE_HZ must be > 0, got {}", v[2]);
    }
    let seed = v.get(3).copied().unwrap_or(1.0);
    if !(seed >= 0.0 && seed.fract() == 0.0 && seed < 2f64.powi(53)) {
        anyhow::bail!("--random-torque: SEED must be a whole number >= 0, got {seed}");
    }
    Ok(modecap::model::simulate::RandomTorque {
        joint,
        rms_nm: v[1],
        knot_rate_hz: v[2],
        seed: seed as u64,
    })
}

/// J,AMP_NM,FREQ_HZ,DURATION_S with J counting from 1.
pub fn parse_torque(v: &[f64]) -> anyhow::Result<modecap::model::simulate::Torque> {
    if v.len() != 4 {
        anyhow::bail!(
            "--torque needs J,AMP_NM,FREQ_HZ,DURATION_S (4 values), got {}",
            v.len()
        );
    }
    let joint = joint_from_one("--torque", v[0])?;
    Ok(modecap::model::simulate::Torque {
        joint,
        amplitude_nm: v[1],
        frequency_hz: v[2],
        duration_s: v[3],
    })
}
