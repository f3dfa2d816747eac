//! The integration tests of `vo-synth`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod synth;
