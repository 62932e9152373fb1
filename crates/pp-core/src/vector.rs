//! The few vector helpers the minimisers and the fit share.

/// `a . b`, summed in order.
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// The Euclidean norm of `x` (of a matrix's entries: its Frobenius norm).
pub(crate) fn norm(x: &[f64]) -> f64 {
    dot(x, x).sqrt()
}
