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
    /// Write 12-column KITTI from a trajectory whose frame indices are not its line numbers
    /// (frames skipped, or a first frame after 0): line i then reads back as frame i.
    /// Without it such a conversion is refused, since it would silently change the poses'
    /// frames.
    #[arg(long)]
    pub drop_frame_indices: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.interval > 0.0 && args.interval.is_finite()) {
        return Err(bad_input(anyhow::anyhow!(
            "--interval must be a positive number of seconds, got {}",
            args.interval
        )));
    }
    let traj = Trajectory::read(&args.input, args.from).map_err(bad_input)?;
    if let Some((pose, frame)) = traj.frame_index_lost_in(args.to) {
        if !args.drop_frame_indices {
            return Err(bad_input(anyhow::anyhow!(
                "{}: pose {pose} is frame {frame}, but 12-column KITTI numbers its lines from \
                 frame 0, so the frame indices would be lost; write --to kitti13 (or tum or \
                 euroc, which keep them as times), or pass --drop-frame-indices",
                args.input.display()
            )));
        }
        eprintln!(
            "note: {}: frame indices dropped (--drop-frame-indices): line i of {} is frame i",
            args.input.display(),
            args.output.display()
        );
    }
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
