//! Eight `f64` lanes, the exact kernel's only vector type, on three back ends.
//!
//! [`Simd`] is implemented by zero-sized tokens: [`Scalar`] (plain arrays, everywhere) and, on
//! x86-64, `Avx512` (one 512-bit register) and `Avx2` (two 256-bit registers), which can only be
//! made after the CPU was checked for the features. Every back end performs the same IEEE
//! operations lane by lane (fused multiply-adds where the scalar code fuses, the same `exp`
//! steps, the same horizontal order), so all three give the same bits.
//!
//! The kernel functions are generic over the token and `#[inline(always)]`; each back end's
//! entry point carries `#[target_feature]`, so the intrinsics inline into code compiled for them.
//! Vector code uses loops and functions, never closures: a closure may be compiled apart from
//! its caller, without the features, and its intrinsics then become calls.
use super::exp;

/// Lanes per vector.
pub const W: usize = 8;

/// Eight lanes of `f64` and what the kernel does with them.
pub trait Simd: Copy {
    type V: Copy;
    fn splat(self, x: f64) -> Self::V;
    fn load(self, s: &[f64; W]) -> Self::V;
    fn store(self, v: Self::V, s: &mut [f64; W]);
    fn add(self, a: Self::V, b: Self::V) -> Self::V;
    fn sub(self, a: Self::V, b: Self::V) -> Self::V;
    fn mul(self, a: Self::V, b: Self::V) -> Self::V;
    /// `a * b + c`, rounded once.
    fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// `c - a * b`, rounded once.
    fn fnma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V;
    /// Lane-wise `if b < a { b } else { a }`.
    fn min(self, a: Self::V, b: Self::V) -> Self::V;
    /// [`exp::exp_nonpos`] in every lane.
    fn exp(self, x: Self::V) -> Self::V;

    /// `((v0 + v1) + (v2 + v3)) + ((v4 + v5) + (v6 + v7))`.
    #[inline(always)]
    fn hsum(self, v: Self::V) -> f64 {
        let mut a = [0.0; W];
        self.store(v, &mut a);
        ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
    }
    /// The smallest lane.
    #[inline(always)]
    fn hmin(self, v: Self::V) -> f64 {
        let mut a = [0.0; W];
        self.store(v, &mut a);
        a.iter().copied().fold(f64::INFINITY, |m, x| if x < m { x } else { m })
    }
    /// `v` with lane `lane` set to `x`.
    #[inline(always)]
    fn with_lane(self, v: Self::V, lane: usize, x: f64) -> Self::V {
        let mut a = [0.0; W];
        self.store(v, &mut a);
        a[lane] = x;
        self.load(&a)
    }
}

/// Loads lanes `j..j + 8` of `s`.
#[inline(always)]
pub fn at(s: &[f64], j: usize) -> &[f64; W] {
    s[j..j + W].try_into().expect("eight lanes")
}

/// Lanes `j..j + 8` of `s`, writable.
#[inline(always)]
pub fn at_mut(s: &mut [f64], j: usize) -> &mut [f64; W] {
    (&mut s[j..j + W]).try_into().expect("eight lanes")
}

/// Plain arrays: the portable back end and the definition of the others' results.
#[derive(Clone, Copy)]
pub struct Scalar;

#[inline(always)]
fn map2(a: [f64; W], b: [f64; W], f: impl Fn(f64, f64) -> f64) -> [f64; W] {
    std::array::from_fn(|l| f(a[l], b[l]))
}

impl Simd for Scalar {
    type V = [f64; W];
    #[inline(always)]
    fn splat(self, x: f64) -> Self::V {
        [x; W]
    }
    #[inline(always)]
    fn load(self, s: &[f64; W]) -> Self::V {
        *s
    }
    #[inline(always)]
    fn store(self, v: Self::V, s: &mut [f64; W]) {
        *s = v;
    }
    #[inline(always)]
    fn add(self, a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| x * y)
    }
    #[inline(always)]
    fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        std::array::from_fn(|l| a[l].mul_add(b[l], c[l]))
    }
    #[inline(always)]
    fn fnma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V {
        std::array::from_fn(|l| (-a[l]).mul_add(b[l], c[l]))
    }
    #[inline(always)]
    fn min(self, a: Self::V, b: Self::V) -> Self::V {
        map2(a, b, |x, y| if y < x { y } else { x })
    }
    #[inline(always)]
    fn exp(self, x: Self::V) -> Self::V {
        x.map(exp::exp_nonpos)
    }
}

