//! `lgrhp bench ground-truth`: what the data generator's n = 4 cycles cost.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, Subcommand};
use lgrhp_rhp::bench::{run_ground_truth, BenchCycle, BenchSummary, BenchTerrain};
use lgrhp_rhp::eval::write_json;
use lgrhp_rhp::WarmStart;
use lgrhp_terrain::suite::{Manifest, Split};

/// Benchmarks: ground-truth.
#[derive(Args)]
pub struct BenchArgs {
    #[command(subcommand)]
    command: Option<BenchCmd>,
}

#[derive(Subcommand)]
enum BenchCmd {
    GroundTruth(GroundTruthArgs),
}

/// What the data generator's n = 4 cycles cost.
///
/// Rolls out the ground-truth planner with `lgrhp dataset generate`'s exact configuration (long
/// horizon, warm start from two cycles back, cold fallback, the `data` preset with the
/// nonmonotone line search of the ground truth) on the first N training terrains of terrains/cs1
/// and terrains/cs2, one after the other on one thread, and prints what the cycles cost:
/// cycles/s, median / p90 / max cycle time, SQP and interior-point iterations, the near-optimal
/// share, cold fallbacks and plans failing the checker.
///
/// Exit status: 0 when every cycle produced a plan that passes the checker, 1 otherwise, 2 for
/// bad input.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
struct GroundTruthArgs {
    /// CS1 (moderate) training terrains.
    #[arg(long, value_name = "N", default_value_t = 4, value_parser = terrain_count)]
    cs1: usize,
    /// CS2 (large-slope) training terrains.
    #[arg(long, value_name = "N", default_value_t = 4, value_parser = terrain_count)]
    cs2: usize,
    /// Cycles per CS1 terrain.
    #[arg(long, value_name = "C", default_value_t = 12, value_parser = cycles)]
    cs1_cycles: usize,
    /// Cycles per CS2 terrain.
    #[arg(long, value_name = "C", default_value_t = 8, value_parser = cycles)]
    cs2_cycles: usize,
    /// Horizon of the ground truth.
    #[arg(long, value_name = "N", default_value_t = 4, value_parser = lookahead)]
    lookahead: usize,
    /// Warm start: two-back, shift or cold (default: the generator's, two-back).
    #[arg(long, value_name = "WARM", value_parser = crate::parse::warm)]
    warm: Option<WarmStart>,
    /// Solver settings JSON over the ground truth's (fields of SqpSettings).
    #[arg(long, value_name = "FILE")]
    settings: Option<PathBuf>,
    /// Where cs1/ and cs2/ are.
    #[arg(long, value_name = "DIR", default_value = "terrains")]
    terrains_dir: PathBuf,
    /// Write summary.json, cycles.json and the episode records there (check them with python3
    /// tools/check_records.py DIR/records).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// No line per cycle.
    #[arg(long)]
    quiet: bool,
}

pub fn run(a: BenchArgs) -> Result<bool, String> {
    match a.command {
        Some(BenchCmd::GroundTruth(g)) => ground_truth(&g),
        None => Err("bench needs a command: ground-truth (see lgrhp bench --help)".into()),
    }
}

fn count(v: &str, max: usize) -> Result<usize, String> {
    match v.parse::<usize>() {
        Ok(n) if n <= max => Ok(n),
        _ => Err(format!("`{v}` is not a whole number in 0..={max}")),
    }
}

fn terrain_count(v: &str) -> Result<usize, String> {
    count(v, 1000)
}

fn lookahead(v: &str) -> Result<usize, String> {
    match count(v, 8)? {
        0 => Err("0 steps; the ground truth plans at least 1".into()),
        n => Ok(n),
    }
}

fn cycles(v: &str) -> Result<usize, String> {
    match count(v, 200)? {
        0 => Err("0 cycles; an episode plans at least 1 (1..=200)".into()),
        n => Ok(n),
    }
}

fn terrains(dir: &Path, suite: &str, n: usize, cycles: usize) -> Result<Vec<BenchTerrain>, String> {
    if n == 0 {
        return Ok(Vec::new());
    }
    let path = dir.join(suite).join("manifest.json");
    let man = Manifest::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let seeds = man.seeds(Split::Train);
    if seeds.len() < n {
        return Err(format!(
            "{}: {} training terrains, {n} asked for",
            path.display(),
            seeds.len()
        ));
    }
    seeds
        .into_iter()
        .take(n)
        .map(|seed| {
            Ok(BenchTerrain {
                suite: suite.to_string(),
                seed,
                file: man
                    .generate(seed)
                    .map_err(|e| format!("{} seed {seed}: {e}", path.display()))?,
                cycles,
            })
        })
        .collect()
}

