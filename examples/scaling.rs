//! Seconds per objective + gradient evaluation against the number of transitions, for each
//! kernel, on noisy-mixed pendulum data (D = 8, d = 2, three actions).
//!
//! The projection is the one a fit on 5000 samples finds, scaled by `sqrt(n / 5000)` so that
//! each point keeps about as many effective neighbours at every `n` (what `pp_core::fit`'s
//! warm start does). The exact kernel is skipped above `--exact-max` points (it is quadratic).
//!
//! `cargo run --release --example scaling -- --out docs` writes `scaling.md` and
//! `scaling.svg` there.
use clap::Parser;
use plotters::prelude::*;
use pp::core::{FitParams, Method, PpObjective, fit};
use pp::envs::{NoisyMixed, collect_episodes, uniform_random};
use pp::linalg::{Mat, Whitening};
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Largest n.
    #[arg(long, default_value_t = 1_000_000)]
    max_n: usize,
    /// Largest n for the exact kernel.
    #[arg(long, default_value_t = 60_000)]
    exact_max: usize,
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

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    let mut env = NoisyMixed::pendulum(args.seed);
    // About 9 samples per 100-step random trial.
    let data = collect_episodes(&mut env, args.max_n / 8 + 1000, 100, args.seed, uniform_random(3)?)?;
    let whitening = Whitening::fit(data.states(), None)?;
    let white = data.map_states(|m| whitening.apply(m).expect("same width"))?;
    let first = |n: usize| white.select(&(0..n.min(white.len())).collect::<Vec<_>>());
    let a5k = fit(&first(5000)?, &FitParams::new(2).whiten(false))?.projection().to_owned();
    let sizes: Vec<usize> = [1_000, 3_000, 10_000, 30_000, 60_000, 100_000, 300_000, 1_000_000]
        .into_iter()
        .filter(|&n| n <= args.max_n)
        .collect();
    let methods =
        [("exact", Method::Exact, 1.0), ("truncated", Method::Truncated, 0.999), ("auto", Method::Auto, 0.999)];
    let mut rows = Vec::new();
    for &n in &sizes {
        let batch = first(n)?;
        let grow = (n as f64 / 5000.0).sqrt();
        let a = Mat::from_fn(2, 8, |i, j| a5k[(i, j)] * grow);
        let mut row = vec![f64::NAN; methods.len()];
        for (k, (name, method, mass)) in methods.iter().enumerate() {
            if *method == Method::Exact && n > args.exact_max {
                continue;
            }
            let obj = PpObjective::new(&batch, *mass)?.with_method(*method);
            let repeats = if n <= 10_000 { 5 } else { 1 };
            let t = Instant::now();
            for _ in 0..repeats {
                std::hint::black_box(obj.evaluate(a.as_ref())?);
            }
            row[k] = t.elapsed().as_secs_f64() / repeats as f64;
            eprintln!("n = {n:>8} {name:>9}: {:.4} s", row[k]);
        }
        rows.push((n, row));
    }
    std::fs::create_dir_all(&args.out)?;
    let mut md = format!("Measured {} on {}.\n\n", today(), machine());
    md += "| n | exact (s) | truncated (s) | auto (s) |\n|---:|---:|---:|---:|\n";
    for (n, row) in &rows {
        let cell = |v: f64| if v.is_nan() { "-".to_string() } else { format!("{v:.4}") };
        md += &format!("| {n} | {} | {} | {} |\n", cell(row[0]), cell(row[1]), cell(row[2]));
    }
    std::fs::write(args.out.join("scaling.md"), &md)?;
    print!("{md}");
    let svg = args.out.join("scaling.svg");
    let root = SVGBackend::new(&svg, (640, 420)).into_drawing_area();
    root.fill(&WHITE)?;
    let (lo, hi) = rows
        .iter()
        .flat_map(|(_, r)| r.iter().copied().filter(|v| v.is_finite()))
        .fold((1e9f64, 0f64), |(a, b), v| (a.min(v), b.max(v)));
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("objective + gradient, noisy pendulum (D = 8, d = 2), {}", today()), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(
            (sizes[0] as f64..*sizes.last().unwrap_or(&1000) as f64).log_scale(),
            (lo / 2.0..hi * 2.0).log_scale(),
        )?;
    chart.configure_mesh().x_desc("n (transitions)").y_desc("seconds per evaluation").draw()?;
    for (k, (name, _, _)) in methods.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let pts: Vec<(f64, f64)> =
            rows.iter().filter(|(_, r)| r[k].is_finite()).map(|(n, r)| (*n as f64, r[k])).collect();
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))?
            .label(*name)
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 16, y)], colour));
        chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 3, colour.filled())))?;
    }
    chart.configure_series_labels().background_style(WHITE.mix(0.8)).border_style(BLACK).draw()?;
    root.present()?;
    eprintln!("wrote {} and {}", args.out.join("scaling.md").display(), svg.display());
    Ok(())
}
