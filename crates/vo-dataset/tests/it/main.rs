//! The integration tests of `vo-dataset`, one test binary: each file of this folder is
//! a module (a binary per file linked OpenCV and the workspace once per file).

mod euroc_reader;
mod kitti_mono_reader;
mod kitti_reader;
