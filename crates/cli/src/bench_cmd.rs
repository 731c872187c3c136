//! `lgrhp bench ground-truth`: what the data generator's n = 4 cycles cost.

use std::path::{Path, PathBuf};
use std::time::Instant;

use lgrhp_rhp::bench::{run_ground_truth, BenchCycle, BenchSummary, BenchTerrain};
use lgrhp_rhp::eval::write_json;
use lgrhp_terrain::suite::{Manifest, Split};

const USAGE: &str = "\
lgrhp bench ground-truth [--cs1 N] [--cs2 N] [--cs1-cycles C] [--cs2-cycles C]
                         [--lookahead N] [--warm W] [--settings FILE]
                         [--terrains-dir DIR] [--out DIR] [--quiet]

Rolls out the ground-truth planner with `lgrhp dataset generate`'s exact configuration (long
horizon, warm start from two cycles back, cold fallback, the `data` preset with the nonmonotone
line search of the ground truth) on the first N
training terrains of terrains/cs1 and terrains/cs2, one after the other on one thread, and
prints what the cycles cost: cycles/s, median / p90 / max cycle time, SQP and interior-point
iterations, the near-optimal share, cold fallbacks and plans failing the checker.

OPTIONS:
    --cs1 N             CS1 (moderate) training terrains (default 4)
    --cs2 N             CS2 (large-slope) training terrains (default 4)
    --cs1-cycles C      cycles per CS1 terrain (default 12)
    --cs2-cycles C      cycles per CS2 terrain (default 8)
    --lookahead N       horizon of the ground truth (default 4)
    --warm two-back|shift|cold
                        warm start (default: the generator's, two-back)
    --settings FILE     solver settings JSON over the ground truth's (fields of SqpSettings)
    --terrains-dir DIR  where cs1/ and cs2/ are (default terrains)
    --out DIR           write summary.json, cycles.json and the episode records there
                        (check them with python3 tools/check_records.py DIR/records)
    --quiet             no line per cycle

Exit status: 0 when every cycle produced a plan that passes the checker, 1 otherwise, 2 for
bad input.
";

pub fn run(args: &[String]) -> Result<bool, String> {
    match args.first().map(String::as_str) {
        Some("ground-truth") => ground_truth(&args[1..]),
        Some("--help" | "-h") | None => {
            print!("{USAGE}");
            Ok(true)
        }
        Some(s) => Err(format!("bench: unknown bench `{s}` (ground-truth)")),
    }
}

fn count(flag: &str, v: Option<&String>, max: usize) -> Result<usize, String> {
    let v = v.ok_or_else(|| format!("{flag} needs a value"))?;
    match v.parse::<usize>() {
        Ok(n) if n <= max => Ok(n),
        _ => Err(format!("{flag}: `{v}` is not a whole number in 0..={max}")),
    }
}

fn cycles(flag: &str, v: Option<&String>) -> Result<usize, String> {
    match count(flag, v, 200)? {
        0 => Err(format!(
            "{flag}: 0 cycles; an episode plans at least 1 (1..=200)"
        )),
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

fn ground_truth(args: &[String]) -> Result<bool, String> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        print!("{USAGE}");
        return Ok(true);
    }
    let (mut cs1, mut cs2, mut cs1_cycles, mut cs2_cycles, mut lookahead) = (4, 4, 12, 8, 4);
    let mut dir = PathBuf::from("terrains");
    let mut out: Option<PathBuf> = None;
    let mut quiet = false;
    let mut warm = None;
    let mut settings: Option<serde_json::Map<String, serde_json::Value>> = None;
    let mut i = 0;
    while i < args.len() {
        let v = args.get(i + 1);
        match args[i].as_str() {
            "--cs1" => cs1 = count("--cs1", v, 1000)?,
            "--cs2" => cs2 = count("--cs2", v, 1000)?,
            "--cs1-cycles" => cs1_cycles = cycles("--cs1-cycles", v)?,
            "--cs2-cycles" => cs2_cycles = cycles("--cs2-cycles", v)?,
            "--lookahead" => lookahead = count("--lookahead", v, 8)?,
            "--warm" => {
                let w = v.ok_or("--warm needs a value")?;
                warm = Some(w.parse().map_err(|e| format!("--warm: {e}"))?);
            }
            "--settings" => {
                let path = v.ok_or("--settings needs a value")?;
                let text = std::fs::read_to_string(path)
                    .map_err(|e| format!("--settings: cannot read {path}: {e}"))?;
                settings = Some(serde_json::from_str(&text).map_err(|e| {
                    format!("--settings: {path}: not a JSON object of solver settings: {e}")
                })?);
            }
            "--terrains-dir" => dir = PathBuf::from(v.ok_or("--terrains-dir needs a value")?),
            "--out" => out = Some(PathBuf::from(v.ok_or("--out needs a value")?)),
            "--quiet" => {
                quiet = true;
                i += 1;
                continue;
            }
            s => return Err(format!("bench ground-truth: unknown argument `{s}`")),
        }
        i += 2;
    }
    if lookahead == 0 {
        return Err("--lookahead: 0 steps; the ground truth plans at least 1".into());
    }
    let mut ts = terrains(&dir, "cs1", cs1, cs1_cycles)?;
    ts.extend(terrains(&dir, "cs2", cs2, cs2_cycles)?);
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
    if let Some(out) = &out {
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
