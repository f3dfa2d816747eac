use crate::dataset_args::{DatasetArgs, RawRigArgs, StereoInput};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub dataset: DatasetArgs,
    #[command(flatten)]
    pub raw: RawRigArgs,
    /// Also decode every selected frame, to find unreadable images before a long run.
    #[arg(long)]
    pub check_images: bool,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let input = StereoInput::open(&args.dataset, &args.raw)?;
    let seq = input.dataset();
    let rig = seq.rig();
    match &input {
        StereoInput::Kitti(kitti) => {
            println!("sequence   {} ({})", seq.name(), kitti.root.display())
        }
        StereoInput::Raw(raw) => {
            println!("sequence   {} ({})", seq.name(), raw.raw().source.display());
            print_raw_rig(raw);
        }
    }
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
    let turn = rig.left_to_cam0().rotation.angle().to_degrees();
    println!("left cam   at ({ox:.4}, {oy:.4}, {oz:.4}) m in camera 0, turned {turn:.4} deg");
    if let StereoInput::Raw(raw) = &input {
        let v = raw.valid_region();
        println!(
            "valid      x {} … {}, y {} … {} ({:.1} % of the rectified pixels see both raw images)",
            v.x0,
            v.x1 - 1,
            v.y0,
            v.y1 - 1,
            100.0 * v.valid_fraction
        );
    }
    println!(
        "time       {:.3} s … {:.3} s",
        seq.timestamp(0),
        seq.timestamp(seq.len() - 1)
    );
    match (seq.timed_ground_truth(), seq.ground_truth()) {
        (Some(gt), _) => {
            let length: f64 = gt
                .poses
                .windows(2)
                .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
                .sum();
            println!(
                "truth      {} of {} frames, path {:.3} m, interpolated to the image times",
                gt.len(),
                seq.len(),
                length
            );
        }
        (None, Some(gt)) => {
            let length: f64 = gt
                .windows(2)
                .map(|w| (w[1].translation.vector - w[0].translation.vector).norm())
                .sum();
            println!("truth      {} poses, path {:.1} m", gt.len(), length);
        }
        (None, None) => println!("truth      none"),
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

/// The raw rig before rectification: both cameras and T_cam1_cam0.
fn print_raw_rig(seq: &vo_vision::rectified::RectifiedSequence) {
    let rig = &seq.raw().rig;
    for (name, c) in [("raw cam0", &rig.left), ("raw cam1", &rig.right)] {
        println!(
            "{name}   {}x{}  fx {:.4}  fy {:.4}  cx {:.4}  cy {:.4}  {} {:?}",
            c.width,
            c.height,
            c.fx,
            c.fy,
            c.cx,
            c.cy,
            c.distortion_model.name(),
            c.distortion
        );
    }
    let t = rig.right_from_left.translation.vector;
    println!(
        "T_cam1_cam0 t ({:.6}, {:.6}, {:.6}) m, rotation {:.4} deg",
        t.x,
        t.y,
        t.z,
        rig.right_from_left.rotation.angle().to_degrees()
    );
    println!("rectified  (new K, baseline and valid region below)");
}
