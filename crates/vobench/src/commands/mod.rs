pub mod convert;
pub mod eval;
pub mod info;
pub mod synth;
