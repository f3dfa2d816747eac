//! The integration tests of `vo-xfeat`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod bad_weights;
mod reference;
