//! Seconds per objective + gradient evaluation against the number of transitions, for each
//! kernel, on noisy-mixed pendulum data (D = 8, d = 2, three actions).
//!
//! The projection is the one a fit on 5000 samples finds, scaled by `sqrt(n / 5000)` so that
//! each point keeps about as many effective neighbours at every `n` (what `pp_core::fit`'s
//! warm start does). The exact kernel is timed up to `--exact-max` points (it is quadratic);
//! the fast kernel's gradient is compared with the exact one up to `--error-max` points (the
//! relative error of `df/dA` in the Frobenius norm).
//!
//! `cargo run --release --example scaling -- --out docs` writes `scaling.md` and
//! `scaling.svg` there.
use clap::Parser;
use plotters::prelude::*;
use pp::core::{FitParams, Method, ObjectiveParams, PpObjective, fit};
use pp::envs::{NoisyMixed, collect_episodes, uniform_random};
use pp::linalg::{KeepComponents, Mat, Transitions, Whitening};
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Largest n.
    #[arg(long, default_value_t = 1_000_000)]
    max_n: usize,
    /// Largest n for the exact kernel.
    #[arg(long, default_value_t = 60_000)]
    exact_max: usize,
    /// Largest n at which the fast kernel's gradient error is measured against the exact one.
    #[arg(long, default_value_t = 300_000)]
    error_max: usize,
    /// Where the table and the figure go.
    #[arg(long, default_value = "results/scaling")]
    out: std::path::PathBuf,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// The CPU model (from `/proc/cpuinfo` where there is one) and the threads available.
fn machine() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    format!("{model}, {threads} threads")
}

/// Today's date (UTC) as `YYYY-MM-DD`, from the system clock (civil-from-days).
fn today() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    let z = (secs / 86_400) as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

/// One size's measurements.
struct Row {
    /// Seconds per evaluation, per method (NaN: not run).
    seconds: Vec<f64>,
    /// `|df/dA_fast - df/dA_exact| / |df/dA_exact|` (NaN: not measured).
    fast_error: f64,
    /// The kernels the automatic choice used.
    auto: String,
}

/// The kernels an evaluation used, in words.
fn kernels(e: &pp::core::Evaluation) -> String {
    match (e.fast_partitions, e.truncated_partitions) {
        (0, 0) => "exact".to_string(),
        (f, 0) => format!("fast x{f}"),
        (0, t) => format!("truncated x{t}"),
        (f, t) => format!("fast x{f}, truncated x{t}"),
    }
}

