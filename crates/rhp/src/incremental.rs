//! Incremental training (formulation §6): demonstrations of how to recover from the states
//! LG-RHP failed in.
//!
//! For an LG-RHP episode that converged `f` cycles and then failed, the *unseen states* are the
//! robot's states at cycles `f − N` for N in a small set ({1, 2} on moderate terrain, {1, 2, 3}
//! on large slopes), kept if `f − N ≥ start_index`. From each, the ground-truth planner
//! (n = 4) walks a fixed number of cycles; a recovery in which every cycle converged is trimmed
//! where it rejoins the ground truth: with `d_j` the Euclidean distance between the 85 features
//! of recovery cycle `j` and of the ground-truth rollout's cycle `f − N + j`, the recovery keeps
//! cycles `0 … L−1`, L the first `j` with `d_j ≤ threshold` (0.06), at least 1, and all cycles
//! if none rejoins. Those cycles' (features, outputs) are the new data points.
//!
//! Each recovery is stored in `DIR/parts/<seed>-f<f>-b<N>.json` when it ends, so an
//! interrupted run resumes where it stopped.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use lgrhp_sqp::Cancel;
use lgrhp_terrain::file::TerrainFile;
use serde::{Deserialize, Serialize};

use crate::dataset::{record_states, Part};
use crate::episode::{Episode, EpisodeConfig};
use crate::eval::write_json_compact;
use crate::features::{feature_distance, features, targets, INPUT_DIM};
use crate::progress::Progress;
use crate::record::EpisodeRecord;
use crate::state::RobotState;

/// The authors' threshold on the feature distance to the ground truth.
pub const REJOIN_THRESHOLD: f64 = 0.06;

/// A state LG-RHP reached `before` cycles before it failed at cycle `fail_cycle`.
#[derive(Clone, Debug)]
pub struct UnseenState {
    pub seed: u64,
    pub terrain: TerrainFile,
    pub fail_cycle: usize,
    pub before: usize,
    pub state: RobotState,
}

impl UnseenState {
    pub fn key(&self) -> String {
        format!("{}-f{}-b{}", self.seed, self.fail_cycle, self.before)
    }
}

/// The unseen states of one LG-RHP record (none if it completed or was cancelled).
pub fn unseen_states(
    rec: &EpisodeRecord,
    seed: u64,
    befores: &[usize],
    start_index: usize,
) -> Result<Vec<UnseenState>, String> {
    let s = &rec.summary;
    if s.completed || s.cancelled {
        return Ok(Vec::new());
    }
    let f = s.converged_cycles;
    let states = record_states(rec)?;
    let mut out = Vec::new();
    for &n in befores {
        if n == 0 || f < n || f - n < start_index {
            continue;
        }
        let state = states
            .get(f - n)
            .ok_or_else(|| format!("{}: no state at cycle {}", rec.terrain.name, f - n))?;
        out.push(UnseenState {
            seed,
            terrain: rec.terrain.clone(),
            fail_cycle: f,
            before: n,
            state: state.clone(),
        });
    }
    Ok(out)
}

/// One recovery and the points it contributes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recovery {
    pub seed: u64,
    pub terrain: String,
    pub fail_cycle: usize,
    pub before: usize,
    /// The cycle the recovery starts from (`fail_cycle − before`).
    pub start_cycle: usize,
    pub config_hash: String,
    pub cycles_planned: usize,
    pub converged_cycles: usize,
    /// Every planned cycle converged, or the recovery rejoined the ground truth before a
    /// failure (only then are the points used).
    pub completed: bool,
    /// `d_j` for the recovery cycles that have a ground-truth counterpart.
    pub distances: Vec<f64>,
    /// Rows kept after trimming (empty unless `completed`).
    pub inputs: Vec<Vec<f64>>,
    pub outputs: Vec<Vec<f64>>,
}

/// How many cycles of a recovery to keep: the first `j` with `d_j ≤ threshold`, at least 1, or
/// all `n` cycles if the recovery never rejoins.
pub fn trimmed_length(distances: &[f64], n: usize, threshold: f64) -> usize {
    match distances.iter().position(|&d| d <= threshold) {
        Some(j) => j.max(1).min(n),
        None => n,
    }
}

