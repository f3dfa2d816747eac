use std::path::PathBuf;

use anyhow::Context;
use vo_dataset::{Trajectory, TrajectoryFormat, KITTI_DEFAULT_FRAME_INTERVAL_S};

use crate::exit::bad_input;

#[derive(clap::Args)]
pub struct Args {
    /// Input trajectory file.
    pub input: PathBuf,
    /// Output trajectory file (written atomically).
    pub output: PathBuf,
    /// Input format: kitti, kitti13, tum or euroc (CSV). Default: detected from the column count.
    #[arg(long = "from")]
    pub from: Option<TrajectoryFormat>,
    /// Output format: kitti, kitti13, tum or euroc (CSV).
    #[arg(long = "to")]
    pub to: TrajectoryFormat,
    /// Seconds between frames when writing TUM from a file without timestamps.
    #[arg(long, default_value_t = KITTI_DEFAULT_FRAME_INTERVAL_S)]
    pub interval: f64,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.interval > 0.0 && args.interval.is_finite()) {
        return Err(bad_input(anyhow::anyhow!(
            "--interval must be a positive number of seconds, got {}",
            args.interval
        )));
    }
    let traj = Trajectory::read(&args.input, args.from).map_err(bad_input)?;
    traj.write(&args.output, args.to, args.interval)
        .with_context(|| format!("writing {}", args.output.display()))?;
    println!(
        "{} poses: {} -> {} ({})",
        traj.len(),
        args.input.display(),
        args.output.display(),
        args.to
    );
    Ok(())
}
