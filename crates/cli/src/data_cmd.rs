//! `lgrhp dataset generate|merge`: oracle training data from long-horizon rollouts.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use lgrhp_oracle::Dataset;
use lgrhp_rhp::dataset::ground_truth_config;
use lgrhp_rhp::dataset::{collect_parts, run_dataset, DatasetJob, Part};
use lgrhp_rhp::eval::write_json;
use lgrhp_terrain::file::TerrainFile;
use lgrhp_terrain::suite::{generate_file_with_draw, GeneratorKind, Manifest, Split};

use crate::parse;

/// Oracle training data from long-horizon rollouts: generate, merge.
#[derive(Args)]
pub struct DatasetArgs {
    #[command(subcommand)]
    command: Option<DatasetCmd>,
}

#[derive(Subcommand)]
enum DatasetCmd {
    Generate(GenerateArgs),
    Merge(MergeArgs),
}

/// Roll out the ground truth (the long-horizon planner, n = 4) and keep its data points.
///
/// On the manifest's TRAINING terrains (or on N generated terrains with seeds S, S+1, ...), keeps
/// the fully successful episodes and writes one data point per cycle (85 inputs, 14 outputs):
/// DIR/data.safetensors (inputs [n,85], outputs [n,14], groups [n]: the terrain seed),
/// DIR/manifest.json (configuration hash, seeds used and kept, counts, version) and
/// DIR/parts/SEED.json, one per terrain, written as soon as its episode ends (resume: run the same
/// command again; finished terrains are skipped).
#[derive(Args)]
#[command(allow_negative_numbers = true)]
struct GenerateArgs {
    /// A suite manifest: its training split.
    #[arg(long, value_name = "MANIFEST", conflicts_with_all = ["kind", "episodes"])]
    terrains: Option<String>,
    /// Generated terrains of this kind instead (moderate or large-slope; with --episodes).
    #[arg(long, value_name = "KIND", requires = "episodes", value_parser = kind)]
    kind: Option<GeneratorKind>,
    /// How many generated terrains (with --kind).
    #[arg(long, value_name = "N", value_parser = parse::integer)]
    episodes: Option<usize>,
    /// The first generated seed.
    #[arg(long, value_name = "S", default_value_t = 0, value_parser = parse::seed)]
    seed: u64,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Parallel episodes.
    #[arg(long, value_name = "J", default_value_t = 1, value_parser = parse::integer)]
    jobs: usize,
    /// Process the terrains at positions i, i+N, ... of the seed-sorted list (a cluster array
    /// job: see deploy/); `lgrhp dataset merge` of the N shards equals one run. env:N reads the
    /// index from JOB_COMPLETION_INDEX (Kubernetes Indexed Job) or SLURM_ARRAY_TASK_ID.
    #[arg(long, value_name = "i/N", default_value = "0/1", value_parser = parse_shard)]
    shard: (usize, usize),
    /// Cycles per episode (default 30 moderate, 8 large-slope).
    #[arg(long, value_name = "C", value_parser = parse::integer)]
    cycles: Option<usize>,
    /// The ground truth's horizon.
    #[arg(long, value_name = "N", default_value_t = 4, value_parser = parse::integer)]
    lookahead: usize,
    /// No progress lines.
    #[arg(long)]
    quiet: bool,
    /// The friction model of the rollouts: pyramid (the authors' outer one, the default),
    /// inscribed or cone; the oracle learns the plans of that model.
    #[arg(long, value_name = "MODEL", value_parser = parse::friction_name)]
    friction: Option<String>,
    /// Check the command line, the terrains and the shard, print the seeds this shard would roll
    /// out and write nothing (check a cluster job's command before submitting it).
    #[arg(long)]
    dry_run: bool,
}

/// Merge the parts of several shard directories into one data set.
#[derive(Args)]
struct MergeArgs {
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The shards' output directories.
    #[arg(value_name = "SHARD_DIR")]
    dirs: Vec<PathBuf>,
}

fn kind(v: &str) -> Result<GeneratorKind, String> {
    v.parse()
}

fn parse_shard(v: &str) -> Result<(usize, usize), String> {
    let (i, n) = v
        .split_once('/')
        .or_else(|| v.strip_prefix("env:").map(|n| ("env", n)))
        .ok_or_else(|| format!("--shard {v}: expected i/N or env:N"))?;
    let n: usize = n
        .parse()
        .map_err(|_| format!("--shard {v}: the count must be an integer"))?;
    let i: usize = if i == "env" {
        let var = ["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"]
            .iter()
            .find_map(|k| std::env::var(k).ok())
            .ok_or("--shard env:N: neither JOB_COMPLETION_INDEX nor SLURM_ARRAY_TASK_ID is set")?;
        var.parse()
            .map_err(|_| format!("--shard env: index `{var}` is not an integer"))?
    } else {
        i.parse()
            .map_err(|_| format!("--shard {v}: the index must be an integer"))?
    };
    if n == 0 || i >= n {
        return Err(format!(
            "--shard {i}/{n}: the index must be below the count"
        ));
    }
    Ok((i, n))
}

