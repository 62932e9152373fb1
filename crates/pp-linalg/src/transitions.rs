//! A validated batch of transitions `(s, a, r, s', terminal)`.
use crate::error::{LinalgError, Result};
use faer::{Mat, MatRef};
use serde::{Deserialize, Serialize};

/// A batch of `n` transitions with `D`-dimensional states and `n_actions` discrete actions.
///
/// States and next states are `n x D` matrices (row `i` is sample `i`). Construction checks
/// that every part has `n` rows, that the state matrices have the same width, that every
/// value is finite and that every action id is below `n_actions`; deserialising runs the
/// same checks.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(try_from = "TransitionsParts")]
pub struct Transitions {
    #[serde(with = "crate::serde_mat")]
    states: Mat<f64>,
    actions: Vec<usize>,
    rewards: Vec<f64>,
    #[serde(with = "crate::serde_mat")]
    next_states: Mat<f64>,
    terminal: Vec<bool>,
    n_actions: usize,
}

/// A [`Transitions`] as stored, before its checks.
#[derive(Deserialize)]
struct TransitionsParts {
    #[serde(with = "crate::serde_mat")]
    states: Mat<f64>,
    actions: Vec<usize>,
    rewards: Vec<f64>,
    #[serde(with = "crate::serde_mat")]
    next_states: Mat<f64>,
    terminal: Vec<bool>,
    n_actions: usize,
}

impl TryFrom<TransitionsParts> for Transitions {
    type Error = LinalgError;
    fn try_from(p: TransitionsParts) -> Result<Self> {
        Self::new(p.states, p.actions, p.rewards, p.next_states, p.terminal, p.n_actions)
    }
}

/// Checks that every value of `m` is finite; the error names `what` and the first value
/// (row by row) that is not.
///
/// ```
/// use pp_linalg::{Mat, check_finite};
/// let mut m = Mat::<f64>::zeros(3, 2);
/// assert!(check_finite("states", m.as_ref()).is_ok());
/// m[(2, 1)] = f64::NAN;
/// assert!(check_finite("states", m.as_ref()).unwrap_err().to_string().contains("states"));
/// ```
pub fn check_finite(what: &'static str, m: MatRef<'_, f64>) -> Result<()> {
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            let value = m[(i, j)];
            if !value.is_finite() {
                return Err(LinalgError::NonFinite { what, row: i, col: j, value });
            }
        }
    }
    Ok(())
}

impl Transitions {
    /// Validates and wraps a batch.
    pub fn new(
        states: Mat<f64>,
        actions: Vec<usize>,
        rewards: Vec<f64>,
        next_states: Mat<f64>,
        terminal: Vec<bool>,
        n_actions: usize,
    ) -> Result<Self> {
        TransitionsView::new(states.as_ref(), &actions, &rewards, next_states.as_ref(), &terminal, n_actions)?;
        Ok(Self { states, actions, rewards, next_states, terminal, n_actions })
    }

