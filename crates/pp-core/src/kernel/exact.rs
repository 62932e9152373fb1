//! The exact kernel: every pair, on the block engine with every block pair visited.
use super::engine::{MAX_BLOCK_D, Visit, run_visit};
use super::{Projected, Sums};

/// The exact kernel (`mass = 1`): all `n (n - 1)` ordered pairs.
///
/// Vectorised for `d <= 8` ([`MAX_BLOCK_D`]; AVX-512 or AVX2 with FMA where the CPU has
/// them, the same results either way); larger `d` use the scalar
/// [`reference`](super::reference) form.
/// A partition with fewer than two points has no neighbours: the caller rejects it.
pub fn exact(p: &Projected) -> Sums {
    match p.d {
        1..=MAX_BLOCK_D => run_visit(p, |_| Visit::All),
        _ => super::reference(p),
    }
}