/// Runs the ground-truth planner from `u` and trims the result against the ground truth `gt`
/// (the n = 4 rollout of the same terrain). With `stop_at_rejoin` the recovery stops at the
/// first cycle whose start is within `threshold` of the ground truth (the cycles after it
/// would be trimmed away); the authors planned all cycles and also required the ones after the
/// rejoin to converge.
pub fn recover(
    u: &UnseenState,
    config: &EpisodeConfig,
    gt: &Part,
    threshold: f64,
    stop_at_rejoin: bool,
    cancel: Option<&Cancel>,
) -> Result<Recovery, String> {
    let terrain = u.terrain.validate().map_err(|e| e.to_string())?;
    // as many cycles as asked for and as the terrain still holds
    let n = config.method.lookahead();
    let room = (terrain.patches.len() + 1).saturating_sub(n + u.state.cycle);
    let mut cfg = config.clone();
    cfg.cycles = cfg.cycles.min(room);
    if cfg.cycles == 0 {
        return Err(format!(
            "{}: no room for a recovery from cycle {}",
            u.terrain.name, u.state.cycle
        ));
    }
    let mut ep = Episode::from_state(u.terrain.clone(), cfg.clone(), None, u.state.clone())
        .map_err(|e| e.to_string())?;
    if let Some(c) = cancel {
        ep.set_cancel(c.clone());
    }
    let gt_row =
        |c: usize| -> Option<[f64; INPUT_DIM]> { gt.inputs.get(c)?.as_slice().try_into().ok() };
    let mut rows = Vec::new();
    let mut distances = Vec::new();
    let mut rejoined = false;
    while !ep.is_done() {
        if cancel.is_some_and(Cancel::is_set) {
            return Err("cancelled".into());
        }
        let before = ep.robot().clone();
        let x = features(&before, &terrain)
            .ok_or_else(|| format!("cycle {}: no patch for the features", before.cycle))?;
        if let Some(g) = gt_row(before.cycle) {
            let d = feature_distance(&x, &g);
            distances.push(d);
            // back on the ground truth: the cycles from here on would be trimmed away
            if stop_at_rejoin && d <= threshold && !rows.is_empty() {
                rejoined = true;
                break;
            }
        }
        let Some(c) = ep.step().map_err(|e| e.to_string())? else {
            break;
        };
        if !c.converged() {
            break;
        }
        let y = targets(&before, &terrain, &c.result.plan)
            .ok_or_else(|| format!("cycle {}: plan without a first step", before.cycle))?;
        rows.push((x, y));
        if stop_at_rejoin && distances.len() == 1 && distances[0] <= threshold {
            // it started on the ground truth: one point, as the trimming would keep
            rejoined = true;
            break;
        }
    }
    let completed = rejoined || rows.len() == cfg.cycles;
    let keep = if completed {
        trimmed_length(&distances, rows.len(), threshold)
    } else {
        0
    };
    Ok(Recovery {
        seed: u.seed,
        terrain: u.terrain.name.clone(),
        fail_cycle: u.fail_cycle,
        before: u.before,
        start_cycle: u.state.cycle,
        config_hash: crate::record::config_hash(&cfg),
        cycles_planned: cfg.cycles,
        converged_cycles: rows.len(),
        completed,
        distances,
        inputs: rows[..keep].iter().map(|(x, _)| x.to_vec()).collect(),
        outputs: rows[..keep].iter().map(|(_, y)| y.to_vec()).collect(),
    })
}

pub fn recovery_path(dir: &Path, key: &str) -> PathBuf {
    dir.join("parts").join(format!("{key}.json"))
}

fn read_recovery(path: &Path) -> Result<Option<Recovery>, String> {
    match std::fs::read_to_string(path) {
        Ok(t) => serde_json::from_str(&t)
            .map(Some)
            .map_err(|e| format!("{}: {e}", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(format!("{}: {e}", path.display())),
    }
}

/// What [`run_recoveries`] does.
pub struct RecoveryJob<'a> {
    pub states: &'a [UnseenState],
    /// The ground-truth part of each terrain seed.
    pub gt: &'a std::collections::BTreeMap<u64, Part>,
    /// The recovery planner (`dataset::ground_truth_config(4, 10)`).
    pub config: EpisodeConfig,
    pub threshold: f64,
    /// Stop each recovery where it rejoins the ground truth (see [`recover`]).
    pub stop_at_rejoin: bool,
    pub jobs: usize,
    /// `DIR/parts/` receives one file per recovery.
    pub dir: PathBuf,
    pub quiet: bool,
    pub cancel: Option<&'a Cancel>,
}

/// Runs every recovery not already stored, `jobs` at a time; returns all of them in the order
/// of the states.
pub fn run_recoveries(job: &RecoveryJob) -> Result<Vec<Recovery>, String> {
    let RecoveryJob {
        states,
        gt,
        config,
        threshold,
        stop_at_rejoin,
        jobs,
        dir,
        quiet,
        cancel,
    } = job;
    let (states, gt, threshold, jobs, quiet, cancel) =
        (*states, *gt, *threshold, *jobs, *quiet, *cancel);
    let stop_at_rejoin = *stop_at_rejoin;
    for u in states {
        if !gt.contains_key(&u.seed) {
            return Err(format!(
                "{}: no ground-truth rollout for seed {}",
                u.terrain.name, u.seed
            ));
        }
    }
    std::fs::create_dir_all(dir.join("parts")).map_err(|e| format!("{}: {e}", dir.display()))?;
    let mut todo = Vec::new();
    for (k, u) in states.iter().enumerate() {
        if read_recovery(&recovery_path(dir, &u.key()))?.is_none() {
            todo.push(k);
        }
    }
    let progress = Progress::new("recoveries", todo.len(), quiet);
    let next = AtomicUsize::new(0);
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let points = AtomicUsize::new(0);
    std::thread::scope(|s| {
        for _ in 0..jobs.max(1).min(todo.len().max(1)) {
            s.spawn(|| loop {
                if cancel.is_some_and(Cancel::is_set) {
                    break;
                }
                let q = next.fetch_add(1, Ordering::Relaxed);
                let Some(&k) = todo.get(q) else { break };
                let u = &states[k];
                match recover(u, config, &gt[&u.seed], threshold, stop_at_rejoin, cancel) {
                    Ok(r) => {
                        points.fetch_add(r.inputs.len(), Ordering::Relaxed);
                        let note = format!(
                            "{} from cycle {}: {}/{} cycles, {} kept; {} points so far",
                            u.terrain.name,
                            r.start_cycle,
                            r.converged_cycles,
                            r.cycles_planned,
                            r.inputs.len(),
                            points.load(Ordering::Relaxed)
                        );
                        if let Err(e) = write_json_compact(&recovery_path(dir, &u.key()), &r) {
                            errors.lock().unwrap().push(e);
                        }
                        progress.inc(&note);
                    }
                    Err(e) if e == "cancelled" => break,
                    Err(e) => {
                        errors.lock().unwrap().push(format!("{}: {e}", u.key()));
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
    let mut out = Vec::new();
    for u in states {
        if let Some(r) = read_recovery(&recovery_path(dir, &u.key()))? {
            out.push(r);
        }
    }
    Ok(out)
}
