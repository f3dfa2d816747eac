pub mod convert;
pub mod eval;
pub mod info;
pub mod run;
pub mod sweep;
pub mod synth;
