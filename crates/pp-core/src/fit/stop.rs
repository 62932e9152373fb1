//! The direction stopping rule that the fit runs on top of both minimisers
//! ([`minimize`](crate::minimize) and [`minimize_stiefel`](crate::minimize::stiefel::minimize_stiefel)): stop once
//! the direction of `A` (or the row space of `Q`) has moved by less than a tolerance over three
//! accepted line searches in a row ([`FitParams::direction_tol`](crate::FitParams::direction_tol);
//! docs/algorithm.md, "Stopping the fit"). It sees only what the minimisers' observers see, so
//! it depends on them and on nothing of the fit.
use crate::Control;
use crate::vector::norm;

/// Line searches in a row that must each move the direction by less than the tolerance.
const CALM_LINE_SEARCHES: usize = 3;

/// The rule's state over one minimisation.
pub(crate) struct DirectionRule {
    tol: Option<f64>,
    previous: Option<Vec<f64>>,
    calm: usize,
    settled: bool,
}

impl DirectionRule {
    /// The rule with tolerance `tol`; `None` never stops.
    pub(crate) fn new(tol: Option<f64>) -> Self {
        Self { tol, previous: None, calm: 0, settled: false }
    }

    /// After a line search: `direction` gives the current direction, `change` how far it
    /// moved from the previous one (neither is called when the rule is off).
    pub(crate) fn observe(
        &mut self,
        direction: impl FnOnce() -> Vec<f64>,
        change: impl FnOnce(&[f64], &[f64]) -> f64,
    ) -> Control {
        let Some(tol) = self.tol else { return Control::Continue };
        let dir = direction();
        if let Some(prev) = &self.previous {
            self.calm = if change(prev, &dir) < tol { self.calm + 1 } else { 0 };
        }
        self.previous = Some(dir);
        if self.calm >= CALM_LINE_SEARCHES {
            self.settled = true;
            Control::Stop
        } else {
            Control::Continue
        }
    }

    /// Whether the rule stopped the minimisation, and at which tolerance.
    pub(crate) fn settled(&self) -> Option<f64> {
        self.settled.then(|| self.tol.unwrap_or(0.0))
    }
}

/// The direction `x / ||x||` of a plain fit's `A` (row-major).
pub(crate) fn direction(x: &[f64]) -> Vec<f64> {
    let norm = norm(x);
    x.iter().map(|v| v / norm).collect()
}

/// How far a direction moved: the Euclidean (Frobenius) distance between two unit vectors.
pub(crate) fn direction_change(previous: &[f64], current: &[f64]) -> f64 {
    current.iter().zip(previous).map(|(a, b)| (a - b) * (a - b)).sum::<f64>().sqrt()
}

/// How far the row space moved between two orthonormal `d x k` row sets, on the scale of the
/// plain fit's direction rule: `sqrt((d - ||Q1 Q2^T||_F^2) / d)`, which is
/// `||sin(principal angles)|| / sqrt(d)`, about `||dQ||_F / ||Q||_F` for small moves that do
/// not just rotate the rows within their span (those leave the objective unchanged).
pub(crate) fn row_space_change(q1: &[f64], q2: &[f64], d: usize, k: usize) -> f64 {
    let mut overlap = 0.0;
    for i in 0..d {
        for j in 0..d {
            let c: f64 = (0..k).map(|c| q1[i * k + c] * q2[j * k + c]).sum();
            overlap += c * c;
        }
    }
    ((d as f64 - overlap).max(0.0) / d as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_row_space_change_ignores_rotations_within_the_span() {
        let (c, s) = (0.6f64, 0.8f64);
        let q1 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let rotated = [c, s, 0.0, -s, c, 0.0];
        assert!(row_space_change(&q1, &rotated, 2, 3) < 1e-12);
        // A tilt by angle t out of the span: sqrt(sin^2 t / 2).
        let t = 0.01f64;
        let tilted = [t.cos(), 0.0, t.sin(), 0.0, 1.0, 0.0];
        assert!((row_space_change(&q1, &tilted, 2, 3) - (t.sin().powi(2) / 2.0).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn the_rule_stops_after_three_calm_line_searches() {
        let mut rule = DirectionRule::new(Some(0.1));
        let steps = [[1.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]];
        let verdicts: Vec<Control> = steps.iter().map(|x| rule.observe(|| direction(x), direction_change)).collect();
        assert_eq!(
            verdicts,
            [Control::Continue, Control::Continue, Control::Continue, Control::Continue, Control::Stop]
        );
        assert_eq!(rule.settled(), Some(0.1));
        let mut off = DirectionRule::new(None);
        assert!(steps.iter().all(|x| off.observe(|| direction(x), direction_change) == Control::Continue));
        assert_eq!(off.settled(), None);
    }
}
