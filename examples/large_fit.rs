//! The paper's fit on a million noisy-mixed pendulum transitions (D = 8 to d = 2), timed, with
//! its peak memory and how well it recovers the true state, beside a fit on the first 5000.
//!
//! `cargo run --release --example large_fit` (`--n` for another size). The fit is
//! `FitParams::paper(2)`: whitening, `A = [I 0]`, the automatic kernel, and (above 10,000
//! samples) a seeded 5000-sample warm start refined by at most 5 evaluations on all the data.
//! Peak memory is the process's high-water mark (`VmHWM`), data included.
use clap::Parser;
use pp::core::{Control, FitParams, fit_view};
use pp::envs::{NoisyMixed, Pendulum, collect_episodes, uniform_random};
use std::time::Instant;

mod common;

#[derive(Parser)]
struct Args {
    /// Transitions to fit on.
    #[arg(long, default_value_t = 1_000_000)]
    n: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// The smaller canonical correlation between the mapped states and the true ones.
fn recovery(map: &pp::core::StateMap, data: &pp::linalg::Transitions, truth: &pp::linalg::Transitions) -> f64 {
    let z = map.transform(data.states()).expect("same width");
    let c = common::stats::canonical_correlations(z.as_ref(), truth.states());
    c.iter().copied().fold(1.0, f64::min)
}

fn peak_memory_gib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / (1024.0 * 1024.0))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args = Args::parse();
    // About 9 samples per 100-step random trial; the true states are the same trials on the
    // plain pendulum (same seed: same actions and force noise).
    let trials = args.n / 8 + 1000;
    let started = Instant::now();
    let all = collect_episodes(&mut NoisyMixed::pendulum(args.seed), trials, 100, args.seed, uniform_random(3)?)?;
    let all_truth = collect_episodes(&mut Pendulum::new(), trials, 100, args.seed, uniform_random(3)?)?;
    let first: Vec<usize> = (0..args.n.min(all.len())).collect();
    let (data, truth) = (all.select(&first)?, all_truth.select(&first)?);
    drop((all, all_truth));
    eprintln!("collected {} transitions in {:.1} s", data.len(), started.elapsed().as_secs_f64());

    let small: Vec<usize> = (0..5000.min(data.len())).collect();
    let (small_data, small_truth) = (data.select(&small)?, truth.select(&small)?);
    let small_map = pp::core::fit(&small_data, &FitParams::paper(2))?;
    let small_cc = recovery(&small_map, &small_data, &small_truth);
    eprintln!(
        "fit on 5000: {:.2} s, smaller canonical correlation {small_cc:.5}",
        small_map.trace().ok_or("a fitted map has a trace")?.seconds
    );

    let before = peak_memory_gib();
    let started = Instant::now();
    let map = fit_view(data.view(), &FitParams::paper(2), &mut |p| {
        eprint!("\revaluation {:>3}/{}  objective {:.4}   ", p.evaluations, p.max_evals, p.value);
        Control::Continue
    })?;
    let seconds = started.elapsed().as_secs_f64();
    eprintln!();
    let trace = map.trace().ok_or("a fitted map has a trace")?;
    let cc = recovery(&map, &data, &truth);
    println!("n = {}: fit {seconds:.1} s, {} evaluations, stop: {}", data.len(), trace.evaluations, trace.stop);
    if let Some(w) = &trace.warm_start {
        println!("  warm start on {} samples: {} evaluations, stop: {}", w.samples, w.evaluations, w.stop);
    }
    let all_pairs: f64 = data.partitions().iter().map(|p| (p.len() * p.len().saturating_sub(1)) as f64).sum();
    println!(
        "  last evaluation: {} of {} partitions with a grid (fast kernel), {} truncated; {} pairs in the sums ({:.4}% of all)",
        trace.fast_partitions,
        data.partitions().iter().filter(|p| !p.is_empty()).count(),
        trace.truncated_partitions,
        trace.pairs,
        100.0 * trace.pairs as f64 / all_pairs
    );
    println!("smaller canonical correlation with (theta, theta'): {cc:.5} (fit on the first 5000: {small_cc:.5})");
    if let (Some(b), Some(a)) = (before, peak_memory_gib()) {
        println!("peak memory: {a:.2} GiB (data and collection: {b:.2} GiB)");
    }
    Ok(())
}
