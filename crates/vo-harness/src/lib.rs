//! The benchmark harness (issue 5): degradations, resizing, per-image measurements and
//! full VO runs, executed as a resumable, parallel sweep from a [`vo_config::BenchConfig`].
//!
//! [`degrade`] and [`repeatability`] are plain Rust; OpenCV enters only through `vo-vision`
//! and the resize in [`measure`].
//!
//! The modules form a stack, each using only those listed before it (`vo-structure` checks
//! that no two import each other, directly or through others):
//! - [`job`] (the jobs, the planned job, job ids), [`degrade`], [`sysstat`], [`budget`] (a
//!   sweep's memory budget), [`dispatch`] (the order jobs start in);
//! - [`record`] (what a job measured, as stored), [`repeatability`];
//! - [`measure`] (one job's measurements);
//! - [`isolated`] (memory measured alone), [`memory`] (a job's predicted memory), [`shard`]
//!   (costs and the split into shards),
//!   [`summary`] (group means), [`units`] (a metric over methods × units × trials, for
//!   comparisons), [`synthetic`] (rendered datasets);
//! - [`dose`] (dose-response curves over the units, above [`units`]);
//! - the crate's error, [`sweep::HarnessError`], built from the errors of those before it;
//! - [`plan`] (the jobs of a config), [`run_folder`] (a run's files, the merge);
//! - [`sweep`] (running a sweep), at the top.

#![warn(missing_docs)]

pub mod budget;
pub mod degrade;
pub mod dispatch;
pub mod dose;
mod error;
pub mod isolated;
pub mod job;
pub mod measure;
pub mod memory;
pub mod pareto;
pub mod plan;
pub mod record;
pub mod repeatability;
pub mod run_folder;
pub mod shard;
pub mod summary;
pub mod sweep;
pub mod synthetic;
pub mod sysstat;
pub mod units;
