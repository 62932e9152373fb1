//! The learned state map: whitening, `A` and the unit box, as one value ([`StateMap`]) with
//! every way to build one (the fit, the principal components, TICA, the linear predictive
//! projection, a given `A`), and its affine form for control loops ([`AffineMap`]).
use crate::baseline::{linear_predictive_projection, tica_projection};
use crate::error::{CoreError, Result};
use crate::trace::FitTrace;
use crate::vector::norm;
use faer::{ColRef, Mat, MatRef};
use pp_linalg::{KeepComponents, Transitions, UnitBox, Whitening};
use serde::{Deserialize, Serialize};

/// A fitted map from raw observations to the learned state space: whitening, `A`, unit box.
///
/// Built by [`fit`](crate::fit()), by [`StateMap::principal_components`] (the PCA baseline),
/// [`StateMap::tica`], [`StateMap::linear_predictive`] or [`StateMap::from_projection`] (any
/// given `A`); read back by [`StateMap::from_json`], which checks that the parts agree.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "StateMapParts")]
pub struct StateMap {
    whitening: Option<Whitening>,
    #[serde(with = "pp_linalg::serde_mat")]
    projection: Mat<f64>,
    scaling: UnitBox,
    trace: Option<FitTrace>,
}

/// A [`StateMap`] as read, before its parts are checked against one another.
#[derive(Deserialize)]
struct StateMapParts {
    whitening: Option<Whitening>,
    #[serde(with = "pp_linalg::serde_mat")]
    projection: Mat<f64>,
    scaling: UnitBox,
    #[serde(default)]
    trace: Option<FitTrace>,
}

impl TryFrom<StateMapParts> for StateMap {
    type Error = CoreError;
    fn try_from(p: StateMapParts) -> Result<Self> {
        let map = Self { whitening: p.whitening, projection: p.projection, scaling: p.scaling, trace: p.trace };
        map.validate()?;
        Ok(map)
    }
}

impl StateMap {
    /// A map with a given projection `a` (`d x k`, `k` the whitening's output width, or the
    /// raw width without whitening) and no fit: the unit-box scaling is fitted on the
    /// projected `training_states` (`n x D`, raw). For baselines such as a random or a
    /// linear-model projection; [`principal_components`](Self::principal_components) is the
    /// PCA one.
    ///
    /// Errors: `training_states` of the wrong width or empty, an `a` of the wrong width, with
    /// no rows or more rows than columns, or one that is zero or not finite.
    pub fn from_projection(
        whitening: Option<Whitening>,
        a: Mat<f64>,
        training_states: MatRef<'_, f64>,
    ) -> Result<Self> {
        let k = whitening.as_ref().map_or(training_states.ncols(), Whitening::n_components);
        if a.ncols() != k || a.nrows() == 0 || a.nrows() > k {
            return Err(CoreError::MatrixShape {
                rows: a.nrows().clamp(1, k.max(1)),
                cols: k,
                found_rows: a.nrows(),
                found_cols: a.ncols(),
            });
        }
        let values = pp_linalg::to_row_major(a.as_ref());
        let norm = norm(&values);
        if !(norm.is_finite() && norm > 0.0) {
            return Err(CoreError::DegenerateMatrix { norm });
        }
        Self::assemble(whitening, a, training_states, None)
    }

