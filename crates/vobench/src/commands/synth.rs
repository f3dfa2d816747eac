//! `vobench synth`: write a synthetic stereo sequence with exact ground truth in the KITTI
//! layout.

use std::path::PathBuf;

use anyhow::Context;
use vo_synth::{CameraConfig, RigError, Route, SynthConfig, SynthError};

use crate::exit::bad_input;

#[derive(clap::Args)]
pub struct Args {
    /// Output root: writes OUT/sequences/NN/… and OUT/poses/NN.txt.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Frames to write. Default: the route once (loop: one lap, ~2 km). Fewer truncates;
    /// more drives the loop again (other routes refuse).
    #[arg(long)]
    pub frames: Option<usize>,
    /// Seed of the world, the noise, the exposure and the traffic.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Route: loop (~2 km, left and right 90° turns, a gentle curve), turn (~300 frames,
    /// one 90° left turn), straight (1 km) or highway (1 km of motorway at 27 m/s, gentle
    /// curves, overtaking traffic with --moving-objects).
    #[arg(long, default_value = "loop")]
    pub route: Route,
    /// Sequence name (the folder under sequences/ and the poses file).
    #[arg(long, value_name = "NN", default_value = "00")]
    pub sequence: String,
    /// Samples per pixel along each axis (1 … 8): anti-aliasing of edges.
    #[arg(long, default_value_t = 1)]
    pub supersampling: u32,
    /// Sensor noise, σ in gray levels.
    #[arg(long, default_value_t = vo_synth::DEFAULT_NOISE_SIGMA)]
    pub noise: f64,
    /// Slow exposure drift, fraction of the gain (0 … 0.9).
    #[arg(long, default_value_t = vo_synth::DEFAULT_EXPOSURE_VARIATION)]
    pub exposure: f64,
    /// Add sudden exposure changes (±15–30 %, recovering in ~1.5 s).
    #[arg(long)]
    pub exposure_steps: bool,
    /// Add moving cars (town: ahead, oncoming, crossing; highway: overtaking, oncoming);
    /// their motion is not in the ground truth.
    #[arg(long)]
    pub moving_objects: bool,
    /// Top speed in m/s (turns are slower). Default: the route's own, 14 in town, 27 on the
    /// highway.
    #[arg(long)]
    pub max_speed: Option<f64>,
    /// Image width and height (pixels). Default: KITTI's 1241×376.
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Focal lengths and principal point (pixels). Default: KITTI's.
    #[arg(long)]
    pub fx: Option<f64>,
    #[arg(long)]
    pub fy: Option<f64>,
    #[arg(long)]
    pub cx: Option<f64>,
    #[arg(long)]
    pub cy: Option<f64>,
    /// Stereo baseline (metres). Default: KITTI's 0.5372.
    #[arg(long)]
    pub baseline: Option<f64>,
    /// Camera height above the road (metres). Default: 1.65.
    #[arg(long)]
    pub camera_height: Option<f64>,
    /// Frame rate (Hz). Default: 10.
    #[arg(long)]
    pub rate: Option<f64>,
    /// Rig error: the right camera's principal point moved right by PX (±5), so measured
    /// disparities are PX smaller; calib.txt stays nominal.
    #[arg(
        long,
        value_name = "PX",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub disparity_offset: f64,
    /// Rig error: the right camera's principal point moved down by PX (±5); calib.txt stays
    /// nominal.
    #[arg(
        long,
        value_name = "PX",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub vertical_misalignment: f64,
    /// Rig error: the right camera at baseline × (1 + FRACTION) (±0.2); calib.txt stays
    /// nominal.
    #[arg(
        long,
        value_name = "FRACTION",
        default_value_t = 0.0,
        allow_negative_numbers = true
    )]
    pub baseline_error: f64,
    /// The pair rendered: gray (image_0/image_1) or colour (image_2/image_3 through a Bayer
    /// colour sensor, KITTI's colour rig, calib.txt with P0–P3; read with `--pair colour`).
    #[arg(long, default_value = "gray")]
    pub pair: vo_dataset::CameraPair,
}

impl Args {
    fn config(&self) -> SynthConfig {
        let k = CameraConfig::default();
        SynthConfig {
            frames: self.frames,
            seed: self.seed,
            route: self.route,
            camera: CameraConfig {
                width: self.width.unwrap_or(k.width),
                height: self.height.unwrap_or(k.height),
                fx: self.fx.unwrap_or(k.fx),
                fy: self.fy.unwrap_or(k.fy),
                cx: self.cx.unwrap_or(k.cx),
                cy: self.cy.unwrap_or(k.cy),
                baseline: self.baseline.unwrap_or(k.baseline),
                height_above_road: self.camera_height.unwrap_or(k.height_above_road),
                frame_rate_hz: self.rate.unwrap_or(k.frame_rate_hz),
            },
            max_speed: self.max_speed,
            supersampling: self.supersampling,
            noise_sigma: self.noise,
            exposure_variation: self.exposure,
            exposure_steps: self.exposure_steps,
            moving_objects: self.moving_objects,
            rig_error: RigError {
                disparity_offset_px: self.disparity_offset,
                vertical_misalignment_px: self.vertical_misalignment,
                baseline_scale_error: self.baseline_error,
            },
            pair: self.pair,
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let config = args.config();
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "synth {bar:40} {pos}/{len} frames  {per_sec}  eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let result = vo_synth::write_sequence_with_progress(
        &config,
        &args.out,
        &args.sequence,
        &mut |done, total| {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
        },
    );
    bar.finish_and_clear();
    let summary = match result {
        Ok(s) => s,
        Err(e @ SynthError::Config(_)) => return Err(bad_input(e)),
        Err(e) => {
            return Err(e)
                .with_context(|| format!("writing a sequence under {}", args.out.display()))
        }
    };
    println!(
        "synth {} frames, {:.1} m of route {} ({:.1} s), in {:.1} s: {:.1} stereo pairs/s -> {}",
        summary.frames,
        summary.route_length_m,
        config.route,
        summary.duration_s,
        summary.seconds,
        summary.pairs_per_second,
        summary.sequence_dir.display()
    );
    Ok(())
}
