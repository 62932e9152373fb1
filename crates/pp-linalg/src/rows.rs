//! Data read in row blocks: the input of [`Pca::fit_rows`](crate::Pca::fit_rows) and
//! [`Whitening::apply_rows`](crate::Whitening::apply_rows), so that a large pixel log (say
//! 6400 frames of 19,200 `u8` pixels, 123 MB) is never copied whole to `f64` (983 MB).
//!
//! A [`Rows`] source hands out consecutive rows converted to `f64`; the fits read it a block
//! of rows at a time (at most about 2^20 values, so 8 MB, per block and thread), convert,
//! centre and multiply the block, and go on to the next. [`RowMajor`] wraps a row-major slice
//! of `f64`, `f32` or `u8`; faer's [`MatRef`]`<f64>` and [`Mat`]`<f64>` are sources too.
//!
//! Every reduction over rows runs over the blocks in order, and the work inside a block is
//! split at fixed boundaries (rows for conversion, columns for the sums), so results never
//! depend on the number of rayon threads.
//!
//! ```
//! use pp_linalg::{RowMajor, Rows};
//! let pixels: Vec<u8> = (0..12).collect();
//! let frames = RowMajor::new(&pixels, 3, 4).unwrap();
//! let mut out = vec![0.0; 8];
//! frames.block(1, 2, &mut out);
//! assert_eq!(out, [4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]);
//! assert!(RowMajor::new(&pixels, 5, 4).is_err());
//! ```
use crate::error::{LinalgError, Result};
use faer::{Accum, Mat, MatMut, MatRef};
use rayon::prelude::*;

/// A data matrix (`n` rows of `D` values) that can be read a block of rows at a time.
///
/// Implementations must return the same values every time a row is read (a fit reads the
/// data several times: 2 q + 3 passes for the randomized solver with q power iterations).
pub trait Rows: Sync {
    /// The number of rows (samples) `n`.
    fn n_rows(&self) -> usize;
    /// The number of columns (features, e.g. pixels per frame) `D`.
    fn n_cols(&self) -> usize;
    /// Writes rows `start..start + len`, converted to `f64`, into `out` in row-major order.
    ///
    /// Callers pass `start + len <= n_rows()` and `out.len() == len * n_cols()`.
    fn block(&self, start: usize, len: usize, out: &mut [f64]);

    /// Every row, converted to `f64`, as one matrix (for work that needs the whole data in
    /// memory anyway, such as a fit without whitening).
    fn to_mat(&self) -> Mat<f64> {
        let (n, c) = (self.n_rows(), self.n_cols());
        let mut v = vec![0.0; n * c];
        self.block(0, n, &mut v);
        crate::from_row_major(n, c, &v)
    }
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for f64 {}
    impl Sealed for f32 {}
    impl Sealed for u8 {}
}

/// An element type a [`RowMajor`] source can hold: `f64`, `f32` or `u8`, each converted
/// exactly to `f64`.
pub trait Element: Copy + Sync + sealed::Sealed {
    /// The value as `f64` (exact for all three types).
    fn to_f64(self) -> f64;
}

impl Element for f64 {
    #[inline]
    fn to_f64(self) -> f64 {
        self
    }
}

impl Element for f32 {
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

impl Element for u8 {
    #[inline]
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
}

/// `n` rows of `D` values stored row-major in one slice (row `i` is
/// `data[i * D..(i + 1) * D]`), such as a log of camera frames.
#[derive(Debug, Clone, Copy)]
pub struct RowMajor<'a, T> {
    data: &'a [T],
    n_rows: usize,
    n_cols: usize,
}

impl<'a, T: Element> RowMajor<'a, T> {
    /// Wraps `data` as `n_rows x n_cols`.
    ///
    /// Errors with [`LinalgError::BufferLength`] unless `data.len() == n_rows * n_cols`.
    pub fn new(data: &'a [T], n_rows: usize, n_cols: usize) -> Result<Self> {
        if n_rows.checked_mul(n_cols) != Some(data.len()) {
            return Err(LinalgError::BufferLength {
                what: "row-major data",
                len: data.len(),
                rows: n_rows,
                cols: n_cols,
                expected: n_rows.saturating_mul(n_cols),
            });
        }
        Ok(Self { data, n_rows, n_cols })
    }

