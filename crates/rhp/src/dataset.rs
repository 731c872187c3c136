//! Oracle training data from long-horizon rollouts (formulation §5.4, issue 4).
//!
//! Each terrain is walked by the ground-truth planner (n = 4 by default); an episode in which
//! every cycle converged gives one data point per cycle: the 85 features of the cycle's start
//! and the 14 outputs its plan realised ([`crate::features`]). Episodes that fail are kept out
//! (the authors keep only fully successful rollouts) but recorded as such.
//!
//! Work is stored per terrain in `DIR/parts/<seed>.json` as soon as its episode ends, so a run
//! that is interrupted resumes where it stopped, and a shard (`i/N`: the terrains whose position
//! in the seed-sorted list is ≡ i mod N) writes exactly the parts a single run would: merging
//! the parts of N shards in seed order gives the single run's data set, value for value.
//!
//! The solver runs with the `data` preset (the real-time settings without a wall-clock limit,
//! so that the rollouts, and hence the data, do not depend on the machine's speed or load) and
//! a nonmonotone line search ([`ground_truth_config`]).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use lgrhp_terrain::file::TerrainFile;
use serde::{Deserialize, Serialize};

use crate::episode::{Episode, EpisodeConfig};
use crate::eval::write_json_compact;
use crate::features::{features, targets, INPUT_DIM, OUTPUT_DIM};
use crate::progress::Progress;
use crate::record::EpisodeRecord;
use crate::state::RobotState;

/// The nonmonotone line-search window of the ground truth (the `data` preset has 1): with a
/// monotone merit the n = 4 rollouts' solves stalled near feasibility, 11 % of the ground-truth
/// bench's cycles ending `near_optimal` after up to 100 iterations; with 8 none did, the same
/// episodes completed and the bench ran twice as fast (chosen on the bench's training
/// terrains; docs/solver.md, "Ground-truth bench").
pub const GROUND_TRUTH_WINDOW: usize = 8;

/// The ground truth's iteration limit for a warm-started attempt (the cold fallback that follows
/// keeps the preset's 100): on the ground-truth bench no converging solve took more than 46
/// iterations, and the one warm solve that reached 50 ran on to 100 and failed. A limit of 50
/// for every solve cut a cold n = 2 solve that converges within 100 (journal 2026-12-21).
pub const GROUND_TRUTH_WARM_MAX_ITERATIONS: usize = 50;

/// The episode configuration `lgrhp dataset generate` rolls out: long n-step, warm-started from
/// two cycles back, cold fallback, the `data` preset (no practical wall-clock limit) with the
/// nonmonotone line search of [`GROUND_TRUTH_WINDOW`], and warm attempts limited to
/// [`GROUND_TRUTH_WARM_MAX_ITERATIONS`].
pub fn ground_truth_config(lookahead: usize, cycles: usize) -> EpisodeConfig {
    let mut config = EpisodeConfig::long(lookahead, cycles);
    config.preset = "data".into();
    let mut settings = serde_json::Map::new();
    settings.insert(
        "nonmonotone_window".into(),
        serde_json::json!(GROUND_TRUTH_WINDOW),
    );
    config.settings = Some(settings);
    config.warm_max_iterations = Some(GROUND_TRUTH_WARM_MAX_ITERATIONS);
    config.monotone_retry = true;
    config
}

/// One terrain's contribution.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Part {
    pub seed: u64,
    pub terrain: String,
    /// Every requested cycle converged (only then are the points used).
    pub completed: bool,
    pub converged_cycles: usize,
    pub config_hash: String,
    /// One row per cycle: 85 features.
    pub inputs: Vec<Vec<f64>>,
    /// One row per cycle: 14 outputs.
    pub outputs: Vec<Vec<f64>>,
}

/// One data point: the 85 features and the 14 outputs.
pub type Point = ([f64; INPUT_DIM], [f64; OUTPUT_DIM]);