    /// The first `n_components` principal components, whitened and scaled to the unit box:
    /// the baseline predictive projections is compared against (the fit's starting point
    /// `[I 0]`, with no minimisation). The whitening keeps exactly `n_components` directions.
    ///
    /// ```
    /// use pp_core::StateMap;
    /// use pp_linalg::{Mat, Transitions};
    /// let s = Mat::from_fn(30, 3, |i, j| ((i * (j + 3) * 17) % 11) as f64);
    /// let s2 = Mat::from_fn(30, 3, |i, j| s[((i + 1) % 30, j)]);
    /// let data = Transitions::new(s, vec![0; 30], vec![0.0; 30], s2, vec![false; 30], 1).unwrap();
    /// let pca = StateMap::principal_components(&data, 2).unwrap();
    /// assert_eq!((pca.n_features(), pca.n_components()), (3, 2));
    /// assert!(pca.trace().is_none());
    /// ```
    ///
    /// Errors: `n_components` zero or above the state width, or data that do not span
    /// `n_components` directions (or cannot be whitened at all).
    pub fn principal_components(data: &Transitions, n_components: usize) -> Result<Self> {
        if n_components == 0 || n_components > data.n_features() {
            return Err(CoreError::InvalidComponents { n_components, n_features: data.n_features() });
        }
        // Exact below 2048 columns; on wider frames the randomized solver (PcaSolver::Auto).
        let whitening =
            Whitening::fit_with(data.states(), KeepComponents::Count(n_components), pp_linalg::PcaSolver::Auto)?;
        let identity = Mat::from_fn(n_components, n_components, |i, j| if i == j { 1.0 } else { 0.0 });
        Self::assemble(Some(whitening), identity, data.states(), None)
    }

    /// TICA as a state map: whitening (fitted on `data`'s states), [`tica_projection`] and the
    /// unit-box scaling of the projected states. Nothing is minimised, so the map has no
    /// [`trace`](StateMap::trace).
    ///
    /// Errors: those of the whitening and of [`tica_projection`].
    pub fn tica(data: &Transitions, n_components: usize) -> Result<Self> {
        Self::tica_with(data, n_components, KeepComponents::All)
    }

    /// [`tica`](Self::tica) with the whitening's components chosen by `whitening` (the fit's
    /// [`FitParams::whitening`](crate::FitParams::whitening) setting: `Count(30)` on pixels,
    /// where most of the non-null directions carry noise).
    ///
    /// Errors: those of [`tica`](Self::tica).
    pub fn tica_with(data: &Transitions, n_components: usize, whitening: KeepComponents) -> Result<Self> {
        Self::closed_form(data, n_components, whitening, tica_projection)
    }

    /// The linear predictive projection as a state map: whitening (fitted on `data`'s
    /// states), [`linear_predictive_projection`] and the unit-box scaling of the projected
    /// states. Nothing is minimised, so the map has no [`trace`](StateMap::trace).
    ///
    /// Errors: those of the whitening and of [`linear_predictive_projection`].
    pub fn linear_predictive(data: &Transitions, n_components: usize) -> Result<Self> {
        Self::linear_predictive_with(data, n_components, KeepComponents::All)
    }

    /// [`linear_predictive`](Self::linear_predictive) with the whitening's components chosen
    /// by `whitening`, as [`tica_with`](Self::tica_with).
    ///
    /// Errors: those of [`linear_predictive`](Self::linear_predictive).
    pub fn linear_predictive_with(data: &Transitions, n_components: usize, whitening: KeepComponents) -> Result<Self> {
        Self::closed_form(data, n_components, whitening, linear_predictive_projection)
    }

    /// A closed-form projection of the whitened data as a state map.
    fn closed_form(
        data: &Transitions,
        n_components: usize,
        whitening: KeepComponents,
        solve: fn(&Transitions, usize) -> Result<Mat<f64>>,
    ) -> Result<Self> {
        let (w, white) = crate::baseline::whiten(data, whitening)?;
        let a = solve(&white, n_components)?;
        Self::from_projection(Some(w), a, data.states())
    }

    /// Fits the unit box on the projected training states; the parts are known to agree.
    pub(crate) fn assemble(
        whitening: Option<Whitening>,
        projection: Mat<f64>,
        training_states: MatRef<'_, f64>,
        trace: Option<FitTrace>,
    ) -> Result<Self> {
        let mut map = Self { whitening, projection, scaling: UnitBox::identity(0), trace };
        let z = map.project(training_states)?;
        map.scaling = UnitBox::fit(z.as_ref())?;
        Ok(map)
    }

    /// [`assemble`](Self::assemble) from the whitened training states (the states themselves
    /// for a map without whitening), as the fit holds them.
    pub(crate) fn assemble_whitened(
        whitening: Option<Whitening>,
        projection: Mat<f64>,
        whitened_states: MatRef<'_, f64>,
        trace: Option<FitTrace>,
    ) -> Result<Self> {
        let z = whitened_states * projection.transpose();
        let scaling = UnitBox::fit(z.as_ref())?;
        Ok(Self { whitening, projection, scaling, trace })
    }

