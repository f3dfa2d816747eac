//! The integration tests of `vo-structure`, one test binary: the workspace's module stack and
//! file sizes, its declared minimum Rust, and the slow tier's markers.

mod rust_version;
mod slow_tier;
mod structure;
