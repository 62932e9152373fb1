//! Code shared by the examples, one copy of each: seed derivation ([`seeds`]), statistics
//! ([`stats`]), the command-line settings of the pendulum and robot examples ([`args`]), the
//! camera robot's protocol, which the robot example and the suite both run ([`camera`]), and
//! the progress bar of their parallel loops ([`progress`]).
//!
//! An example at the top of `examples/` includes it with `mod common;`, one in a subdirectory
//! with `#[path = "../common/mod.rs"] mod common;`.

// Each example compiles this module into its own crate and uses only part of it; the rest
// would be dead code there (and fail `clippy -- -D warnings`).
#![allow(dead_code)]

pub mod args;
pub mod camera;
pub mod progress;
pub mod seeds;
pub mod stats;