/// Times every method at every size with the projection `a(n)`.
fn sweep(
    args: &Args,
    sizes: &[usize],
    first: &dyn Fn(usize) -> Result<Transitions, pp::linalg::LinalgError>,
    a: impl Fn(usize) -> Mat<f64>,
    quadratic: bool,
) -> Result<Vec<(usize, Row)>, Box<dyn std::error::Error>> {
    let methods = [
        ("exact", Method::Exact, 1.0),
        ("truncated", Method::Truncated, 0.999),
        ("fast", Method::Fast, 0.999),
        ("auto", Method::Auto, 0.999),
    ];
    let mut rows = Vec::new();
    for &n in sizes {
        let batch = first(n)?;
        let a = a(n);
        let mut row = Row { seconds: vec![f64::NAN; methods.len()], fast_error: f64::NAN, auto: String::new() };
        let mut exact = None;
        let mut fast = None;
        for (k, (name, method, mass)) in methods.iter().enumerate() {
            // Where every pair is a neighbour the truncated kernel keeps them all, as the exact one does.
            let all_pairs = *method == Method::Exact || quadratic && *method == Method::Truncated;
            if all_pairs && n > args.exact_max {
                continue;
            }
            let obj = PpObjective::new(&batch, &ObjectiveParams::default().mass(*mass).method(*method))?;
            let repeats = if n <= 10_000 { 5 } else { 1 };
            let t = Instant::now();
            let mut e = None;
            for _ in 0..repeats {
                e = Some(std::hint::black_box(obj.evaluate(a.as_ref())?));
            }
            row.seconds[k] = t.elapsed().as_secs_f64() / repeats as f64;
            eprintln!("n = {n:>8} {name:>9}: {:.4} s", row.seconds[k]);
            match *method {
                Method::Exact => exact = e,
                Method::Fast => fast = e,
                Method::Auto => row.auto = e.map(|e| kernels(&e)).unwrap_or_default(),
                Method::Truncated => {}
            }
        }
        if exact.is_none() && n <= args.error_max {
            exact = Some(
                PpObjective::new(&batch, &ObjectiveParams::default().mass(1.0).method(Method::Exact))?
                    .evaluate(a.as_ref())?,
            );
        }
        if let (Some(e), Some(f)) = (&exact, &fast) {
            row.fast_error = (&f.gradient - &e.gradient).norm_l2() / e.gradient.norm_l2();
            eprintln!("n = {n:>8} fast gradient error {:.2e} ({})", row.fast_error, kernels(f));
        }
        rows.push((n, row));
    }
    Ok(rows)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let mut env = NoisyMixed::pendulum(args.seed);
    // About 9 samples per 100-step random trial.
    let data = collect_episodes(&mut env, args.max_n / 8 + 1000, 100, args.seed, uniform_random(3)?)?;
    let whitening = Whitening::fit(data.states(), KeepComponents::All)?;
    let white = data.try_map_states(|m| whitening.apply(m))?;
    let first = |n: usize| white.select(&(0..n.min(white.len())).collect::<Vec<_>>());
    let a5k = fit(&first(5000)?, &FitParams::paper(2).whitening(None))?.projection().to_owned();
    let sizes: Vec<usize> = [1_000, 3_000, 10_000, 30_000, 60_000, 100_000, 300_000, 1_000_000]
        .into_iter()
        .filter(|&n| n <= args.max_n)
        .collect();
    let fitted = sweep(
        &args,
        &sizes,
        &first,
        |n| {
            let grow = (n as f64 / 5000.0).sqrt();
            Mat::from_fn(2, 8, |i, j| a5k[(i, j)] * grow)
        },
        false,
    )?;
    // The start of every fit: [I 0] on whitened data, where every point is every other's
    // neighbour and only the fast kernel is sub-quadratic.
    let start = sweep(&args, &sizes, &first, |_| Mat::from_fn(2, 8, |i, j| if i == j { 1.0 } else { 0.0 }), true)?;
    std::fs::create_dir_all(&args.out)?;
    let mut md = format!("Measured {} on {}.\n\n", today(), machine());
    let cases = [
        ("fitted", "A from a fit on 5000 samples, scaled by sqrt(n / 5000)", &fitted),
        ("start", "A = [I 0] (the start of a fit; every point a neighbour of every other)", &start),
    ];
    for (name, what, rows) in cases {
        md += &format!("**{name}**: {what}.\n\n");
        md += "| n | exact (s) | truncated (s) | fast (s) | auto (s) | auto chose | fast: gradient error |\n";
        md += "|---:|---:|---:|---:|---:|:---|---:|\n";
        for (n, row) in rows.iter() {
            let cell = |v: f64| if v.is_nan() { "-".to_string() } else { format!("{v:.4}") };
            let err = if row.fast_error.is_nan() { "-".to_string() } else { format!("{:.1e}", row.fast_error) };
            let s = &row.seconds;
            md += &format!(
                "| {n} | {} | {} | {} | {} | {} | {err} |\n",
                cell(s[0]),
                cell(s[1]),
                cell(s[2]),
                cell(s[3]),
                row.auto
            );
        }
        md += "\n";
    }
    std::fs::write(args.out.join("scaling.md"), &md)?;
    print!("{md}");
    let svg = args.out.join("scaling.svg");
    let root = SVGBackend::new(&svg, (1000, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let (lo, hi) = cases
        .iter()
        .flat_map(|(_, _, rows)| rows.iter())
        .flat_map(|(_, r)| r.seconds.iter().copied().filter(|v| v.is_finite()))
        .fold((1e9f64, 0f64), |(a, b), v| (a.min(v), b.max(v)));
    let names = ["exact", "truncated", "fast", "auto"];
    for (panel, (name, _, rows)) in root.split_evenly((1, 2)).iter().zip(cases) {
        let mut chart = ChartBuilder::on(panel)
            .caption(format!("{name}: noisy pendulum (D = 8, d = 2), {}", today()), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(60)
            .build_cartesian_2d(
                (sizes[0] as f64..*sizes.last().unwrap_or(&1000) as f64).log_scale(),
                (lo / 2.0..hi * 2.0).log_scale(),
            )?;
        chart.configure_mesh().x_desc("n (transitions)").y_desc("seconds per evaluation").draw()?;
        for (k, method) in names.iter().enumerate() {
            let colour = Palette99::pick(k).to_rgba();
            let pts: Vec<(f64, f64)> =
                rows.iter().filter(|(_, r)| r.seconds[k].is_finite()).map(|(n, r)| (*n as f64, r.seconds[k])).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
                .label(*method)
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour));
            chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, colour.filled())))?;
        }
        chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    }
    root.present()?;
    eprintln!("wrote {} and {}", args.out.join("scaling.md").display(), svg.display());
    Ok(())
}
