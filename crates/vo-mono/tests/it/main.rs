//! The integration tests of `vo-mono`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod kitti;
mod readers;
mod synthetic;
mod window;
