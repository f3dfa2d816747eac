//! The benchmark harness (issue 5): degradations, resizing, per-image measurements and
//! full VO runs, executed as a resumable, parallel sweep from a [`vo_config::BenchConfig`].
//!
//! [`degrade`] and [`repeatability`] are plain Rust; OpenCV enters only through `vo-vision`
//! and the resize in [`measure`].

pub mod degrade;
mod error;
pub mod isolated;
pub mod measure;
pub mod repeatability;
pub mod run_folder;
pub mod shard;
pub mod sweep;
pub mod synthetic;
pub mod sysstat;