    /// The batch as borrowed parts.
    pub fn view(&self) -> TransitionsView<'_> {
        TransitionsView {
            states: self.states.as_ref(),
            actions: &self.actions,
            rewards: &self.rewards,
            next_states: self.next_states.as_ref(),
            terminal: &self.terminal,
            n_actions: self.n_actions,
        }
    }

    /// Starts collecting transitions of width `dim` one at a time.
    pub fn builder(dim: usize, n_actions: usize) -> TransitionsBuilder {
        TransitionsBuilder { dim, n_actions, ..TransitionsBuilder::default() }
    }

    /// Number of samples `n`.
    pub fn len(&self) -> usize {
        self.states.nrows()
    }
    /// Always false: an empty batch cannot be constructed.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// State width `D`.
    pub fn n_features(&self) -> usize {
        self.states.ncols()
    }
    /// Number of discrete actions.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    /// The `n x D` states.
    pub fn states(&self) -> MatRef<'_, f64> {
        self.states.as_ref()
    }
    /// The `n x D` next states.
    pub fn next_states(&self) -> MatRef<'_, f64> {
        self.next_states.as_ref()
    }
    /// The action of each sample.
    pub fn actions(&self) -> &[usize] {
        &self.actions
    }
    /// The reward of each sample.
    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }
    /// Whether each sample ended its episode (the MDP terminated; no next-state value).
    pub fn terminal(&self) -> &[bool] {
        &self.terminal
    }

    /// The sample indices of each action, in increasing order (`partitions()[a]` for action `a`).
    /// No state is copied.
    pub fn partitions(&self) -> Vec<Vec<usize>> {
        let mut parts = vec![Vec::new(); self.n_actions];
        for (i, &a) in self.actions.iter().enumerate() {
            parts[a].push(i);
        }
        parts
    }

    /// The same transitions with both state matrices replaced by `f(states)` and
    /// `f(next_states)` (for example whitened or projected). The result is validated again.
    pub fn map_states<F>(&self, mut f: F) -> Result<Self>
    where
        F: FnMut(MatRef<'_, f64>) -> Mat<f64>,
    {
        Self::new(
            f(self.states()),
            self.actions.clone(),
            self.rewards.clone(),
            f(self.next_states()),
            self.terminal.clone(),
            self.n_actions,
        )
    }

    /// Like [`map_states`](Self::map_states) with a fallible map (for example
    /// `|m| state_map.transform(m)`): the first error is returned.
    pub fn try_map_states<F, E>(&self, f: F) -> std::result::Result<Self, E>
    where
        F: FnMut(MatRef<'_, f64>) -> std::result::Result<Mat<f64>, E>,
        E: From<LinalgError>,
    {
        self.view().try_map_states(f)
    }

    /// The samples at `indices`, in that order (for train/test splits and subsampling).
    pub fn select(&self, indices: &[usize]) -> Result<Self> {
        let pick = |m: MatRef<'_, f64>| Mat::from_fn(indices.len(), m.ncols(), |i, j| m[(indices[i], j)]);
        Self::new(
            pick(self.states()),
            indices.iter().map(|&i| self.actions[i]).collect(),
            indices.iter().map(|&i| self.rewards[i]).collect(),
            pick(self.next_states()),
            indices.iter().map(|&i| self.terminal[i]).collect(),
            self.n_actions,
        )
    }
}

/// A batch of transitions borrowed from elsewhere (a caller's arrays, in any layout): the
/// parts of a [`Transitions`] with the same checks, without copying the states. The fit reads
/// its data through one ([`Transitions::view`] for an owned batch), so a caller whose states
/// are row-major (numpy's arrays) hands them over without a copy:
///
/// ```
/// use pp_linalg::{MatRef, TransitionsView};
/// let rows = [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]; // 3 samples of width 2, row by row
/// let next = [1.0, 1.0, 2.0, 2.0, 3.0, 3.0];
/// let view = TransitionsView::new(
///     MatRef::from_row_major_slice(&rows, 3, 2),
///     &[0, 1, 0],
///     &[0.0; 3],
///     MatRef::from_row_major_slice(&next, 3, 2),
///     &[false; 3],
///     2,
/// )?;
/// assert_eq!((view.len(), view.states()[(1, 0)]), (3, 2.0));
/// assert!(TransitionsView::new(MatRef::from_row_major_slice(&rows, 3, 2), &[0, 5, 0], &[0.0; 3],
///     MatRef::from_row_major_slice(&next, 3, 2), &[false; 3], 2).is_err());
/// # Ok::<(), pp_linalg::LinalgError>(())
/// ```
#[derive(Debug, Clone, Copy)]
pub struct TransitionsView<'a> {
    states: MatRef<'a, f64>,
    actions: &'a [usize],
    rewards: &'a [f64],
    next_states: MatRef<'a, f64>,
    terminal: &'a [bool],
    n_actions: usize,
}

impl<'a> TransitionsView<'a> {
    /// Checks the parts as [`Transitions::new`] does.
    pub fn new(
        states: MatRef<'a, f64>,
        actions: &'a [usize],
        rewards: &'a [f64],
        next_states: MatRef<'a, f64>,
        terminal: &'a [bool],
        n_actions: usize,
    ) -> Result<Self> {
        let n = states.nrows();
        if n == 0 {
            return Err(LinalgError::Empty("states"));
        }
        if states.ncols() == 0 {
            return Err(LinalgError::Empty("state dimensions"));
        }
        for (what, found) in [
            ("next states", next_states.nrows()),
            ("actions", actions.len()),
            ("rewards", rewards.len()),
            ("terminal flags", terminal.len()),
        ] {
            if found != n {
                return Err(LinalgError::RowMismatch { what, expected: n, found });
            }
        }
        if next_states.ncols() != states.ncols() {
            return Err(LinalgError::ColumnMismatch {
                what: "next states",
                expected: states.ncols(),
                found: next_states.ncols(),
            });
        }
        check_finite("states", states.as_ref())?;
        check_finite("next states", next_states.as_ref())?;
        if let Some(row) = rewards.iter().position(|r| !r.is_finite()) {
            return Err(LinalgError::NonFinite { what: "rewards", row, col: 0, value: rewards[row] });
        }
        if let Some(row) = actions.iter().position(|&a| a >= n_actions) {
            return Err(LinalgError::ActionOutOfRange { row, action: actions[row], n_actions });
        }
        Ok(Self { states, actions, rewards, next_states, terminal, n_actions })
    }
    /// Number of transitions `n` (at least 1).
    pub fn len(&self) -> usize {
        self.states.nrows()
    }
    /// Always false: an empty batch cannot be constructed.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// State width `D`.
    pub fn n_features(&self) -> usize {
        self.states.ncols()
    }
    /// Number of discrete actions.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    /// The `n x D` states.
    pub fn states(&self) -> MatRef<'a, f64> {
        self.states
    }
    /// The `n x D` next states.
    pub fn next_states(&self) -> MatRef<'a, f64> {
        self.next_states
    }
    /// The action of each sample.
    pub fn actions(&self) -> &'a [usize] {
        self.actions
    }
    /// The reward of each sample.
    pub fn rewards(&self) -> &'a [f64] {
        self.rewards
    }
    /// Whether each sample ended its episode.
    pub fn terminal(&self) -> &'a [bool] {
        self.terminal
    }
    /// An owned batch with `f` applied to the states and to the next states (for example
    /// whitening); actions, rewards and flags are copied.
    pub fn try_map_states<F, E>(&self, mut f: F) -> std::result::Result<Transitions, E>
    where
        F: FnMut(MatRef<'_, f64>) -> std::result::Result<Mat<f64>, E>,
        E: From<LinalgError>,
    {
        let states = f(self.states)?;
        let next_states = f(self.next_states)?;
        Ok(Transitions::new(
            states,
            self.actions.to_vec(),
            self.rewards.to_vec(),
            next_states,
            self.terminal.to_vec(),
            self.n_actions,
        )?)
    }
    /// An owned copy.
    pub fn to_owned(&self) -> Transitions {
        Transitions {
            states: self.states.to_owned(),
            actions: self.actions.to_vec(),
            rewards: self.rewards.to_vec(),
            next_states: self.next_states.to_owned(),
            terminal: self.terminal.to_vec(),
            n_actions: self.n_actions,
        }
    }
}