    /// The wrapped values.
    pub fn as_slice(&self) -> &'a [T] {
        self.data
    }
}

impl<T: Element> Rows for RowMajor<'_, T> {
    fn n_rows(&self) -> usize {
        self.n_rows
    }
    fn n_cols(&self) -> usize {
        self.n_cols
    }
    fn block(&self, start: usize, len: usize, out: &mut [f64]) {
        let d = self.n_cols;
        let src = &self.data[start * d..(start + len) * d];
        assert_eq!(out.len(), src.len(), "a row block's buffer must hold len * n_cols values");
        for (o, &v) in out.iter_mut().zip(src) {
            *o = v.to_f64();
        }
    }
}

impl Rows for MatRef<'_, f64> {
    fn n_rows(&self) -> usize {
        self.nrows()
    }
    fn n_cols(&self) -> usize {
        self.ncols()
    }
    fn block(&self, start: usize, len: usize, out: &mut [f64]) {
        let d = self.ncols();
        assert_eq!(out.len(), len * d, "a row block's buffer must hold len * n_cols values");
        let sub = self.subrows(start, len);
        for j in 0..d {
            let col = sub.col(j);
            for r in 0..len {
                out[r * d + j] = col[r];
            }
        }
    }
}

impl Rows for Mat<f64> {
    fn n_rows(&self) -> usize {
        self.nrows()
    }
    fn n_cols(&self) -> usize {
        self.ncols()
    }
    fn block(&self, start: usize, len: usize, out: &mut [f64]) {
        self.as_ref().block(start, len, out);
    }
}

/// At most this many values per row block (8 MB of `f64`).
const BLOCK_VALUES: usize = 1 << 20;
/// Rows per block: `BLOCK_VALUES / D`, clamped to this range.
const MIN_BLOCK_ROWS: usize = 8;
const MAX_BLOCK_ROWS: usize = 1024;
/// Rows per conversion task inside a block.
const CONVERT_ROWS: usize = 8;
/// Columns per task of a column-wise reduction inside a block.
const COL_CHUNK: usize = 256;

/// The block passes of the fits over a [`Rows`] source. Block boundaries depend only on `D`.
pub(crate) struct Blocks<'r, R: ?Sized> {
    rows: &'r R,
    n: usize,
    d: usize,
    block_rows: usize,
}

impl<'r, R: Rows + ?Sized> Blocks<'r, R> {
    pub(crate) fn new(rows: &'r R) -> Self {
        let (n, d) = (rows.n_rows(), rows.n_cols());
        let block_rows = (BLOCK_VALUES / d.max(1)).clamp(MIN_BLOCK_ROWS, MAX_BLOCK_ROWS);
        Self { rows, n, d, block_rows }
    }

    pub(crate) fn n_rows(&self) -> usize {
        self.n
    }

