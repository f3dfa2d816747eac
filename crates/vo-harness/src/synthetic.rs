//! Synthetic datasets of a sweep: rendered with vo-synth into the dataset's folder once, and
//! reused while an identical rendering is there.
//!
//! "Identical" is checked by a stamp file written after the last image: the synthesis
//! configuration and a hash of frame 0 rendered in memory (one frame, about 0.1 s), so a
//! changed renderer, world or route invalidates the cache even when the configuration is the
//! same.

use std::path::Path;

use vo_config::{SynthRoute, SyntheticSpec};
use vo_dataset::write_atomic;
use vo_synth::{Route, Scene, SynthConfig};

/// The stamp file in the dataset root.
pub const STAMP_FILE: &str = "vobench-synth-stamp.txt";

/// The vo-synth configuration of a spec (vo-synth's defaults otherwise).
pub fn synth_config(spec: &SyntheticSpec) -> SynthConfig {
    SynthConfig {
        frames: spec.frames,
        seed: spec.seed,
        moving_objects: spec.moving_objects,
        route: match spec.route {
            SynthRoute::Loop => Route::Loop,
            SynthRoute::Turn => Route::Turn,
            SynthRoute::Straight => Route::Straight,
            SynthRoute::Highway => Route::Highway,
        },
        ..SynthConfig::default()
    }
}

/// What identifies a rendering: the configuration, the frame count and frame 0's pixels.
pub fn stamp(config: &SynthConfig) -> Result<String, vo_synth::SynthError> {
    let scene = Scene::new(config)?;
    let pair = vo_synth::render_frame(&scene, 0);
    let h = crate::job::fnv1a64(&[&pair.left.data, &pair.right.data]);
    Ok(format!(
        "{config:?}\nframes {}\nframe 0 fnv1a64 {h:016x}\n",
        scene.frames()
    ))
}

/// Renders the sequence into `root` (KITTI layout, sequence `sequence`) unless the stamp there
/// says it holds this rendering already. Returns whether it rendered, and the stamp.
pub fn ensure_rendered(
    spec: &SyntheticSpec,
    root: &Path,
    sequence: &str,
    progress: bool,
) -> Result<(bool, String), String> {
    let config = synth_config(spec);
    let want = stamp(&config).map_err(|e| e.to_string())?;
    let stamp_path = root.join(STAMP_FILE);
    if std::fs::read_to_string(&stamp_path).ok().as_deref() == Some(want.as_str()) {
        return Ok((false, want));
    }
    // A stale or partial rendering: its stamp goes first, so a kill leaves no valid stamp.
    let _ = std::fs::remove_file(&stamp_path);
    let bar = if progress {
        indicatif::ProgressBar::new(0)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "render {msg} [{bar:30}] {pos}/{len} frames, elapsed {elapsed}, ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_message(format!("{:?} route", spec.route).to_lowercase());
    vo_synth::write_sequence_with_progress(&config, root, sequence, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .map_err(|e| format!("rendering {}: {e}", root.display()))?;
    bar.finish_and_clear();
    write_atomic(&stamp_path, want.as_bytes()).map_err(|e| e.to_string())?;
    Ok((true, want))
}
