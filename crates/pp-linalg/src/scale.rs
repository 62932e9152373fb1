//! Unit-box scaling: each coordinate mapped to `[0, 1]` by the training points' min and max.
use crate::error::{LinalgError, Result};
use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

/// Per-coordinate affine map `x -> (x - min) / (max - min)` fitted on training points.
///
/// A coordinate that is constant on the training points maps to `0.5` (there is no scale to
/// fit; dividing by zero would give NaN). New points outside the training range map outside
/// `[0, 1]`; they are not clipped.
///
/// Deserialising checks what [`fit`](Self::fit) guarantees: as many minima as maxima, every
/// bound finite, and no minimum above its maximum ([`LinalgError::ShapeMismatch`],
/// [`LinalgError::InvalidValue`], [`LinalgError::EmptyRange`]).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(try_from = "UnitBoxParts")]
pub struct UnitBox {
    min: Vec<f64>,
    max: Vec<f64>,
}

/// A [`UnitBox`] as stored, before its checks.
#[derive(Deserialize)]
struct UnitBoxParts {
    min: Vec<f64>,
    max: Vec<f64>,
}

impl TryFrom<UnitBoxParts> for UnitBox {
    type Error = LinalgError;
    fn try_from(parts: UnitBoxParts) -> Result<Self> {
        let UnitBoxParts { min, max } = parts;
        if max.len() != min.len() {
            return Err(LinalgError::ShapeMismatch {
                what: "unit-box maxima",
                found: max.len(),
                expected: min.len(),
                rule: "one per minimum",
            });
        }
        for (what, bounds) in [("unit-box minima", &min), ("unit-box maxima", &max)] {
            if let Some(j) = bounds.iter().position(|v| !v.is_finite()) {
                return Err(LinalgError::InvalidValue {
                    what,
                    at: format!("[{j}]"),
                    value: bounds[j],
                    expected: "finite",
                });
            }
        }
        if let Some(j) = (0..min.len()).find(|&j| min[j] > max[j]) {
            return Err(LinalgError::EmptyRange { coordinate: j, min: min[j], max: max[j] });
        }
        Ok(Self { min, max })
    }
}

impl UnitBox {
    /// Fits on the rows of `x`.
    pub fn fit(x: MatRef<'_, f64>) -> Result<Self> {
        if x.nrows() == 0 || x.ncols() == 0 {
            return Err(LinalgError::Empty("unit-box input"));
        }
        let mut min = vec![f64::INFINITY; x.ncols()];
        let mut max = vec![f64::NEG_INFINITY; x.ncols()];
        for j in 0..x.ncols() {
            for i in 0..x.nrows() {
                let v = x[(i, j)];
                if !v.is_finite() {
                    return Err(LinalgError::NonFinite { what: "unit-box input", row: i, col: j, value: v });
                }
                min[j] = min[j].min(v);
                max[j] = max[j].max(v);
            }
        }
        Ok(Self { min, max })
    }
    /// The identity map on `dim` coordinates already in `[0, 1]`.
    pub fn identity(dim: usize) -> Self {
        Self { min: vec![0.0; dim], max: vec![1.0; dim] }
    }
    /// Width of the points it maps.
    pub fn n_components(&self) -> usize {
        self.min.len()
    }
    /// Per-coordinate minimum and maximum of the training points.
    pub fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.min, &self.max)
    }
    /// Maps one point in place.
    pub fn apply_row(&self, x: &mut [f64]) {
        for (j, v) in x.iter_mut().enumerate() {
            let w = self.max[j] - self.min[j];
            *v = if w > 0.0 { (*v - self.min[j]) / w } else { 0.5 };
        }
    }
    /// Maps the rows of `x`.
    pub fn apply(&self, x: MatRef<'_, f64>) -> Result<Mat<f64>> {
        if x.ncols() != self.n_components() {
            return Err(LinalgError::ColumnMismatch {
                what: "points to scale",
                expected: self.n_components(),
                found: x.ncols(),
            });
        }
        let mut out = x.to_owned();
        let mut row = vec![0.0; self.n_components()];
        for i in 0..x.nrows() {
            for (j, r) in row.iter_mut().enumerate() {
                *r = x[(i, j)];
            }
            self.apply_row(&mut row);
            for (j, r) in row.iter().enumerate() {
                out[(i, j)] = *r;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_training_range_to_unit_box() {
        let x = Mat::from_fn(5, 2, |i, j| if j == 0 { i as f64 * 2.0 - 3.0 } else { 7.0 });
        let b = UnitBox::fit(x.as_ref()).unwrap();
        let y = b.apply(x.as_ref()).unwrap();
        assert_eq!(y[(0, 0)], 0.0);
        assert_eq!(y[(4, 0)], 1.0);
        assert_eq!(y[(2, 1)], 0.5);
        assert!(b.apply(Mat::<f64>::zeros(1, 3).as_ref()).is_err());
    }

    #[test]
    fn fitted_and_identity_boxes_pass_their_own_checks() {
        let x = Mat::from_fn(5, 2, |i, j| if j == 0 { i as f64 * 2.0 - 3.0 } else { 7.0 });
        for b in [UnitBox::fit(x.as_ref()).unwrap(), UnitBox::identity(3), UnitBox::identity(0)] {
            let parts = UnitBoxParts { min: b.min.clone(), max: b.max.clone() };
            assert_eq!(UnitBox::try_from(parts).unwrap(), b);
        }
    }
}
