pub mod convert;
pub mod eval;
pub mod info;
