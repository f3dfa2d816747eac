//! The integration tests of `vo-metrics`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod calibration;
mod common;
mod evo_crosscheck;
mod scipy_crosscheck;