#[cfg(target_arch = "x86_64")]
pub use x86::{Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::super::exp::{LN2_HI, LN2_LO, LOG2E, ROUND, UNDERFLOW, exp_poly_coefficients};
    use super::{Simd, W};
    use std::arch::x86_64::*;

    /// AVX-512F (+ FMA) present: one 512-bit register per vector.
    #[derive(Clone, Copy)]
    pub struct Avx512(());

    impl Avx512 {
        /// The token, if the CPU has AVX-512F and FMA.
        pub fn detect() -> Option<Self> {
            (is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("fma")).then_some(Self(()))
        }
    }

    // SAFETY (every `unsafe` block below): an `Avx512` exists only where `detect` found the
    // features, and the loads and stores go through references to eight `f64`s.
    impl Simd for Avx512 {
        type V = __m512d;
        #[inline(always)]
        fn splat(self, x: f64) -> __m512d {
            unsafe { _mm512_set1_pd(x) }
        }
        #[inline(always)]
        fn load(self, s: &[f64; W]) -> __m512d {
            unsafe { _mm512_loadu_pd(s.as_ptr()) }
        }
        #[inline(always)]
        fn store(self, v: __m512d, s: &mut [f64; W]) {
            unsafe { _mm512_storeu_pd(s.as_mut_ptr(), v) }
        }
        #[inline(always)]
        fn add(self, a: __m512d, b: __m512d) -> __m512d {
            unsafe { _mm512_add_pd(a, b) }
        }
        #[inline(always)]
        fn sub(self, a: __m512d, b: __m512d) -> __m512d {
            unsafe { _mm512_sub_pd(a, b) }
        }
        #[inline(always)]
        fn mul(self, a: __m512d, b: __m512d) -> __m512d {
            unsafe { _mm512_mul_pd(a, b) }
        }
        #[inline(always)]
        fn fma(self, a: __m512d, b: __m512d, c: __m512d) -> __m512d {
            unsafe { _mm512_fmadd_pd(a, b, c) }
        }
        #[inline(always)]
        fn fnma(self, a: __m512d, b: __m512d, c: __m512d) -> __m512d {
            unsafe { _mm512_fnmadd_pd(a, b, c) }
        }
        #[inline(always)]
        fn min(self, a: __m512d, b: __m512d) -> __m512d {
            unsafe { _mm512_mask_blend_pd(_mm512_cmp_pd_mask::<_CMP_LT_OQ>(b, a), a, b) }
        }
        #[inline(always)]
        fn exp(self, x: __m512d) -> __m512d {
            unsafe {
                let under = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(x, _mm512_set1_pd(UNDERFLOW));
                let xc = _mm512_mask_blend_pd(under, x, _mm512_set1_pd(UNDERFLOW));
                let t = _mm512_add_pd(_mm512_mul_pd(xc, _mm512_set1_pd(LOG2E)), _mm512_set1_pd(ROUND));
                let n = _mm512_sub_pd(t, _mm512_set1_pd(ROUND));
                let r = _mm512_fnmadd_pd(n, _mm512_set1_pd(LN2_HI), xc);
                let r = _mm512_fnmadd_pd(n, _mm512_set1_pd(LN2_LO), r);
                let c = exp_poly_coefficients();
                let mut p = _mm512_set1_pd(c[0]);
                for &ci in &c[1..] {
                    p = _mm512_fmadd_pd(p, r, _mm512_set1_pd(ci));
                }
                let ni = _mm512_sub_epi64(_mm512_castpd_si512(t), _mm512_set1_epi64(ROUND.to_bits() as i64));
                let scale = _mm512_castsi512_pd(_mm512_slli_epi64::<52>(_mm512_add_epi64(ni, _mm512_set1_epi64(1023))));
                _mm512_maskz_mov_pd(!under, _mm512_mul_pd(p, scale))
            }
        }
    }

    /// AVX2 + FMA present: two 256-bit registers per vector.
    #[derive(Clone, Copy)]
    pub struct Avx2(());

    impl Avx2 {
        /// The token, if the CPU has AVX2 and FMA.
        pub fn detect() -> Option<Self> {
            (is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")).then_some(Self(()))
        }
    }

    /// [`Simd::exp`] on one 256-bit half (a function, not a closure, so that it inlines
    /// into code compiled for AVX2).
    #[inline(always)]
    fn exp4(x: __m256d) -> __m256d {
        // SAFETY: only reached through an `Avx2` token.
        unsafe {
            let under = _mm256_cmp_pd::<_CMP_LT_OQ>(x, _mm256_set1_pd(UNDERFLOW));
            let xc = _mm256_blendv_pd(x, _mm256_set1_pd(UNDERFLOW), under);
            let t = _mm256_add_pd(_mm256_mul_pd(xc, _mm256_set1_pd(LOG2E)), _mm256_set1_pd(ROUND));
            let n = _mm256_sub_pd(t, _mm256_set1_pd(ROUND));
            let r = _mm256_fnmadd_pd(n, _mm256_set1_pd(LN2_HI), xc);
            let r = _mm256_fnmadd_pd(n, _mm256_set1_pd(LN2_LO), r);
            let c = exp_poly_coefficients();
            let mut p = _mm256_set1_pd(c[0]);
            for &ci in &c[1..] {
                p = _mm256_fmadd_pd(p, r, _mm256_set1_pd(ci));
            }
            let ni = _mm256_sub_epi64(_mm256_castpd_si256(t), _mm256_set1_epi64x(ROUND.to_bits() as i64));
            let scale = _mm256_castsi256_pd(_mm256_slli_epi64::<52>(_mm256_add_epi64(ni, _mm256_set1_epi64x(1023))));
            _mm256_andnot_pd(under, _mm256_mul_pd(p, scale))
        }
    }

    // SAFETY (every `unsafe` block below): an `Avx2` exists only where `detect` found the
    // features, and the loads and stores go through references to eight `f64`s.
    impl Simd for Avx2 {
        type V = [__m256d; 2];
        #[inline(always)]
        fn splat(self, x: f64) -> Self::V {
            unsafe { [_mm256_set1_pd(x); 2] }
        }
        #[inline(always)]
        fn load(self, s: &[f64; W]) -> Self::V {
            unsafe { [_mm256_loadu_pd(s.as_ptr()), _mm256_loadu_pd(s.as_ptr().add(4))] }
        }
        #[inline(always)]
        fn store(self, v: Self::V, s: &mut [f64; W]) {
            unsafe {
                _mm256_storeu_pd(s.as_mut_ptr(), v[0]);
                _mm256_storeu_pd(s.as_mut_ptr().add(4), v[1]);
            }
        }
        #[inline(always)]
        fn add(self, a: Self::V, b: Self::V) -> Self::V {
            unsafe { [_mm256_add_pd(a[0], b[0]), _mm256_add_pd(a[1], b[1])] }
        }
        #[inline(always)]
        fn sub(self, a: Self::V, b: Self::V) -> Self::V {
            unsafe { [_mm256_sub_pd(a[0], b[0]), _mm256_sub_pd(a[1], b[1])] }
        }
        #[inline(always)]
        fn mul(self, a: Self::V, b: Self::V) -> Self::V {
            unsafe { [_mm256_mul_pd(a[0], b[0]), _mm256_mul_pd(a[1], b[1])] }
        }
        #[inline(always)]
        fn fma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V {
            unsafe { [_mm256_fmadd_pd(a[0], b[0], c[0]), _mm256_fmadd_pd(a[1], b[1], c[1])] }
        }
        #[inline(always)]
        fn fnma(self, a: Self::V, b: Self::V, c: Self::V) -> Self::V {
            unsafe { [_mm256_fnmadd_pd(a[0], b[0], c[0]), _mm256_fnmadd_pd(a[1], b[1], c[1])] }
        }
        #[inline(always)]
        fn min(self, a: Self::V, b: Self::V) -> Self::V {
            unsafe {
                [
                    _mm256_blendv_pd(a[0], b[0], _mm256_cmp_pd::<_CMP_LT_OQ>(b[0], a[0])),
                    _mm256_blendv_pd(a[1], b[1], _mm256_cmp_pd::<_CMP_LT_OQ>(b[1], a[1])),
                ]
            }
        }
        #[inline(always)]
        fn exp(self, x: Self::V) -> Self::V {
            [exp4(x[0]), exp4(x[1])]
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inputs that exercise every branch of `exp` and of `min`.
    fn lanes() -> Vec<[f64; W]> {
        let mut v = vec![
            [0.0, -1e-300, -0.5, -1.0, -30.5, -707.9, -708.0, -708.1],
            [-709.0, f64::NEG_INFINITY, 0.3, -0.34657359027997264, -0.3465735902799727, -2.5e-9, -123.456, -1e6],
        ];
        let mut x = -710.0;
        while x < 0.5 {
            v.push(std::array::from_fn(|l| x + 0.0137 * l as f64));
            x += 0.0137 * 8.0 + 0.001;
        }
        v
    }

    fn check<S: Simd>(s: S) {
        let r = Scalar;
        let data = lanes();
        for (a, b) in data.iter().zip(data.iter().skip(1)) {
            let (va, vb) = (s.load(a), s.load(b));
            let out = |v: S::V| {
                let mut o = [0.0; W];
                s.store(v, &mut o);
                o.map(f64::to_bits)
            };
            let bits = |v: [f64; W]| v.map(f64::to_bits);
            assert_eq!(out(s.exp(va)), bits(r.exp(*a)));
            assert_eq!(out(s.min(va, vb)), bits(r.min(*a, *b)));
            assert_eq!(out(s.fma(va, vb, va)), bits(r.fma(*a, *b, *a)));
            assert_eq!(out(s.fnma(va, vb, va)), bits(r.fnma(*a, *b, *a)));
            assert_eq!(s.hsum(va).to_bits(), r.hsum(*a).to_bits());
            assert_eq!(s.hmin(vb).to_bits(), r.hmin(*b).to_bits());
        }
    }

    #[test]
    fn every_back_end_gives_the_scalar_bits() {
        check(Scalar);
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(s) = Avx512::detect() {
                check(s);
            }
            if let Some(s) = Avx2::detect() {
                check(s);
            }
        }
    }
}
