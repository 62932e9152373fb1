//! The instruction set a run uses, and the block engine's passes compiled for each.
//!
//! The passes in [`engine`](super::engine) are generic over a [`Simd`](super::simd::Simd)
//! token and `#[inline(always)]`. Here each is wrapped once per x86-64 back end in a function
//! carrying that back end's `#[target_feature]`, so the generic code (and the intrinsics it
//! calls) is compiled for AVX-512 or AVX2 with FMA inside it; the plain [`Scalar`] form needs
//! no wrapper. [`detect`] picks the best back end the CPU has, once per kernel call, and the
//! functions below run a pass on the back end they are given. Every back end performs the
//! same operations, so the choice changes the speed, never the bits (tested).
use super::engine::{self, GradientInputs, Group, Padded, Part, StatsInputs, Visit};
use super::simd::Scalar;
#[cfg(target_arch = "x86_64")]
use super::simd::{Avx2, Avx512};

/// The back end a run uses.
#[derive(Clone, Copy)]
pub(super) enum Isa {
    /// AVX-512F with FMA.
    #[cfg(target_arch = "x86_64")]
    Avx512(Avx512),
    /// AVX2 with FMA.
    #[cfg(target_arch = "x86_64")]
    Avx2(Avx2),
    /// Plain scalar code (eight-lane arrays).
    Generic,
}

/// The best back end this CPU has.
pub(super) fn detect() -> Isa {
    #[cfg(target_arch = "x86_64")]
    {
        if let Some(t) = Avx512::detect() {
            return Isa::Avx512(t);
        }
        if let Some(t) = Avx2::detect() {
            return Isa::Avx2(t);
        }
    }
    Isa::Generic
}

/// One module per x86-64 back end, holding every pass compiled with its features enabled.
#[cfg(target_arch = "x86_64")]
macro_rules! compiled_for {
    ($module:ident, $token:ty, $features:literal) => {
        mod $module {
            use super::super::engine::{self, GradientInputs, Group, Padded, Part, StatsInputs, Visit};
            use super::*;

            #[target_feature(enable = $features)]
            pub(super) fn own_rows<const D: usize>(s: $token, p: &Padded<D>, r: usize) -> Vec<f64> {
                engine::own_rows(s, p, r)
            }

            #[target_feature(enable = $features)]
            pub(super) fn shift_rows<const D: usize>(
                s: $token,
                p: &Padded<D>,
                visit: &Visit,
                own: &[f64],
                r: usize,
            ) -> Vec<f64> {
                engine::shift_rows(s, p, visit, own, r)
            }

            #[target_feature(enable = $features)]
            pub(super) fn stats_group<const D: usize, const R: bool>(
                s: $token,
                q: &StatsInputs<D, R>,
                group: &Group,
            ) -> Part {
                engine::stats_group(s, q, group)
            }

            #[target_feature(enable = $features)]
            pub(super) fn gradient_group<const D: usize, const R: bool>(
                s: $token,
                q: &GradientInputs<D, R>,
                group: &Group,
            ) -> Part {
                engine::gradient_group(s, q, group)
            }
        }
    };
}
#[cfg(target_arch = "x86_64")]
compiled_for!(avx512, Avx512, "avx512f,fma");
#[cfg(target_arch = "x86_64")]
compiled_for!(avx2, Avx2, "avx2,fma");

/// Runs the pass `$pass` (a function of that name in [`engine`] and in each back end's
/// module) on the back end `$isa`.
macro_rules! dispatch {
    ($isa:expr, $pass:ident, ($($arg:expr),*)) => {
        match $isa {
            // SAFETY: the token proves the CPU has the features.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512(t) => unsafe { avx512::$pass(t, $($arg),*) },
            // SAFETY: the token proves the CPU has the features.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2(t) => unsafe { avx2::$pass(t, $($arg),*) },
            Isa::Generic => engine::$pass(Scalar, $($arg),*),
        }
    };
}

/// [`engine::own_rows`] on `isa`.
pub(super) fn own_rows<const D: usize>(isa: Isa, p: &Padded<D>, r: usize) -> Vec<f64> {
    dispatch!(isa, own_rows, (p, r))
}

/// [`engine::shift_rows`] on `isa`.
pub(super) fn shift_rows<const D: usize>(isa: Isa, p: &Padded<D>, visit: &Visit, own: &[f64], r: usize) -> Vec<f64> {
    dispatch!(isa, shift_rows, (p, visit, own, r))
}

/// [`engine::stats_group`] on `isa`.
pub(super) fn stats_group<const D: usize, const R: bool>(isa: Isa, q: &StatsInputs<D, R>, group: &Group) -> Part {
    dispatch!(isa, stats_group, (q, group))
}

/// [`engine::gradient_group`] on `isa`.
pub(super) fn gradient_group<const D: usize, const R: bool>(isa: Isa, q: &GradientInputs<D, R>, group: &Group) -> Part {
    dispatch!(isa, gradient_group, (q, group))
}