    fn starts(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.n).step_by(self.block_rows).map(|s| (s, self.block_rows.min(self.n - s)))
    }

    /// Reads rows `start..start + len` into `buf` (`len * D` values), minus `mean` if given,
    /// converting in parallel tasks of [`CONVERT_ROWS`] rows.
    fn load(&self, start: usize, buf: &mut [f64], mean: Option<&[f64]>) {
        let d = self.d;
        buf.par_chunks_mut(CONVERT_ROWS * d).enumerate().for_each(|(c, out)| {
            self.rows.block(start + c * CONVERT_ROWS, out.len() / d, out);
            if let Some(mu) = mean {
                for row in out.chunks_exact_mut(d) {
                    for (v, m) in row.iter_mut().zip(mu) {
                        *v -= m;
                    }
                }
            }
        });
    }

    /// The first non-finite value of a loaded block, as `(row in block, column, value)`.
    fn first_non_finite(&self, buf: &[f64]) -> Option<(usize, usize, f64)> {
        let d = self.d;
        buf.par_chunks(CONVERT_ROWS * d).enumerate().find_map_first(|(c, chunk)| {
            chunk.iter().position(|v| !v.is_finite()).map(|p| (c * CONVERT_ROWS + p / d, p % d, chunk[p]))
        })
    }

    /// The column means (each summed in row order), checking every value is finite, and
    /// whether all rows are the same point.
    pub(crate) fn mean(&self, what: &'static str) -> Result<(Vec<f64>, bool)> {
        let d = self.d;
        let mut sums = vec![0.0; d];
        let mut first: Vec<f64> = Vec::new();
        let mut same = true;
        let mut buf = vec![0.0; self.block_rows * d];
        for (start, len) in self.starts() {
            let buf = &mut buf[..len * d];
            self.load(start, buf, None);
            if let Some((r, col, value)) = self.first_non_finite(buf) {
                return Err(LinalgError::NonFinite { what, row: start + r, col, value });
            }
            if first.is_empty() {
                first = buf[..d].to_vec();
            }
            if same {
                same = buf.par_chunks(d).all(|row| row == first.as_slice());
            }
            let buf = &*buf;
            sums.par_chunks_mut(COL_CHUNK).enumerate().for_each(|(c, acc)| {
                for row in buf.chunks_exact(d) {
                    for (a, v) in acc.iter_mut().zip(&row[c * COL_CHUNK..]) {
                        *a += v;
                    }
                }
            });
        }
        let n = self.n as f64;
        Ok((sums.into_iter().map(|s| s / n).collect(), same))
    }

    /// `(X - 1 mean^T) Z` (`n x l`) for `Z` (`D x l`): blocks in parallel, each on its own.
    /// With `check`, every value read must be finite (the first bad one in row-major order
    /// is the error, named `check`).
    pub(crate) fn centred_times(
        &self,
        mean: &[f64],
        z: MatRef<'_, f64>,
        check: Option<&'static str>,
    ) -> Result<Mat<f64>> {
        let d = self.d;
        let l = z.ncols();
        let blocks: Vec<(usize, usize)> = self.starts().collect();
        let parts: Vec<Result<Mat<f64>>> = blocks
            .par_iter()
            .map(|&(start, len)| {
                let mut buf = vec![0.0; len * d];
                self.rows.block(start, len, &mut buf);
                if let Some(what) = check
                    && let Some(p) = buf.iter().position(|v| !v.is_finite())
                {
                    return Err(LinalgError::NonFinite { what, row: start + p / d, col: p % d, value: buf[p] });
                }
                for row in buf.chunks_exact_mut(d) {
                    for (v, m) in row.iter_mut().zip(mean) {
                        *v -= m;
                    }
                }
                let xb = MatRef::from_row_major_slice(&buf, len, d);
                let mut yb = Mat::zeros(len, l);
                crate::matmul(yb.as_mut(), Accum::Replace, xb, z, 1.0);
                Ok(yb)
            })
            .collect();
        let mut y = Mat::zeros(self.n, l);
        for (&(start, len), part) in blocks.iter().zip(parts) {
            y.as_mut().subrows_mut(start, len).copy_from(part?);
        }
        Ok(y)
    }

    /// `(X - 1 mean^T)^T Y` (`D x l`) for `Y` (`n x l`), summed over the blocks in order;
    /// with `sq`, also each column's sum of squared deviations from the mean.
    pub(crate) fn centred_transpose_times(
        &self,
        mean: &[f64],
        y: MatRef<'_, f64>,
        mut sq: Option<&mut Vec<f64>>,
    ) -> Mat<f64> {
        let d = self.d;
        let l = y.ncols();
        // W^T, column-major (l x D): column chunks are contiguous.
        let mut wt = vec![0.0; l * d];
        if let Some(sq) = sq.as_deref_mut() {
            *sq = vec![0.0; d];
        }
        let mut buf = vec![0.0; self.block_rows * d];
        for (start, len) in self.starts() {
            let buf = &mut buf[..len * d];
            self.load(start, buf, Some(mean));
            let xb = MatRef::from_row_major_slice(buf, len, d);
            let yb_t = y.subrows(start, len).transpose();
            wt.par_chunks_mut(COL_CHUNK * l).enumerate().for_each(|(c, chunk)| {
                let cols = chunk.len() / l;
                let dst = MatMut::from_column_major_slice_mut(chunk, l, cols);
                crate::matmul(dst, Accum::Add, yb_t, xb.subcols(c * COL_CHUNK, cols), 1.0);
            });
            if let Some(sq) = sq.as_deref_mut() {
                let buf = &*buf;
                sq.par_chunks_mut(COL_CHUNK).enumerate().for_each(|(c, acc)| {
                    for row in buf.chunks_exact(d) {
                        for (a, v) in acc.iter_mut().zip(&row[c * COL_CHUNK..]) {
                            *a += v * v;
                        }
                    }
                });
            }
        }
        MatRef::from_column_major_slice(&wt, l, d).transpose().to_owned()
    }

    /// `(X - 1 mean^T)^T (X - 1 mean^T)` (`D x D`), summed over the blocks in order.
    pub(crate) fn centred_gram(&self, mean: &[f64]) -> Mat<f64> {
        let d = self.d;
        let mut g = vec![0.0; d * d];
        let mut buf = vec![0.0; self.block_rows * d];
        for (start, len) in self.starts() {
            let buf = &mut buf[..len * d];
            self.load(start, buf, Some(mean));
            let xb = MatRef::from_row_major_slice(buf, len, d);
            g.par_chunks_mut(COL_CHUNK * d).enumerate().for_each(|(c, chunk)| {
                let cols = chunk.len() / d;
                let dst = MatMut::from_column_major_slice_mut(chunk, d, cols);
                crate::matmul(dst, Accum::Add, xb.transpose(), xb.subcols(c * COL_CHUNK, cols), 1.0);
            });
        }
        MatRef::from_column_major_slice(&g, d, d).to_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_agree() {
        let vals: Vec<u8> = (0..35).map(|v| (v * 7 % 256) as u8).collect();
        let f: Vec<f32> = vals.iter().map(|&v| f32::from(v)).collect();
        let m = Mat::from_fn(5, 7, |i, j| f64::from(vals[i * 7 + j]));
        let (a, b) = (RowMajor::new(&vals, 5, 7).unwrap(), RowMajor::new(&f, 5, 7).unwrap());
        let (mut x, mut y, mut z) = (vec![0.0; 14], vec![0.0; 14], vec![0.0; 14]);
        a.block(2, 2, &mut x);
        b.block(2, 2, &mut y);
        m.block(2, 2, &mut z);
        assert_eq!(x, y);
        assert_eq!(x, z);
        assert_eq!(x[0], f64::from(vals[14]));
    }

    #[test]
    fn centred_products_match_dense_ones() {
        let x = Mat::from_fn(37, 5, |i, j| ((i * 13 + j * 7) % 11) as f64 - 0.25 * j as f64);
        let blocks = Blocks { rows: &x, n: 37, d: 5, block_rows: 8 };
        let (mean, same) = blocks.mean("x").unwrap();
        assert!(!same);
        let xc = Mat::from_fn(37, 5, |i, j| x[(i, j)] - mean[j]);
        let z = Mat::from_fn(5, 3, |i, j| (i + 2 * j) as f64 * 0.1);
        let y = blocks.centred_times(&mean, z.as_ref(), None).unwrap();
        let want = &xc * &z;
        let w = blocks.centred_transpose_times(&mean, want.as_ref(), None);
        let want_w = xc.transpose() * &want;
        let g = blocks.centred_gram(&mean);
        let want_g = xc.transpose() * &xc;
        for (got, want) in [(&y, &want), (&w, &want_w), (&g, &want_g)] {
            assert_eq!(got.shape(), want.shape());
            for i in 0..got.nrows() {
                for j in 0..got.ncols() {
                    assert!((got[(i, j)] - want[(i, j)]).abs() < 1e-9 * (1.0 + want[(i, j)].abs()));
                }
            }
        }
    }
}