/// The features and targets of every converged cycle of an episode record, in cycle order.
pub fn record_points(rec: &EpisodeRecord) -> Result<Vec<Point>, String> {
    let t = rec.terrain.validate().map_err(|e| e.to_string())?;
    let mut state = RobotState::initial(&t);
    let mut out = Vec::new();
    for c in rec.cycles.iter().filter(|c| c.converged()) {
        let x = features(&state, &t).ok_or_else(|| format!("cycle {}: no patch", c.index))?;
        let y = targets(&state, &t, &c.result.plan)
            .ok_or_else(|| format!("cycle {}: plan without a first step", c.index))?;
        out.push((x, y));
        state = state.advance(&t, &c.result.plan);
    }
    Ok(out)
}

/// The robot state at the start of every cycle of a record (index = cycle), replayed from its
/// converged plans; one more entry than converged cycles.
pub fn record_states(rec: &EpisodeRecord) -> Result<Vec<RobotState>, String> {
    let t = rec.terrain.validate().map_err(|e| e.to_string())?;
    let mut states = vec![RobotState::initial(&t)];
    for c in rec.cycles.iter().filter(|c| c.converged()) {
        let next = states
            .last()
            .expect("non-empty")
            .advance(&t, &c.result.plan);
        states.push(next);
    }
    Ok(states)
}

/// What to generate.
pub struct DatasetJob {
    /// (seed, terrain), training terrains only.
    pub terrains: Vec<(u64, TerrainFile)>,
    /// The ground-truth episode configuration ([`ground_truth_config`]`(4, 30)`).
    pub config: EpisodeConfig,
    pub jobs: usize,
    /// `DIR/parts/` receives one file per terrain.
    pub out_dir: PathBuf,
    /// (index, count): this process's share.
    pub shard: (usize, usize),
    pub quiet: bool,
    pub cancel: Option<lgrhp_sqp::Cancel>,
}

pub fn part_path(dir: &Path, seed: u64) -> PathBuf {
    dir.join("parts").join(format!("{seed}.json"))
}

/// Reads a part, `None` if absent; an error if present but unreadable or from another config.
pub fn read_part(path: &Path, config_hash: Option<&str>) -> Result<Option<Part>, String> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(format!("{}: {e}", path.display())),
    };
    let part: Part = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    if let Some(h) = config_hash {
        if part.config_hash != h {
            return Err(format!(
                "{}: made with configuration {} but this run is {h}; use another --out or delete it",
                path.display(),
                part.config_hash
            ));
        }
    }
    let bad_row = part.inputs.iter().any(|r| r.len() != INPUT_DIM)
        || part.outputs.iter().any(|r| r.len() != OUTPUT_DIM)
        || part.inputs.len() != part.outputs.len();
    if bad_row {
        return Err(format!("{}: rows of the wrong size", path.display()));
    }
    Ok(Some(part))
}

/// The terrains of shard `(i, n)`: positions ≡ i (mod n) of the seed-sorted list.
pub fn shard_terrains(
    mut terrains: Vec<(u64, TerrainFile)>,
    shard: (usize, usize),
) -> Vec<(u64, TerrainFile)> {
    terrains.sort_by_key(|(s, _)| *s);
    terrains
        .into_iter()
        .enumerate()
        .filter(|(k, _)| k % shard.1.max(1) == shard.0)
        .map(|(_, t)| t)
        .collect()
}

