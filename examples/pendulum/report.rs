//! The summaries over runs: the printed table and `results.json`.
use crate::common::stats::mean;
use crate::experiment::{Method, RunResult, Settings};
use pp::report::Summary;
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// The smaller canonical correlation of each run, where the method ran.
fn smallest(results: &[RunResult], pick: impl Fn(&RunResult) -> Option<&Vec<f64>>) -> Option<Vec<f64>> {
    results.iter().map(|r| pick(r).map(|c| c.last().copied().unwrap_or(f64::NAN))).collect()
}

/// How often each value occurs, as `"value: count"`, most frequent first.
fn tally<'a>(values: impl Iterator<Item = &'a str>) -> String {
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    values.for_each(|v| *counts.entry(v).or_default() += 1);
    let mut counts: Vec<_> = counts.into_iter().collect();
    counts.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
    counts.iter().map(|(v, n)| format!("{v}: {n}")).collect::<Vec<_>>().join(", ")
}

/// One method's numbers over all runs.
pub struct MethodSummary {
    pub method: Method,
    pub run_means: Vec<f64>,
    pub summary: Summary,
    /// Runs in which every evaluation trial reached the cap.
    pub runs_all_balanced: usize,
    pub mean_centres: f64,
    pub mean_lspi_iterations: f64,
    pub lspi_stops: String,
    pub mean_lspi_seconds: f64,
    pub mean_eval_seconds: f64,
}

/// Everything the table, the JSON and Figure 2 need.
pub struct Report {
    pub methods: Vec<MethodSummary>,
    fit_seconds: Summary,
    fit_evaluations: Summary,
    fit_stops: String,
    /// The smaller canonical correlation of each run, for each map that ran.
    cc: Vec<(&'static str, Vec<f64>)>,
    ortho_fit: Option<(Summary, Summary, String, Summary)>,
    total_seconds: f64,
    threads: usize,
}

impl Report {
    /// `cap`: the evaluation trials' step limit (every run's mean steps lie in `[0, cap]`).
    pub fn new(results: &[RunResult], total_seconds: f64, threads: usize, cap: usize) -> Self {
        let methods = Method::ALL
            .iter()
            .filter(|m| results[0].methods.iter().any(|r| r.method == m.key()))
            .map(|&method| {
                let runs: Vec<_> = results
                    .iter()
                    .map(|r| {
                        r.methods.iter().find(|m| m.method == method.key()).expect("every run runs the same methods")
                    })
                    .collect();
                let run_means: Vec<f64> = runs.iter().map(|m| m.mean_steps).collect();
                MethodSummary {
                    method,
                    summary: Summary::bounded(&run_means, 0.0, cap as f64),
                    run_means,
                    runs_all_balanced: runs.iter().filter(|m| m.all_balanced()).count(),
                    mean_centres: mean(runs.iter().map(|m| m.centres as f64)),
                    mean_lspi_iterations: mean(runs.iter().map(|m| m.lspi_iterations as f64)),
                    lspi_stops: tally(runs.iter().map(|m| m.lspi_stop.as_str())),
                    mean_lspi_seconds: mean(runs.iter().map(|m| m.lspi_seconds)),
                    mean_eval_seconds: mean(runs.iter().map(|m| m.eval_seconds)),
                }
            })
            .collect();
        Self {
            methods,
            fit_seconds: Summary::of(&results.iter().map(|r| r.fit_seconds).collect::<Vec<_>>()),
            fit_evaluations: Summary::of(&results.iter().map(|r| r.fit_evaluations as f64).collect::<Vec<_>>()),
            fit_stops: tally(results.iter().map(|r| r.fit_stop.as_str())),
            cc: [
                ("pp", smallest(results, |r| Some(&r.pp_canonical_correlations))),
                ("pp_default", smallest(results, |r| Some(&r.default_fit.canonical_correlations))),
                (
                    "pp_orthonormal",
                    smallest(results, |r| r.orthonormal_fit.as_ref().map(|o| &o.canonical_correlations)),
                ),
                ("pca", smallest(results, |r| Some(&r.pca_canonical_correlations))),
                ("random_projection", smallest(results, |r| Some(&r.random_canonical_correlations))),
                ("linear", smallest(results, |r| r.linear_canonical_correlations.as_ref())),
                ("tica", smallest(results, |r| r.tica_canonical_correlations.as_ref())),
            ]
            .into_iter()
            .filter_map(|(name, cc)| cc.map(|cc| (name, cc)))
            .collect(),
            ortho_fit: results.iter().map(|r| r.orthonormal_fit.as_ref()).collect::<Option<Vec<_>>>().map(|o| {
                (
                    Summary::of(&o.iter().map(|f| f.seconds).collect::<Vec<_>>()),
                    Summary::of(&o.iter().map(|f| f.evaluations as f64).collect::<Vec<_>>()),
                    tally(o.iter().map(|f| f.stop.as_str())),
                    Summary::of(&o.iter().map(|f| f.width).collect::<Vec<_>>()),
                )
            }),
            total_seconds,
            threads,
        }
    }

