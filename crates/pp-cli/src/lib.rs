//! The file formats and errors of the `pp` command (the command itself is `src/main.rs`), as a
//! library so that the readers can be tested and fuzzed on bytes as well as on files.
//!
//! * [`io`]: matrices and action vectors as `.npy` or `.csv` files;
//! * [`error`]: the command's errors, each one line naming the file or flag it concerns.
pub mod error;
pub mod io;