/// Rolls out every terrain of the shard not already stored; returns all of the shard's parts
/// in seed order.
pub fn run_dataset(job: &DatasetJob) -> Result<Vec<Part>, String> {
    let (i, n) = job.shard;
    if n == 0 || i >= n {
        return Err(format!("shard {i}/{n}: the index must be below the count"));
    }
    job.config.validate().map_err(|e| e.to_string())?;
    let hash = crate::record::config_hash(&job.config);
    let mine = shard_terrains(job.terrains.clone(), job.shard);
    let mut todo = Vec::new();
    for (k, (seed, _)) in mine.iter().enumerate() {
        if read_part(&part_path(&job.out_dir, *seed), Some(&hash))?.is_none() {
            todo.push(k);
        }
    }
    for (_, t) in &mine {
        Episode::new(t.clone(), job.config.clone()).map_err(|e| format!("{}: {e}", t.name))?;
    }
    std::fs::create_dir_all(job.out_dir.join("parts"))
        .map_err(|e| format!("{}: {e}", job.out_dir.display()))?;
    let progress = Progress::new("rollouts", todo.len(), job.quiet);
    let next = AtomicUsize::new(0);
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let kept = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..job.jobs.max(1).min(todo.len().max(1)) {
            s.spawn(|| loop {
                if job.cancel.as_ref().is_some_and(lgrhp_sqp::Cancel::is_set) {
                    break;
                }
                let q = next.fetch_add(1, Ordering::Relaxed);
                let Some(&k) = todo.get(q) else { break };
                let (seed, file) = &mine[k];
                let result = (|| -> Result<Part, String> {
                    let mut ep = Episode::new(file.clone(), job.config.clone())
                        .map_err(|e| e.to_string())?;
                    ep.run(job.cancel.as_ref(), |_| {})
                        .map_err(|e| e.to_string())?;
                    let rec = ep.record();
                    let points = if rec.summary.completed {
                        record_points(&rec)?
                    } else {
                        Vec::new()
                    };
                    Ok(Part {
                        seed: *seed,
                        terrain: file.name.clone(),
                        completed: rec.summary.completed && !rec.summary.cancelled,
                        converged_cycles: rec.summary.converged_cycles,
                        config_hash: hash.clone(),
                        inputs: points.iter().map(|(x, _)| x.to_vec()).collect(),
                        outputs: points.iter().map(|(_, y)| y.to_vec()).collect(),
                    })
                })();
                match result {
                    Ok(part) => {
                        let cancelled = job.cancel.as_ref().is_some_and(lgrhp_sqp::Cancel::is_set);
                        if part.completed {
                            kept.fetch_add(1, Ordering::Relaxed);
                        }
                        // a cancelled episode is not stored: the next run redoes it
                        if !cancelled {
                            if let Err(e) =
                                write_json_compact(&part_path(&job.out_dir, *seed), &part)
                            {
                                errors.lock().unwrap().push(e);
                            }
                        }
                        progress.inc(&format!(
                            "{}: {}/{} cycles; {} kept",
                            file.name,
                            part.converged_cycles,
                            job.config.cycles,
                            kept.load(Ordering::Relaxed)
                        ));
                    }
                    Err(e) => {
                        errors.lock().unwrap().push(format!("{}: {e}", file.name));
                        progress.inc("");
                    }
                }
            });
        }
    });
    let errors = errors.into_inner().unwrap();
    if !errors.is_empty() {
        return Err(errors.join("\n"));
    }
    let mut parts = Vec::new();
    for (seed, t) in &mine {
        match read_part(&part_path(&job.out_dir, *seed), Some(&hash))? {
            Some(p) => parts.push(p),
            None if job.cancel.is_some() => {}
            None => return Err(format!("{}: no part written", t.name)),
        }
    }
    Ok(parts)
}

/// Every part under the given directories, one per seed, in seed order; an error if two
/// directories hold different parts for one seed, or parts of different configurations.
pub fn collect_parts(dirs: &[PathBuf]) -> Result<Vec<Part>, String> {
    let mut by_seed: std::collections::BTreeMap<u64, Part> = Default::default();
    for d in dirs {
        let pd = d.join("parts");
        let entries = std::fs::read_dir(&pd).map_err(|e| format!("{}: {e}", pd.display()))?;
        for e in entries {
            let path = e.map_err(|e| e.to_string())?.path();
            if path.extension().and_then(|x| x.to_str()) != Some("json") {
                continue;
            }
            let Some(part) = read_part(&path, None)? else {
                continue;
            };
            if let Some(first) = by_seed.values().next() {
                if first.config_hash != part.config_hash {
                    return Err(format!(
                        "{}: configuration {} differs from {} of the other parts",
                        path.display(),
                        part.config_hash,
                        first.config_hash
                    ));
                }
            }
            if let Some(prev) = by_seed.get(&part.seed) {
                if prev != &part {
                    return Err(format!("seed {}: two different parts", part.seed));
                }
            }
            by_seed.insert(part.seed, part);
        }
    }
    Ok(by_seed.into_values().collect())
}
