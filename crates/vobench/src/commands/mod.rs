pub mod check_timings;
pub mod convert;
pub mod eval;
pub mod info;
pub mod mono;
pub mod run;
pub mod sweep;
pub mod synth;