/// Collects transitions one at a time; see [`Transitions::builder`].
#[derive(Debug, Clone, Default)]
pub struct TransitionsBuilder {
    dim: usize,
    n_actions: usize,
    states: Vec<f64>,
    next_states: Vec<f64>,
    actions: Vec<usize>,
    rewards: Vec<f64>,
    terminal: Vec<bool>,
}

impl TransitionsBuilder {
    /// Appends one transition. Widths are checked here, values when [`build`](Self::build) runs.
    pub fn push(
        &mut self,
        state: &[f64],
        action: usize,
        reward: f64,
        next_state: &[f64],
        terminal: bool,
    ) -> Result<()> {
        for (what, found) in [("state", state.len()), ("next state", next_state.len())] {
            if found != self.dim {
                return Err(LinalgError::ColumnMismatch { what, expected: self.dim, found });
            }
        }
        self.states.extend_from_slice(state);
        self.next_states.extend_from_slice(next_state);
        self.actions.push(action);
        self.rewards.push(reward);
        self.terminal.push(terminal);
        Ok(())
    }
    /// Number of transitions pushed so far.
    pub fn len(&self) -> usize {
        self.actions.len()
    }
    /// Whether nothing was pushed yet.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }
    /// Validates everything pushed and returns the batch.
    pub fn build(self) -> Result<Transitions> {
        let n = self.actions.len();
        Transitions::new(
            crate::from_row_major(n, self.dim, &self.states),
            self.actions,
            self.rewards,
            crate::from_row_major(n, self.dim, &self.next_states),
            self.terminal,
            self.n_actions,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> (Mat<f64>, Mat<f64>) {
        (Mat::from_fn(3, 2, |i, j| (i + j) as f64), Mat::from_fn(3, 2, |i, j| (i * j) as f64))
    }

    #[test]
    fn rejects_row_mismatch() {
        let (s, s2) = small();
        let err = Transitions::new(s, vec![0, 1], vec![0.0; 3], s2, vec![false; 3], 2).unwrap_err();
        assert!(matches!(err, LinalgError::RowMismatch { what: "actions", expected: 3, found: 2 }));
    }

    #[test]
    fn rejects_nan_and_bad_actions() {
        let (mut s, s2) = small();
        s[(1, 1)] = f64::NAN;
        let err = Transitions::new(s, vec![0; 3], vec![0.0; 3], s2.clone(), vec![false; 3], 1).unwrap_err();
        assert!(matches!(err, LinalgError::NonFinite { row: 1, col: 1, .. }));
        let (s, _) = small();
        let err = Transitions::new(s, vec![0, 3, 0], vec![0.0; 3], s2, vec![false; 3], 2).unwrap_err();
        assert!(err.to_string().contains("action 3 at row 1"));
    }

    #[test]
    fn builder_round_trip_and_partitions() {
        let mut b = Transitions::builder(2, 3);
        b.push(&[1.0, 2.0], 2, 0.5, &[3.0, 4.0], false).unwrap();
        b.push(&[5.0, 6.0], 0, 0.0, &[7.0, 8.0], true).unwrap();
        assert!(b.push(&[1.0], 0, 0.0, &[1.0, 2.0], false).is_err());
        let t = b.build().unwrap();
        assert_eq!(t.len(), 2);
        assert_eq!(t.states()[(1, 1)], 6.0);
        assert_eq!(t.next_states()[(0, 0)], 3.0);
        assert_eq!(t.partitions(), vec![vec![1], vec![], vec![0]]);
        assert_eq!(t.select(&[1]).unwrap().actions(), &[0]);
    }
}