    pub fn print(&self, results: &[RunResult]) {
        let runs = results.len();
        println!();
        println!(
            "{:<18} {:>7} {:>17} {:>7} {:>7} {:>9} {:>7} {:>7} {:>7} {:>7}",
            "method", "mean", "95% CI", "min run", "max run", "runs 3000", "centres", "LSPI it", "LSPI s", "eval s"
        );
        for m in &self.methods {
            let s = &m.summary;
            println!(
                "{:<18} {:>7.1} {:>17} {:>7.1} {:>7.1} {:>5}/{:<3} {:>7.1} {:>7.1} {:>7.3} {:>7.3}",
                m.method.key(),
                s.mean,
                format!("[{:.1}, {:.1}]", s.ci95[0], s.ci95[1]),
                s.min,
                s.max,
                m.runs_all_balanced,
                runs,
                m.mean_centres,
                m.mean_lspi_iterations,
                m.mean_lspi_seconds,
                m.mean_eval_seconds,
            );
        }
        println!("(runs 3000: runs in which all trials balanced for the full cap; LSPI s, eval s: seconds per run)");
        println!();
        for m in &self.methods {
            println!("LSPI stops, {}: {}", m.method.key(), m.lspi_stops);
        }
        let (f, e) = (&self.fit_seconds, &self.fit_evaluations);
        println!(
            "fit: {:.3} s per run (min {:.3}, max {:.3}), {:.1} evaluations (min {}, max {}); stops: {}",
            f.mean, f.min, f.max, e.mean, e.min, e.max, self.fit_stops
        );
        let d = Summary::of(&results.iter().map(|r| r.default_fit.seconds).collect::<Vec<_>>());
        let kept = results.iter().filter(|r| r.default_fit.kept_paper).count();
        println!(
            "default fit: {:.3} s per run (min {:.3}, max {:.3}), the paper's fit and the screen that judges it; the paper's answer kept in {kept}/{runs} runs (there pp_default is the pp row's run)",
            d.mean, d.min, d.max
        );
        if let Some((of, oe, stops, w)) = &self.ortho_fit {
            println!(
                "orthonormal fit: {:.3} s per run (min {:.3}, max {:.3}), {:.1} evaluations (min {}, max {}), width {:.1} (min {:.1}, max {:.1}); stops: {}",
                of.mean, of.min, of.max, oe.mean, oe.min, oe.max, w.mean, w.min, w.max, stops
            );
        }
        let (median, poor) = local_minima(results);
        let restarted =
            results.iter().filter(|r| r.fit_starts.len() > 1 && r.fit_final_value < r.fit_starts[0]).count();
        println!(
            "fit objective: median {median:.3}; poor local minima (over 10 x the median): {poor}/{runs} runs; a restart kept in {restarted}/{runs} runs"
        );
        for (name, cc) in &self.cc {
            let s = Summary::of(cc);
            println!(
                "smaller canonical correlation with (theta, theta'), {name}: mean {:.6}, lowest {:.6}, above 0.9995 in {}/{} runs",
                s.mean,
                s.min,
                cc.iter().filter(|&&c| c > 0.9995).count(),
                runs
            );
        }
        println!(
            "time: {:.1} s in all on {} threads; per run (one thread): collect {:.3} s, fits {:.3} s, LSPI {:.3} s, evaluation {:.3} s",
            self.total_seconds,
            self.threads,
            mean(results.iter().map(|r| r.collect_seconds)),
            // The default fit, and the paper's where the default did not keep its answer.
            mean(
                results
                    .iter()
                    .map(|r| r.default_fit.seconds + if r.default_fit.kept_paper { 0.0 } else { r.fit_seconds })
            ),
            self.methods.iter().map(|m| m.mean_lspi_seconds).sum::<f64>(),
            self.methods.iter().map(|m| m.mean_eval_seconds).sum::<f64>(),
        );
    }

