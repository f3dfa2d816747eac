//! The integration tests of `vo-harness`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod bench_configs;
mod euroc_sweep;
mod graf_repeatability;
mod shards;
mod synthetic_and_memory;
mod trials_and_windows;
