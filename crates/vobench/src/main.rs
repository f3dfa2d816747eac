//! `vobench`: the command-line front of the stereo VO detector benchmark.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod allocator;
mod commands;
mod comparison;
mod dataset_args;
mod exit;
mod html;
mod machine;
mod paper;
mod run_setup;
mod text_table;
mod viz;
mod workspace;

#[derive(Parser)]
#[command(
    name = "vobench",
    version,
    about = "Stereo visual odometry detector benchmark (Budzan et al., Sensors 2025)",
    long_about = None
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Describe a KITTI sequence: frames, stereo rig, timestamps, ground truth.
    Info(commands::info::Args),
    /// Convert a trajectory file between KITTI, 13-column KITTI and TUM formats.
    Convert(commands::convert::Args),
    /// Run the stereo odometry on a sequence: trajectory, per-frame records, accuracy.
    Run(commands::run::Args),
    /// Check detector and VO timings against the committed baseline (normalised by a reference
    /// workload); exit 1 on a regression, 5 when too noisy to judge.
    CheckTimings(commands::check_timings::Args),
    /// Run the monocular odometry (the VAMR report's pipeline) on a sequence's left camera.
    Mono(commands::mono::Args),
    /// Evaluate an estimated trajectory against ground truth: APE, RPE, KITTI errors, drift.
    Eval(commands::eval::Args),
    /// Write a synthetic stereo street sequence with exact ground truth (KITTI layout).
    Synth(commands::synth::Args),
    /// Run a benchmark sweep (bench-configs/NAME.json): per-image measurements and VO runs;
    /// list its plan, run one shard of it, or merge a run filled by cluster tasks.
    Sweep(commands::sweep::Args),
    /// Merge a run folder filled by cluster tasks into records.jsonl and the summaries.
    Merge(commands::merge::Args),
    /// Which detectors a sweep's VO runs tell apart: per detector the mean with a bootstrap
    /// interval over units (windows, sequences), paired tests with Holm's correction, letters.
    Compare(commands::compare::Args),
    /// Each detector's metric against the severity of the degradations of a sweep's severity
    /// grids (vo.dose_response): intervals over units, breakdown severities, robustness.
    DoseResponse(commands::dose_response::Args),
    /// Accuracy against time over a sweep's detector settings (detectors[].grid): intervals
    /// over units, each detector's Pareto front and the front over all; a figure.
    Pareto(commands::pareto::Args),
    /// A sweep's statistical report: which detectors its clean runs tell apart per metric,
    /// its dose-response curves and breakdowns, its Pareto fronts, its planned and measured
    /// cost (report.md, report.html, tables/, figures/).
    Report(commands::report::Args),
    /// Run a sweep on a Slurm cluster as an array job (submit), and follow it (status).
    Slurm(commands::slurm::Args),
    /// Time the stereo odometry per frame against OpenCV's detect + describe floor, per
    /// detector (results/bench/); optionally a sweep's scaling from 1 to 2 workers.
    Bench(commands::bench::Args),
    /// Reproduce the paper: its Tables 2–7, drift study, figures and a side-by-side report
    /// (results/paper/).
    Reproduce(commands::reproduce::Args),
    /// Measure one sweep job's memory alone in this process (run by `reproduce` itself).
    #[command(name = commands::measure_memory::NAME, hide = true)]
    MeasureMemory(commands::measure_memory::Args),
}

fn main() -> ExitCode {
    end_quietly_on_a_closed_pipe();
    allocator::keep_large_blocks();
    let cli = Cli::parse();
    // A mistyped kernel cap would silently measure the wrong kernels.
    if let Err(e) = vo_vision::simd::check_env() {
        return exit::report(Err(exit::bad_input(e)));
    }
    let result = match cli.command {
        Command::Info(args) => commands::info::run(args),
        Command::Convert(args) => commands::convert::run(args),
        Command::Run(args) => commands::run::run(args),
        Command::CheckTimings(args) => commands::check_timings::run(args),
        Command::Mono(args) => commands::mono::run(args),
        Command::Eval(args) => commands::eval::run(args),
        Command::Synth(args) => commands::synth::run(args),
        Command::Sweep(args) => commands::sweep::run(args),
        Command::Merge(args) => commands::merge::run(args),
        Command::Compare(args) => commands::compare::run(args),
        Command::DoseResponse(args) => commands::dose_response::run(args),
        Command::Pareto(args) => commands::pareto::run(args),
        Command::Report(args) => commands::report::run(args),
        Command::Slurm(args) => commands::slurm::run(args),
        Command::Bench(args) => commands::bench::run(args),
        Command::Reproduce(args) => commands::reproduce::run(args),
        Command::MeasureMemory(args) => commands::measure_memory::run(args),
    };
    exit::report(result)
}

/// A reader that closes the pipe early (`vobench sweep --plan | head`) ends the command as it
/// ends `cat` or `ls`: killed by SIGPIPE at its next write, which a shell reports as exit
/// status 141. Rust starts programs with SIGPIPE ignored, so the write fails instead and
/// `println!` panics. Commands whose steps must not be cut apart print after them (`slurm
/// submit`), and a killed command leaves its files whole, as after Ctrl-C (README, Outputs).
fn end_quietly_on_a_closed_pipe() {
    #[cfg(unix)]
    // SAFETY: restores the default disposition of one signal, before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}