    /// Checks that the parts agree in shape and hold finite numbers (for maps read from a
    /// file).
    fn validate(&self) -> Result<()> {
        let bad = |what: String| Err(CoreError::InvalidStateMap(what));
        let (d, k) = (self.projection.nrows(), self.projection.ncols());
        if d == 0 || k == 0 {
            return bad(format!("the projection is {d} x {k}; it needs at least one row and one column"));
        }
        if d > k {
            return bad(format!("the projection is {d} x {k}; it cannot have more rows than columns"));
        }
        // Each part has checked itself while it was read (pp-linalg's `Pca` and `UnitBox`
        // validate their own shapes and numbers); what is left is that they agree.
        if let Some(w) = &self.whitening {
            let u = w.pca().components();
            if u.nrows() != k {
                return bad(format!(
                    "the whitening has {} components but the projection has {k} columns; they must agree",
                    u.nrows()
                ));
            }
        }
        let (lo, hi) = self.scaling.bounds();
        if lo.len() != d || hi.len() != d {
            return bad(format!(
                "the scaling has {} minima and {} maxima but the projection has {d} rows; they must agree",
                lo.len(),
                hi.len()
            ));
        }
        Ok(())
    }
    /// Raw observation width.
    pub fn n_features(&self) -> usize {
        self.whitening.as_ref().map_or(self.projection.ncols(), Whitening::n_features)
    }
    /// Output width `d`.
    pub fn n_components(&self) -> usize {
        self.projection.nrows()
    }
    /// `A` (`d x k`, acting on whitened coordinates when whitening is on).
    pub fn projection(&self) -> MatRef<'_, f64> {
        self.projection.as_ref()
    }
    /// The whitening, if the map uses one.
    pub fn whitening(&self) -> Option<&Whitening> {
        self.whitening.as_ref()
    }
    /// The unit-box scaling fitted on the projected training states.
    pub fn scaling(&self) -> &UnitBox {
        &self.scaling
    }
    /// What the fit did (with the settings it was fitted with,
    /// [`FitTrace::params`]); `None` for a map that was not fitted
    /// ([`principal_components`](Self::principal_components), [`tica`](Self::tica),
    /// [`linear_predictive`](Self::linear_predictive),
    /// [`from_projection`](Self::from_projection)).
    pub fn trace(&self) -> Option<&FitTrace> {
        self.trace.as_ref()
    }
    /// Whitening and `A`, without the unit-box scaling.
    ///
    /// Errors: observations without `D` columns, or with a value that is not finite (a NaN
    /// in would otherwise come out as a NaN state).
    pub fn project(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        self.check_width(x.ncols())?;
        pp_linalg::check_finite("observations for the state map", x)?;
        let white;
        let x = match &self.whitening {
            Some(w) => {
                white = w.apply(x)?;
                white.as_ref()
            }
            None => x,
        };
        Ok(x * self.projection.transpose())
    }
    /// Maps observations (`n x D`) to the learned state space (`n x d`, the training states
    /// in `[0, 1]^d`).
    pub fn transform(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        Ok(self.scaling.apply(self.project(x)?.as_ref())?)
    }
    /// [`transform`](Self::transform) of the rows of a [`pp_linalg::Rows`] source (a
    /// row-major `u8`, `f32` or `f64` array in [`RowMajor`](pp_linalg::RowMajor)), read a
    /// block of rows at a time when the map whitens, so a pixel log is mapped without an
    /// `f64` copy of it. The same numbers as `transform` up to rounding.
    ///
    /// ```
    /// # use pp_core::{FitParams, fit};
    /// # use pp_linalg::{Mat, RowMajor, Transitions};
    /// # let s = Mat::from_fn(40, 3, |i, j| ((i * (j + 2) * 37) % 23) as f64);
    /// # let s2 = Mat::from_fn(40, 3, |i, j| s[((i + 1) % 40, j)]);
    /// # let data = Transitions::new(s, vec![0; 40], vec![0.0; 40], s2, vec![false; 40], 1).unwrap();
    /// let map = fit(&data, &FitParams::new(2).max_evals(10)).unwrap();
    /// let frames: Vec<u8> = vec![3, 7, 11, 0, 22, 5];
    /// let z = map.transform_rows(&RowMajor::new(&frames, 2, 3).unwrap()).unwrap();
    /// let x = Mat::from_fn(2, 3, |i, j| f64::from(frames[i * 3 + j]));
    /// assert!((z[(1, 0)] - map.transform(x.as_ref()).unwrap()[(1, 0)]).abs() < 1e-9);
    /// ```
    ///
    /// Errors: a width other than [`n_features`](Self::n_features), or a non-finite value.
    pub fn transform_rows<R: pp_linalg::Rows + ?Sized>(&self, rows: &R) -> Result<Mat<f64>> {
        self.check_width(rows.n_cols())?;
        match &self.whitening {
            Some(w) => Ok(self.scaling.apply((w.apply_rows(rows)? * self.projection.transpose()).as_ref())?),
            None => self.transform(rows.to_mat().as_ref()),
        }
    }
    /// Observations of `width` columns fit this map, or the error that says they do not.
    fn check_width(&self, width: usize) -> Result<()> {
        if width != self.n_features() {
            return Err(pp_linalg::LinalgError::ColumnMismatch {
                what: "observations for the state map",
                expected: self.n_features(),
                found: width,
            }
            .into());
        }
        Ok(())
    }
    /// The whole map (whitening, `A`, unit box) folded into one affine map `z = M x + c`, for
    /// mapping one observation at a time without allocating (a control loop's every step).
    /// It agrees with [`transform`](Self::transform) to rounding.
    ///
    /// ```
    /// # use pp_core::{FitParams, fit};
    /// # use pp_linalg::{Mat, Transitions};
    /// # let s = Mat::from_fn(40, 3, |i, j| ((i * (j + 2) * 37) % 23) as f64 / 7.0);
    /// # let s2 = Mat::from_fn(40, 3, |i, j| s[(i, j)] * 0.9 + 0.1 * s[(i, (j + 1) % 3)]);
    /// # let data = Transitions::new(s, (0..40).map(|i| i % 2).collect(), vec![0.0; 40], s2, vec![false; 40], 2).unwrap();
    /// let map = fit(&data, &FitParams::new(2).max_evals(10)).unwrap();
    /// let affine = map.affine();
    /// let mut z = [0.0; 2];
    /// affine.apply(&[0.5, 1.0, 2.0], &mut z).unwrap();
    /// let expected = map.transform_one(&[0.5, 1.0, 2.0]).unwrap();
    /// assert!((z[0] - expected[0]).abs() < 1e-12 && (z[1] - expected[1]).abs() < 1e-12);
    /// ```
    pub fn affine(&self) -> AffineMap {
        let (d, dim) = (self.n_components(), self.n_features());
        // The linear part of the whitening (k x D) and its centre.
        let (lin, mean) = match &self.whitening {
            Some(w) => {
                let pca = w.pca();
                let (u, var) = (pca.components(), pca.variances());
                (Mat::from_fn(u.nrows(), dim, |c, j| u[(c, j)] / var[c].sqrt()), pca.mean().to_vec())
            }
            None => (Mat::from_fn(dim, dim, |i, j| if i == j { 1.0 } else { 0.0 }), vec![0.0; dim]),
        };
        let (lo, hi) = self.scaling.bounds();
        let mut m = vec![0.0; d * dim];
        let mut c = vec![0.0; d];
        for i in 0..d {
            let width = hi[i] - lo[i];
            let (scale, offset) = if width > 0.0 { (1.0 / width, -lo[i] / width) } else { (0.0, 0.5) };
            for j in 0..dim {
                let aw: f64 = (0..lin.nrows()).map(|k| self.projection[(i, k)] * lin[(k, j)]).sum();
                m[i * dim + j] = scale * aw;
            }
            c[i] = offset - (0..dim).map(|j| m[i * dim + j] * mean[j]).sum::<f64>();
        }
        AffineMap { m, c, n_features: dim }
    }
    /// The same transitions with states and next states mapped by
    /// [`transform`](Self::transform) (actions, rewards and terminal flags unchanged): the
    /// data LSPI learns from in the learned state space.
    ///
    /// Errors: transitions of another state width than the map's.
    pub fn transform_transitions(&self, data: &Transitions) -> Result<Transitions> {
        data.try_map_states(|m| self.transform(m))
    }

    /// The same state space turned to its principal axes: `mapped` is this map's
    /// [`transform`](Self::transform) of the training states, and the new map's coordinates
    /// are their principal components (in order of decreasing variance, signs fixed as
    /// [`pp_linalg::Pca`] fixes them), scaled to the unit box of the turned points. The map
    /// is `V^T` times this one, up to the box: distances change, the information does not.
    /// For learners that cut along coordinates (the trees of [`fqi`](../pp_lspi/fn.fqi.html)),
    /// whose cuts are then along the directions the data spread most. The new map has no
    /// [`trace`](Self::trace): its projection is not what a fit returned.
    ///
    /// ```
    /// use pp_core::StateMap;
    /// use pp_linalg::Mat;
    /// // A map of (x, x + small y): its two coordinates are nearly one.
    /// let s = Mat::from_fn(50, 2, |i, j| if j == 0 { (i % 7) as f64 } else { (i % 7) as f64 + 0.1 * (i % 5) as f64 });
    /// let a = Mat::from_fn(2, 2, |i, j| if i == j { 1.0 } else { 0.0 });
    /// let map = StateMap::from_projection(None, a, s.as_ref()).unwrap();
    /// let turned = map.principal_axes(map.transform(s.as_ref()).unwrap().as_ref()).unwrap();
    /// let z = turned.transform(s.as_ref()).unwrap();
    /// // Its second axis holds what the first does not: the small y.
    /// let y: Vec<f64> = (0..50).map(|i| (i % 5) as f64).collect();
    /// let zy: Vec<f64> = (0..50).map(|i| z[(i, 1)]).collect();
    /// let corr = |a: &[f64], b: &[f64]| {
    ///     let (ma, mb) = (a.iter().sum::<f64>() / 50.0, b.iter().sum::<f64>() / 50.0);
    ///     let c: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    ///     c / (a.iter().map(|x| (x - ma).powi(2)).sum::<f64>() * b.iter().map(|y| (y - mb).powi(2)).sum::<f64>()).sqrt()
    /// };
    /// assert!(corr(&zy, &y).abs() > 0.99);
    /// ```
    ///
    /// Errors: `mapped` without `d` columns, empty, not finite, or spanning fewer than `d`
    /// directions (a coordinate that never varies, or two that always move together).
    pub fn principal_axes(&self, mapped: MatRef<'_, f64>) -> Result<Self> {
        let d = self.n_components();
        if mapped.ncols() != d {
            return Err(pp_linalg::LinalgError::ColumnMismatch {
                what: "mapped training states",
                expected: d,
                found: mapped.ncols(),
            }
            .into());
        }
        let pca = pp_linalg::Pca::fit(mapped, KeepComponents::Count(d))?;
        let v = pca.components();
        // z = D (p - lo) with D the box's inverse widths, so V^T z + V^T D lo = V^T D A w.
        let (lo, hi) = self.scaling.bounds();
        let inv: Vec<f64> = lo.iter().zip(hi).map(|(l, h)| if h > l { 1.0 / (h - l) } else { 0.0 }).collect();
        let vd = Mat::from_fn(d, d, |i, c| v[(i, c)] * inv[c]);
        let a = &vd * &self.projection;
        let shift = &vd * ColRef::from_slice(lo);
        let mut turned = mapped * v.transpose();
        for i in 0..d {
            turned.col_mut(i).iter_mut().for_each(|t| *t += shift[i]);
        }
        let scaling = UnitBox::fit(turned.as_ref())?;
        Ok(Self { whitening: self.whitening.clone(), projection: a, scaling, trace: None })
    }
    /// Maps one observation.
    pub fn transform_one(&self, x: &[f64]) -> Result<Vec<f64>> {
        let m = pp_linalg::from_row_major(1, x.len(), x);
        let z = self.transform(m.as_ref())?;
        Ok((0..z.ncols()).map(|j| z[(0, j)]).collect())
    }
    /// The map as JSON.
    ///
    /// # Panics
    ///
    /// Never for a map built by this crate: every part serialises (a failure would be a bug
    /// in the derived serialisation).
    #[track_caller]
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("a state map always serialises")
    }
    /// Reads a map written by [`to_json`](Self::to_json) and checks that its parts agree:
    /// the whitening's output width is the projection's column count, the scaling's width
    /// its row count, every number is finite and every scaling range non-empty.
    ///
    /// Errors: [`CoreError::Serde`] for text that is not a state map,
    /// [`CoreError::InvalidStateMap`] (saying what disagrees) for one whose parts do not fit.
    pub fn from_json(s: &str) -> Result<Self> {
        // A part that reads as JSON but fails its own checks (a whitening whose mean and
        // components disagree, say) is a corrupted map, like parts that disagree with each other.
        let parts: StateMapParts = serde_json::from_str(s).map_err(|e| match e.classify() {
            serde_json::error::Category::Data => CoreError::InvalidStateMap(e.to_string()),
            _ => CoreError::Serde(e.to_string()),
        })?;
        Self::try_from(parts)
    }
}