/// The data set and manifest of a list of parts (completed episodes only, seed order).
pub fn write_dataset(
    out: &Path,
    parts: &[Part],
    extra: serde_json::Value,
) -> Result<Dataset, String> {
    let mut data = Dataset::new();
    for p in parts.iter().filter(|p| p.completed) {
        for (x, y) in p.inputs.iter().zip(&p.outputs) {
            let x: [f64; 85] = x
                .as_slice()
                .try_into()
                .map_err(|_| "row size".to_string())?;
            let y: [f64; 14] = y
                .as_slice()
                .try_into()
                .map_err(|_| "row size".to_string())?;
            data.push(&x, &y, p.seed);
        }
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    data.save(&out.join("data.safetensors"))
        .map_err(|e| e.to_string())?;
    let kept: Vec<u64> = parts
        .iter()
        .filter(|p| p.completed)
        .map(|p| p.seed)
        .collect();
    let failed: Vec<u64> = parts
        .iter()
        .filter(|p| !p.completed)
        .map(|p| p.seed)
        .collect();
    let mut manifest = serde_json::json!({
        "lgrhp_version": env!("CARGO_PKG_VERSION"),
        "config_hash": parts.first().map(|p| p.config_hash.clone()),
        "points": data.len(),
        "episodes": parts.len(),
        "episodes_kept": kept.len(),
        "seeds_kept": kept,
        "seeds_failed": failed,
        "inputs": 85,
        "outputs": 14,
    });
    if let (Some(m), serde_json::Value::Object(e)) = (manifest.as_object_mut(), extra) {
        m.extend(e);
    }
    write_json(&out.join("manifest.json"), &manifest)?;
    Ok(data)
}

pub fn run(a: DatasetArgs) -> Result<(), String> {
    match a.command {
        Some(DatasetCmd::Generate(g)) => generate(&g),
        Some(DatasetCmd::Merge(m)) => merge(&m),
        None => Err("dataset needs a command: generate or merge (see lgrhp dataset --help)".into()),
    }
}

fn generate(a: &GenerateArgs) -> Result<(), String> {
    let (shard, seed) = (a.shard, a.seed);
    let (terrains, source, default_cycles) = match (&a.terrains, a.kind, a.episodes) {
        (Some(m), _, None) => {
            let (ts, source, kind) = training_terrains(m)?;
            (ts, source, default_cycles_for(kind))
        }
        (None, Some(kind), Some(n)) => {
            let seeds: Vec<u64> = (seed..seed + n as u64).collect();
            refuse_shipped_test_seeds(kind, &seeds)?;
            (
                generated_terrains(kind, &seeds),
                format!("generated {kind} seeds {seed}..{}", seed + n as u64),
                default_cycles_for(kind),
            )
        }
        _ => {
            return Err(
                "dataset generate needs --terrains MANIFEST, or --kind K with --episodes N".into(),
            )
        }
    };
    let mut config = ground_truth_config(a.lookahead, a.cycles.unwrap_or(default_cycles));
    if let Some(f) = &a.friction {
        config.friction = f.clone();
    }
    let out = &a.out;
    if a.dry_run {
        let all = terrains.len();
        let mine: Vec<String> = lgrhp_rhp::dataset::shard_terrains(terrains, shard)
            .iter()
            .map(|(s, _)| s.to_string())
            .collect();
        println!(
            "dataset generate (dry run): shard {}/{} would roll out {} of the {} terrains of {source} (seeds {}), {} cycles of n = {} ({} friction), into {}; nothing written",
            shard.0,
            shard.1,
            mine.len(),
            all,
            if mine.is_empty() { "none".to_string() } else { mine.join(", ") },
            config.cycles,
            config.method.lookahead(),
            config.friction,
            out.display()
        );
        return Ok(());
    }
    let job = DatasetJob {
        terrains,
        config: config.clone(),
        jobs: a.jobs,
        out_dir: out.clone(),
        shard,
        quiet: a.quiet,
        cancel: None,
    };
    let started = std::time::Instant::now();
    let parts = run_dataset(&job)?;
    let data = write_dataset(
        out,
        &parts,
        serde_json::json!({
            "source": source,
            "shard": format!("{}/{}", shard.0, shard.1),
            "config": config,
            "command": crate::command_line(),
            "commit": crate::provenance::COMMIT,
            "date": crate::provenance::utc(crate::provenance::now()),
            "machine": crate::provenance::machine(),
            // this run's; a resumed run counts only what it rolled out itself
            "wall_time_s": started.elapsed().as_secs_f64(),
        }),
    )?;
    eprintln!(
        "dataset: {} points from {}/{} successful episodes -> {}",
        data.len(),
        parts.iter().filter(|p| p.completed).count(),
        parts.len(),
        out.join("data.safetensors").display()
    );
    Ok(())
}

/// The shipped evaluation suites, compiled in so that generated training terrains can be checked
/// against their held-out test splits wherever the binary runs.
const SHIPPED_SUITES: [(&str, &str); 2] = [
    (
        "terrains/cs1",
        include_str!("../../../terrains/cs1/manifest.json"),
    ),
    (
        "terrains/cs2",
        include_str!("../../../terrains/cs2/manifest.json"),
    ),
];

/// Generated training terrains must not be validation or test terrains of a shipped suite of the
/// same kind (a CS2 test seed generated as a large-slope terrain *is* that test terrain).
fn refuse_shipped_test_seeds(kind: GeneratorKind, seeds: &[u64]) -> Result<(), String> {
    for (name, text) in SHIPPED_SUITES {
        let man = Manifest::from_json(text).map_err(|e| format!("{name}: {e}"))?;
        if man.generator_kind().ok() != Some(kind) {
            continue;
        }
        for split in [Split::Validation, Split::Test] {
            let held = man.seeds(split);
            let clash: Vec<u64> = seeds.iter().copied().filter(|s| held.contains(s)).collect();
            if let Some(first) = clash.first() {
                return Err(format!(
                    "--seed/--episodes: {} of the generated seeds ({first}{}) are held-out {split} terrains of {name}; training data must never see them (pick seeds outside {}..={})",
                    clash.len(),
                    if clash.len() > 1 { ", ..." } else { "" },
                    held.iter().min().unwrap_or(first),
                    held.iter().max().unwrap_or(first),
                ));
            }
        }
    }
    Ok(())
}

/// The terrains of generated seeds; on large slopes each seed takes the first slope draw that
/// leaves a double support at every step, as `lgrhp terrain generate` does (seeds with none are
/// skipped, with a line on stderr).
fn generated_terrains(kind: GeneratorKind, seeds: &[u64]) -> Vec<(u64, TerrainFile)> {
    let steps = kind.default_steps();
    let model = lgrhp_ocp::robot::KinematicModel::talos();
    seeds
        .iter()
        .filter_map(|&s| {
            let draw = match kind {
                GeneratorKind::LargeSlope => {
                    match lgrhp_ocp::stance::first_possible_slope_draw(model, s, steps) {
                        Some(d) => d,
                        None => {
                            eprintln!("lgrhp: seed {s}: no slope draw leaves a double support at every step; skipped");
                            return None;
                        }
                    }
                }
                _ => 0,
            };
            Some((s, generate_file_with_draw(kind, s, steps, draw)))
        })
        .collect()
}

/// (seed, terrain) pairs, where they came from, and the suite's generator kind.
pub type TrainingTerrains = (Vec<(u64, TerrainFile)>, String, GeneratorKind);

/// The training terrains of a suite manifest (the validation and test splits are refused: they are
/// held out), with the name of where they came from and the suite's generator kind.
pub fn training_terrains(manifest: &str) -> Result<TrainingTerrains, String> {
    let (path, split) = manifest.split_once('#').unwrap_or((manifest, "train"));
    if split != "train" {
        return Err(format!(
            "{manifest}: training data comes from the #train split only (the validation and test splits are held out)"
        ));
    }
    let man = Manifest::read(Path::new(path)).map_err(|e| e.to_string())?;
    let kind = man.generator_kind().map_err(|e| e.to_string())?;
    let mut ts = Vec::new();
    for s in man.seeds(Split::Train) {
        ts.push((s, man.generate(s).map_err(|e| e.to_string())?));
    }
    Ok((ts, format!("{path}#train"), kind))
}

pub fn default_cycles_for(kind: GeneratorKind) -> usize {
    match kind {
        GeneratorKind::LargeSlope => 8,
        _ => 30,
    }
}

fn merge(a: &MergeArgs) -> Result<(), String> {
    let (out, dirs) = (&a.out, &a.dirs);
    if dirs.is_empty() {
        return Err("dataset merge needs at least one shard directory".into());
    }
    let parts = collect_parts(dirs)?;
    for p in &parts {
        write_json(&lgrhp_rhp::dataset::part_path(out, p.seed), p)?;
    }
    let names: Vec<String> = dirs.iter().map(|d| d.display().to_string()).collect();
    let data = write_dataset(out, &parts, serde_json::json!({"merged_from": names}))?;
    eprintln!(
        "dataset merge: {} points from {} parts -> {}",
        data.len(),
        parts.len(),
        out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generated_large_slopes_take_the_first_possible_draw_like_the_suite() {
        // seed 1000's first three slope draws leave a step with no double support; the CS2
        // manifest records draw 3 for it, and generated training terrains must agree
        let man = Manifest::from_json(SHIPPED_SUITES[1].1).unwrap();
        let got = generated_terrains(GeneratorKind::LargeSlope, &[1000, 1003]);
        assert_eq!(got.len(), 2);
        for (seed, file) in &got {
            let suite = man.generate(*seed).unwrap();
            assert_eq!(file.patches, suite.patches, "seed {seed}");
            assert_eq!(file.generator, suite.generator, "seed {seed}");
        }
        assert_eq!(got[0].1.generator.as_ref().unwrap().slope_draw, Some(3));
        assert_eq!(got[1].1.generator.as_ref().unwrap().slope_draw, None);
        assert!(refuse_shipped_test_seeds(GeneratorKind::LargeSlope, &[5000, 5001]).is_ok());
        assert!(refuse_shipped_test_seeds(GeneratorKind::Flat, &[1004]).is_ok());
    }
}
