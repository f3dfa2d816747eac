use vo_dataset::StereoDataset;

use crate::dataset_args::DatasetArgs;

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Also decode every selected frame, to find unreadable images before a long run.
    #[arg(long)]
    pub check_images: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let seq = args.dataset.open()?;
    let rig = seq.rig();
    println!("sequence   {} ({})", seq.name(), seq.root.display());
    println!(
        "frames     {} (numbers {} … {})",
        seq.len(),
        seq.frame_number(0),
        seq.frame_number(seq.len() - 1)
    );
    println!("image      {}x{}", rig.width, rig.height);
    println!(
        "camera     fx {:.4}  fy {:.4}  cx {:.4}  cy {:.4}",
        rig.camera.fx, rig.camera.fy, rig.camera.cx, rig.camera.cy
    );
    println!("baseline   {:.6} m", rig.baseline);
    let [ox, oy, oz] = rig.left_offset_in_cam0;
    println!("left cam   at ({ox:.4}, {oy:.4}, {oz:.4}) m in camera 0");
    println!(
        "time       {:.3} s … {:.3} s",
        seq.timestamp(0),
        seq.timestamp(seq.len() - 1)
    );
    match seq.ground_truth() {
        Some(gt) => {
            let length: f64 = gt
                .windows(2)
                .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
                .sum();
            println!("truth      {} poses, path {:.1} m", gt.len(), length);
        }
        None => println!("truth      none"),
    }
    for note in seq.notes() {
        println!("note       {note}");
    }
    if args.check_images {
        for i in 0..seq.len() {
            seq.load(i).map_err(crate::exit::bad_input)?;
        }
        println!("images     all {} stereo pairs decode", seq.len());
    }
    Ok(())
}
