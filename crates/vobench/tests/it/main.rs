//! The integration tests of `vobench`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod browser;
mod cli;
mod cluster;
mod common;
mod compare;
mod external;
mod memory_budget;
mod python_package;
mod raw_rigs;
mod robustness;
mod table7_memory;
mod viz;