    /// `{"runs", "seed", "methods": {key: {"mean_steps", "ci95", "run_means", "min_run",
    /// "max_run", ...}}, ...}`; the keys after `max_run` and after `methods` are extras.
    pub fn json(&self, results: &[RunResult], settings: &Settings) -> Value {
        let mut methods = serde_json::Map::new();
        for m in &self.methods {
            let s = &m.summary;
            let sigma = match m.method {
                Method::Pp
                | Method::PpDefault
                | Method::PpOrthonormal
                | Method::Pca
                | Method::RandomProjection
                | Method::Linear
                | Method::Tica => Some(settings.sigma),
                Method::PpPaperSigma => Some(settings.paper_sigma),
                Method::TrueState => Some(settings.true_state_sigma),
                // The graph's width is the data's (per run: `per_run[].pvf_sigma`).
                Method::PpPvf => None,
            };
            methods.insert(
                m.method.key().to_string(),
                json!({
                    "mean_steps": s.mean,
                    "ci95": s.ci95,
                    "run_means": m.run_means,
                    "min_run": s.min,
                    "max_run": s.max,
                    "runs_all_trials_balanced": m.runs_all_balanced,
                    "mean_centres": m.mean_centres,
                    "mean_lspi_iterations": m.mean_lspi_iterations,
                    "lspi_stops": m.lspi_stops,
                    "sigma": sigma,
                }),
            );
        }
        let cc: serde_json::Map<String, Value> = self
            .cc
            .iter()
            .map(|(name, cc)| {
                let s = Summary::of(cc);
                let above = cc.iter().filter(|&&c| c > 0.9995).count();
                (name.to_string(), json!({"mean": s.mean, "min": s.min, "above_0.9995": above}))
            })
            .collect();
        let orthonormal_fit = self.ortho_fit.as_ref().map(|(seconds, evaluations, stops, width)| {
            json!({
                "mean_seconds": seconds.mean,
                "mean_evaluations": evaluations.mean,
                "stops": stops,
                "mean_width": width.mean,
            })
        });
        json!({
            "runs": results.len(),
            "seed": settings.seed,
            "methods": methods,
            "settings": settings,
            "fit": {
                "mean_seconds": self.fit_seconds.mean,
                "mean_evaluations": self.fit_evaluations.mean,
                "stops": self.fit_stops,
                "median_final_value": local_minima(results).0,
                "poor_local_minima": local_minima(results).1,
            },
            "orthonormal_fit": orthonormal_fit,
            "smaller_canonical_correlation": cc,
            "timing": {
                "total_seconds": self.total_seconds,
                "threads": self.threads,
                "per_run_collect_seconds": mean(results.iter().map(|r| r.collect_seconds)),
                "per_run_fit_seconds": self.fit_seconds.mean,
                "per_run_lspi_seconds": self.methods.iter().map(|m| m.mean_lspi_seconds).sum::<f64>(),
                "per_run_eval_seconds": self.methods.iter().map(|m| m.mean_eval_seconds).sum::<f64>(),
            },
            "per_run": results,
        })
    }
}

/// The median final objective of the PP fits and the number of runs whose fit ended more than
/// ten times above it (a poor local minimum: about 5 against thousands on the pendulum).
fn local_minima(results: &[RunResult]) -> (f64, usize) {
    let mut values: Vec<f64> = results.iter().map(|r| r.fit_final_value).collect();
    values.sort_by(f64::total_cmp);
    let median = values[values.len() / 2];
    (median, values.iter().filter(|&&v| v > 10.0 * median).count())
}