/// One row per suite (and all), as the bench's help describes.
fn print_table(rows: &[(&str, Option<BenchSummary>)]) {
    println!(
        "{:<5} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>9} {:>9} {:>8} {:>9} {:>6}",
        "suite",
        "cycles",
        "cycles/s",
        "median",
        "p90",
        "max",
        "SQP med",
        "SQP max",
        "IP med",
        "near-opt",
        "fallbacks",
        "check"
    );
    for (name, s) in rows {
        if let Some(s) = s {
            println!(
                "{:<5} {:>6} {:>8.3} {:>7.2}s {:>7.2}s {:>7.2}s {:>8.1} {:>9} {:>9.0} {:>7.1}% {:>9} {:>6}",
                name,
                s.cycles,
                s.cycles_per_s,
                s.median_s,
                s.p90_s,
                s.max_s,
                s.median_sqp_iterations,
                s.max_sqp_iterations,
                s.median_qp_iterations,
                100.0 * s.near_optimal_share,
                s.fallbacks,
                if s.check_failures == 0 {
                    "pass".to_string()
                } else {
                    format!("{} fail", s.check_failures)
                },
            );
        }
    }
}

fn ground_truth(a: &GroundTruthArgs) -> Result<bool, String> {
    let (lookahead, warm, quiet, dir) = (a.lookahead, a.warm, a.quiet, &a.terrains_dir);
    let settings: Option<serde_json::Map<String, serde_json::Value>> = match &a.settings {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| format!("--settings: cannot read {}: {e}", path.display()))?;
            Some(serde_json::from_str(&text).map_err(|e| {
                format!(
                    "--settings: {}: not a JSON object of solver settings: {e}",
                    path.display()
                )
            })?)
        }
        None => None,
    };
    let mut ts = terrains(dir, "cs1", a.cs1, a.cs1_cycles)?;
    ts.extend(terrains(dir, "cs2", a.cs2, a.cs2_cycles)?);
    if ts.is_empty() {
        return Err("bench ground-truth: no terrains (--cs1 0 --cs2 0)".into());
    }
    let total_cycles: usize = ts.iter().map(|t| t.cycles).sum();
    eprintln!(
        "bench ground-truth: long n = {lookahead}, data preset, {} terrains, up to {total_cycles} cycles, one job",
        ts.len()
    );
    let started = Instant::now();
    let mut done = 0usize;
    let (cycles, records) = run_ground_truth(&ts, lookahead, warm, settings.as_ref(), |c| {
        done += 1;
        if !quiet {
            eprintln!(
                "[{done:>3}/{total_cycles}] {} seed {} cycle {:>2}: {:<18} {:>7.2} s  {:>3} SQP  {:>4} IP{}{}",
                c.suite,
                c.seed,
                c.cycle,
                c.status,
                c.compute_s,
                c.sqp_iterations,
                c.qp_iterations,
                if c.attempts > 1 { "  (cold fallback)" } else { "" },
                if c.check_passes == Some(false) { "  CHECK FAILED" } else { "" },
            );
        }
    })?;
    let wall = started.elapsed().as_secs_f64();
    let rows: Vec<(&str, Option<BenchSummary>)> = vec![
        (
            "cs1",
            BenchSummary::of(cycles.iter().filter(|c| c.suite == "cs1")),
        ),
        (
            "cs2",
            BenchSummary::of(cycles.iter().filter(|c| c.suite == "cs2")),
        ),
        ("all", BenchSummary::of(&cycles)),
    ];
    print_table(&rows);
    let unsolved: Vec<&BenchCycle> = cycles.iter().filter(|c| !c.status.is_success()).collect();
    for c in &unsolved {
        println!(
            "not solved: {} seed {} cycle {}: {}",
            c.suite, c.seed, c.cycle, c.status
        );
    }
    println!("wall time {wall:.1} s");
    if let Some(out) = &a.out {
        std::fs::create_dir_all(out.join("records"))
            .map_err(|e| format!("{}: {e}", out.display()))?;
        let summary: serde_json::Map<String, serde_json::Value> = rows
            .iter()
            .filter_map(|(n, s)| Some((n.to_string(), serde_json::to_value(s.as_ref()?).ok()?)))
            .collect();
        write_json(
            &out.join("summary.json"),
            &serde_json::json!({
                "lookahead": lookahead,
                "warm_start": warm.unwrap_or(lgrhp_rhp::WarmStart::TwoBack),
                "settings": settings,
                "wall_s": wall,
                "suites": summary,
            }),
        )?;
        write_json(&out.join("cycles.json"), &cycles)?;
        for (t, rec) in ts.iter().zip(&records) {
            write_json(
                &out.join("records")
                    .join(format!("{}-{}.json", t.suite, t.seed)),
                rec,
            )?;
        }
        eprintln!("bench ground-truth: wrote {}", out.display());
    }
    let all_pass = unsolved.is_empty() && cycles.iter().all(|c| c.check_passes == Some(true));
    Ok(all_pass)
}
