//! Sliding-window bundle adjustment: the poses of a few keyframes and the landmarks they
//! observe, refined together on their reprojection errors (left image and, where observed,
//! the right image's column) under a Huber loss, by Levenberg–Marquardt.
//!
//! The landmarks are eliminated by the Schur complement, so each iteration solves a dense
//! system of 6 unknowns per free keyframe (60 × 60 for a window of 10): its Cholesky
//! factorisation costs microseconds, and the cost of an iteration is linear in the
//! observations. The oldest `fixed_poses` keyframes are held, which fixes the gauge: one for
//! stereo (the baseline gives scale), two for a monocular window (they also fix its scale).
//!
//! Stages, one a file: `problem` (the types), `jacobian` (one observation's residuals and
//! Jacobians), `solve` (the normal equations, the Schur complement and the damping loop).

mod jacobian;
mod problem;
mod solve;

pub use problem::{WindowError, WindowObservation, WindowOptions, WindowProblem, WindowSolution};
pub use solve::{observation_errors, solve_window};
