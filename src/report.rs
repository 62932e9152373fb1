//! Summaries that the reproductions print and write: means with 95% confidence intervals.

use serde::{Deserialize, Serialize};

/// Mean, 95% confidence interval of the mean (Student t), minimum and maximum of some values.
///
/// The t interval assumes the mean is roughly normal; for few values of a bounded quantity
/// (balancing steps in `[0, 3000]`, a reward in `[0, 50]`) it can reach outside what is
/// possible. [`Summary::bounded`] clips it to the known range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Number of values.
    pub n: usize,
    /// Their mean.
    pub mean: f64,
    /// 95% confidence interval of the mean (`[mean, mean]` for fewer than two values),
    /// clipped to [`bounds`](Self::bounds) when they are known.
    pub ci95: [f64; 2],
    /// Smallest value.
    pub min: f64,
    /// Largest value.
    pub max: f64,
    /// The range `[lo, hi]` every value is known to lie in, if given ([`Summary::bounded`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bounds: Option<[f64; 2]>,
}

/// Two-sided 97.5% quantile of Student's t with `df` degrees of freedom.
pub fn t_quantile_975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145, 2.131,
        2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => TABLE[df - 1],
        // Cornish-Fisher style expansion around the normal quantile: within 1e-3 above 30.
        _ => {
            let z = 1.959_964;
            let v = df as f64;
            z + (z * z * z + z) / (4.0 * v) + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * v * v)
        }
    }
}

impl Summary {
    /// Summarises `values`.
    ///
    /// ```
    /// let s = pp::report::Summary::of(&[1.0, 2.0, 3.0]);
    /// assert_eq!((s.mean, s.min, s.max), (2.0, 1.0, 3.0));
    /// assert!((s.ci95[1] - 4.484).abs() < 1e-3);
    /// ```
    pub fn of(values: &[f64]) -> Self {
        let n = values.len();
        if n == 0 {
            return Self { n, mean: f64::NAN, ci95: [f64::NAN; 2], min: f64::NAN, max: f64::NAN, bounds: None };
        }
        let mean = values.iter().sum::<f64>() / n as f64;
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let half = if n > 1 {
            let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1) as f64;
            t_quantile_975(n - 1) * (var / n as f64).sqrt()
        } else {
            0.0
        };
        Self { n, mean, ci95: [mean - half, mean + half], min, max, bounds: None }
    }

    /// Summarises `values` that are known to lie in `[lo, hi]`: as [`Summary::of`], with the
    /// confidence interval clipped to `[lo, hi]` (the t interval of few values of a bounded
    /// quantity can reach outside what is possible; the clipped interval is the t interval
    /// intersected with the possible range, not an interval built for bounded data).
    ///
    /// ```
    /// use pp::report::Summary;
    /// // Four runs' mean balancing steps, each in [0, 3000].
    /// let runs = [3000.0, 3000.0, 6.1, 1.0];
    /// let s = Summary::bounded(&runs, 0.0, 3000.0);
    /// assert_eq!(s.ci95[0], 0.0); // the plain t interval starts near -1251
    /// assert!(Summary::of(&runs).ci95[0] < -1000.0);
    /// assert_eq!(s.bounds, Some([0.0, 3000.0]));
    /// ```
    ///
    /// # Panics
    ///
    /// If `lo > hi`, either bound is NaN, or a value is NaN or lies outside `[lo, hi]` (the
    /// bounds the caller states are then wrong).
    #[track_caller]
    pub fn bounded(values: &[f64], lo: f64, hi: f64) -> Self {
        assert!(lo <= hi, "Summary::bounded needs lo <= hi, got [{lo}, {hi}]");
        if let Some(v) = values.iter().find(|v| !(lo..=hi).contains(*v)) {
            panic!("Summary::bounded: the value {v} lies outside the stated range [{lo}, {hi}]");
        }
        let mut s = Self::of(values);
        if s.n > 0 {
            s.ci95 = [s.ci95[0].clamp(lo, hi), s.ci95[1].clamp(lo, hi)];
        }
        s.bounds = Some([lo, hi]);
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn few_runs_of_a_bounded_quantity_stay_in_range() {
        // Mean balancing steps of four runs, capped at 3000: the t interval (df = 3) is about
        // [-1251, 4254], the clipped one [0, 3000].
        let runs = [3000.0, 3000.0, 6.1, 1.0];
        let plain = Summary::of(&runs);
        assert!(plain.ci95[0] < 0.0 && plain.ci95[1] > 3000.0, "{plain:?}");
        let s = Summary::bounded(&runs, 0.0, 3000.0);
        assert_eq!(s.ci95, [0.0, 3000.0]);
        assert_eq!((s.n, s.mean, s.min, s.max), (plain.n, plain.mean, plain.min, plain.max));
        assert_eq!(s.bounds, Some([0.0, 3000.0]));
    }

    #[test]
    fn an_interval_inside_the_range_is_unchanged() {
        let values = [10.0, 11.0, 12.0, 13.0, 14.0];
        let (plain, s) = (Summary::of(&values), Summary::bounded(&values, 0.0, 50.0));
        assert_eq!(s.ci95, plain.ci95);
        // Only one side clipped.
        let low = [0.0, 0.0, 0.0, 1.0];
        let s = Summary::bounded(&low, 0.0, 50.0);
        assert_eq!(s.ci95[0], 0.0);
        assert_eq!(s.ci95[1], Summary::of(&low).ci95[1]);
    }

    #[test]
    fn edge_cases() {
        let one = Summary::bounded(&[5.0], 0.0, 10.0);
        assert_eq!(one.ci95, [5.0, 5.0]);
        let none = Summary::bounded(&[], 0.0, 10.0);
        assert!(none.ci95[0].is_nan() && none.mean.is_nan());
        assert_eq!(none.bounds, Some([0.0, 10.0]));
        // A point range.
        assert_eq!(Summary::bounded(&[2.0, 2.0], 2.0, 2.0).ci95, [2.0, 2.0]);
    }

    #[test]
    fn the_bounds_round_trip_through_json_and_are_absent_when_unknown() {
        let s = Summary::bounded(&[1.0, 2.0, 40.0], 0.0, 50.0);
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<Summary>(&json).unwrap(), s);
        let plain = serde_json::to_string(&Summary::of(&[1.0, 2.0])).unwrap();
        assert!(!plain.contains("bounds"), "{plain}");
        let old: Summary = serde_json::from_str(r#"{"n":1,"mean":1.0,"ci95":[1.0,1.0],"min":1.0,"max":1.0}"#).unwrap();
        assert_eq!(old.bounds, None);
    }

    #[test]
    #[should_panic(expected = "outside the stated range")]
    fn a_value_outside_the_bounds_is_a_bug_of_the_caller() {
        let _ = Summary::bounded(&[1.0, 60.0], 0.0, 50.0);
    }

    #[test]
    #[should_panic(expected = "lo <= hi")]
    fn reversed_bounds_are_a_bug_of_the_caller() {
        let _ = Summary::bounded(&[1.0], 2.0, 1.0);
    }
}