/// A [`StateMap`] as one affine map `z = M x + c` (`M` is `d x D`); see [`StateMap::affine`].
#[derive(Debug, Clone, PartialEq)]
pub struct AffineMap {
    /// `M`, row-major.
    m: Vec<f64>,
    c: Vec<f64>,
    n_features: usize,
}

impl AffineMap {
    /// Observation width `D`.
    pub fn n_features(&self) -> usize {
        self.n_features
    }
    /// Output width `d`.
    pub fn n_components(&self) -> usize {
        self.c.len()
    }
    /// Writes `M x + c` into `z` (no allocation).
    ///
    /// Errors: `x` without `D` values or with a value that is not finite, or `z` without `d`.
    pub fn apply(&self, x: &[f64], z: &mut [f64]) -> Result<()> {
        let check = |what, expected, found| {
            if expected == found {
                Ok(())
            } else {
                Err(pp_linalg::LinalgError::ColumnMismatch { what, expected, found })
            }
        };
        check("observation for the affine state map", self.n_features, x.len())?;
        check("output of the affine state map", self.c.len(), z.len())?;
        if let Some(col) = x.iter().position(|v| !v.is_finite()) {
            let what = "observation for the affine state map";
            return Err(pp_linalg::LinalgError::NonFinite { what, row: 0, col, value: x[col] }.into());
        }
        for (i, zi) in z.iter_mut().enumerate() {
            let row = &self.m[i * self.n_features..(i + 1) * self.n_features];
            *zi = self.c[i] + row.iter().zip(x).map(|(a, b)| a * b).sum::<f64>();
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fit::tests::rotation_data;
    use crate::{FitParams, Rows, fit};

    #[test]
    fn principal_axes_are_the_mapped_points_principal_components() {
        let data = rotation_data(200, 3);
        let map = fit(&data, &FitParams::new(2).max_evals(20)).unwrap();
        let z = map.transform(data.states()).unwrap();
        let turned = map.principal_axes(z.as_ref()).unwrap();
        assert!(turned.trace().is_none());
        // The turned map's points are the principal components of z, scaled to the box.
        let pca = pp_linalg::Pca::fit(z.as_ref(), KeepComponents::Count(2)).unwrap();
        let want = UnitBox::fit(pca.project(z.as_ref()).unwrap().as_ref()).unwrap();
        let want = want.apply(pca.project(z.as_ref()).unwrap().as_ref()).unwrap();
        let got = turned.transform(data.states()).unwrap();
        for i in 0..z.nrows() {
            for j in 0..2 {
                assert!((got[(i, j)] - want[(i, j)]).abs() < 1e-9, "{i} {j}");
            }
        }
        // And it survives its JSON.
        assert_eq!(StateMap::from_json(&turned.to_json()).unwrap().to_json(), turned.to_json());
        // Bad input: the wrong width, and points on a line.
        assert!(map.principal_axes(data.states()).is_err());
        let line = Mat::from_fn(10, 2, |i, _| i as f64);
        assert!(map.principal_axes(line.as_ref()).is_err());
    }

    #[test]
    fn non_finite_observations_are_errors_not_nan_states() {
        let data = rotation_data(120, 2);
        let map = StateMap::principal_components(&data, 2).unwrap();
        for bad in [f64::NAN, f64::INFINITY] {
            let mut x = vec![0.5; map.n_features()];
            x[1] = bad;
            let err = map.transform_one(&x).unwrap_err().to_string();
            assert!(err.contains("observations for the state map"), "{err}");
            let mut z = vec![0.0; 2];
            assert!(map.affine().apply(&x, &mut z).is_err());
        }
    }

    #[test]
    fn principal_components_is_the_unfitted_start() {
        let data = rotation_data(120, 3);
        let pca = StateMap::principal_components(&data, 2).unwrap();
        assert!(pca.trace().is_none());
        assert_eq!((pca.n_features(), pca.n_components()), (5, 2));
        // The same as [I 0] on the full whitening, to rounding.
        let w = Whitening::fit(data.states(), KeepComponents::All).unwrap();
        let k = w.n_components();
        let a = Mat::from_fn(2, k, |i, j| if i == j { 1.0 } else { 0.0 });
        let full = StateMap::from_projection(Some(w), a, data.states()).unwrap();
        assert!(full.trace().is_none());
        let (z, y) = (pca.transform(data.states()).unwrap(), full.transform(data.states()).unwrap());
        assert!((0..z.nrows()).all(|i| (0..2).all(|j| (z[(i, j)] - y[(i, j)]).abs() < 1e-12)));
        assert!(matches!(
            StateMap::principal_components(&data, 6),
            Err(CoreError::InvalidComponents { n_components: 6, n_features: 5 })
        ));
        assert!(StateMap::principal_components(&data, 0).is_err());
    }

    #[test]
    fn from_projection_checks_its_parts() {
        let data = rotation_data(60, 2);
        let raw = StateMap::from_projection(None, Mat::from_fn(1, 4, |_, j| j as f64), data.states()).unwrap();
        assert_eq!((raw.n_features(), raw.n_components()), (4, 1));
        let z = raw.transform(data.states()).unwrap();
        assert!((0..z.nrows()).all(|i| (0.0..=1.0).contains(&z[(i, 0)])));
        let shape = StateMap::from_projection(None, Mat::zeros(2, 3), data.states());
        assert!(matches!(shape, Err(CoreError::MatrixShape { cols: 4, found_cols: 3, .. })));
        let zero = StateMap::from_projection(None, Mat::zeros(2, 4), data.states());
        assert!(matches!(zero, Err(CoreError::DegenerateMatrix { .. })));
        let nan = StateMap::from_projection(None, Mat::from_fn(2, 4, |_, _| f64::NAN), data.states());
        assert!(matches!(nan, Err(CoreError::DegenerateMatrix { .. })));
        let w = Whitening::fit(data.states(), KeepComponents::Count(3)).unwrap();
        let wide = StateMap::from_projection(Some(w), Mat::from_fn(2, 4, |i, j| (i + j) as f64), data.states());
        assert!(matches!(wide, Err(CoreError::MatrixShape { cols: 3, found_cols: 4, .. })));
    }

    #[test]
    fn transform_transitions_maps_both_state_matrices() {
        let data = rotation_data(80, 2);
        let map = fit(&data, &FitParams::paper(2).max_evals(5)).unwrap();
        let mapped = map.transform_transitions(&data).unwrap();
        assert_eq!(mapped.states(), map.transform(data.states()).unwrap());
        assert_eq!(mapped.next_states(), map.transform(data.next_states()).unwrap());
        assert_eq!((mapped.actions(), mapped.rewards()), (data.actions(), data.rewards()));
        let narrow = rotation_data(80, 1);
        assert!(map.transform_transitions(&narrow).is_err());
    }

    /// `f` applied to the parsed JSON of `map`, written back.
    fn corrupt(map: &StateMap, f: impl FnOnce(&mut serde_json::Value)) -> String {
        let mut v: serde_json::Value = serde_json::from_str(&map.to_json()).unwrap();
        f(&mut v);
        v.to_string()
    }

    #[test]
    fn loading_checks_that_the_parts_agree() {
        let data = rotation_data(80, 2);
        let map = fit(&data, &FitParams::paper(2).max_evals(5)).unwrap();
        assert!(StateMap::from_json(&map.to_json()).is_ok());
        let pca = StateMap::principal_components(&data, 2).unwrap();
        assert!(StateMap::from_json(&pca.to_json()).unwrap().trace().is_none());
        let cases: Vec<(&str, String)> = vec![
            ("mean", corrupt(&map, |v| v["whitening"]["pca"]["mean"].as_array_mut().unwrap().push(1.0.into()))),
            (
                "variances",
                corrupt(&map, |v| v["whitening"]["pca"]["variances"].as_array_mut().unwrap().pop().map(drop).unwrap()),
            ),
            (
                "projection",
                corrupt(&map, |v| {
                    v["projection"]
                        .as_array_mut()
                        .unwrap()
                        .iter_mut()
                        .for_each(|r| r.as_array_mut().unwrap().push(1.0.into()))
                }),
            ),
            ("rows", corrupt(&map, |v| v["projection"].as_array_mut().unwrap().pop().map(drop).unwrap())),
            ("scaling", corrupt(&map, |v| v["scaling"]["min"].as_array_mut().unwrap().push(0.0.into()))),
            ("empty", corrupt(&map, |v| v["scaling"]["min"][0] = 1e9.into())),
            ("variance", corrupt(&map, |v| v["whitening"]["pca"]["variances"][0] = (-1.0).into())),
            ("nothing", corrupt(&map, |v| v["projection"] = serde_json::json!([]))),
        ];
        for (what, json) in cases {
            match StateMap::from_json(&json) {
                Err(CoreError::InvalidStateMap(msg)) => assert!(!msg.is_empty(), "{what}"),
                other => panic!("{what}: {other:?}"),
            }
        }
        // JSON of the wrong shape is a corrupted map too; text that is not JSON is a read error.
        assert!(matches!(StateMap::from_json("[1, 2]"), Err(CoreError::InvalidStateMap(_))));
        assert!(matches!(StateMap::from_json("{\"projection\": [[1"), Err(CoreError::Serde(_))));
    }

    #[test]
    fn the_affine_form_agrees_with_transform() {
        for whiten in [true, false] {
            let data = rotation_data(300, 3);
            let map = fit(
                &data,
                &FitParams::paper(2).whitening(if whiten { FitParams::DEFAULT_WHITENING } else { None }).max_evals(15),
            )
            .unwrap();
            let affine = map.affine();
            assert_eq!((affine.n_features(), affine.n_components()), (5, 2));
            let slow = map.transform(data.states()).unwrap();
            let mut z = [0.0; 2];
            for i in 0..data.len() {
                let x: Vec<f64> = (0..5).map(|j| data.states()[(i, j)]).collect();
                affine.apply(&x, &mut z).unwrap();
                assert!((z[0] - slow[(i, 0)]).abs() < 1e-12 && (z[1] - slow[(i, 1)]).abs() < 1e-12);
            }
            assert!(affine.apply(&[0.0; 4], &mut z).is_err());
            assert!(affine.apply(&[0.0; 5], &mut [0.0; 3]).is_err());
        }
    }

    #[test]
    fn json_round_trip() {
        let data = rotation_data(80, 2);
        let map = fit(&data, &FitParams::paper(2).max_evals(10).rows(Rows::GramSchmidt)).unwrap();
        let back = StateMap::from_json(&map.to_json()).unwrap();
        let (a, b) = (map.transform(data.states()).unwrap(), back.transform(data.states()).unwrap());
        assert!((0..a.nrows()).all(|i| (0..2).all(|j| a[(i, j)] == b[(i, j)])));
        let q = map.projection();
        let g = q * q.transpose();
        assert!((g[(0, 0)] - 1.0).abs() < 1e-12 && g[(0, 1)].abs() < 1e-12);
    }
}
