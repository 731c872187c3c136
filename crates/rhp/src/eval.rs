//! Many episodes in parallel: every method on every terrain, one solver per worker thread.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use lgrhp_terrain::file::TerrainFile;

use crate::episode::{Episode, EpisodeConfig};
use crate::metrics::{method_metrics, MethodMetrics};
use crate::progress::Progress;
use crate::record::EpisodeRecord;

/// What to evaluate.
pub struct EvalJob {
    /// One configuration per method (same terrains for all).
    pub methods: Vec<EpisodeConfig>,
    /// Terrains with the name of where they came from.
    pub terrains: Vec<(String, TerrainFile)>,
    /// Worker threads.
    pub jobs: usize,
    /// Where each record is written as soon as its episode ends (`records/<method>/<terrain>.json`).
    pub out_dir: Option<PathBuf>,
    pub quiet: bool,
    /// Set to stop (episodes in progress end at their next cycle).
    pub cancel: Option<lgrhp_sqp::Cancel>,
    /// The oracle of `lg-rhp` methods.
    pub oracle: Option<std::sync::Arc<dyn crate::episode::Predictor>>,
    /// Generator seeds of the terrains the ground truth fails on (the suite's
    /// `ground_truth_fails`): the metrics are also given without them
    /// ([`MethodMetrics::ground_truth_population`]).
    pub ground_truth_fails: Vec<u64>,
}

/// The records (per method, in terrain order) and their statistics.
pub struct EvalOutcome {
    pub records: Vec<Vec<EpisodeRecord>>,
    pub metrics: Vec<MethodMetrics>,
}

/// A file-name-safe version of a terrain or method name.
pub fn file_stem(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "terrain".into()
    } else {
        s
    }
}

/// Checks every (method, terrain) pair before any work starts, so that a bad terrain is reported
/// at once with its source, not after an hour of episodes.
pub fn validate(job: &EvalJob) -> Result<(), String> {
    if job.methods.is_empty() {
        return Err("no method to evaluate".into());
    }
    if job.terrains.is_empty() {
        return Err("no terrain to evaluate on".into());
    }
    let mut names = std::collections::BTreeSet::new();
    for m in &job.methods {
        if !names.insert(m.method.name()) {
            return Err(format!("method {} given twice", m.method.name()));
        }
    }
    for (src, t) in &job.terrains {
        for m in &job.methods {
            Episode::with_oracle(t.clone(), m.clone(), job.oracle.clone())
                .map_err(|e| format!("{src}: {} with {}: {e}", t.name, m.method.name()))?;
        }
    }
    Ok(())
}

/// Runs every episode. Errors only for invalid input (see [`validate`]) or unwritable output.
pub fn run_eval(job: &EvalJob) -> Result<EvalOutcome, String> {
    validate(job)?;
    let nm = job.methods.len();
    let nt = job.terrains.len();
    // terrain-major order: all methods of a terrain run close together, so partial results compare
    let tasks: Vec<(usize, usize)> = (0..nt).flat_map(|t| (0..nm).map(move |m| (m, t))).collect();
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<EpisodeRecord>>> = Mutex::new(vec![None; tasks.len()]);
    let errors: Mutex<Vec<String>> = Mutex::new(Vec::new());
    let progress = Progress::new("episodes", tasks.len(), job.quiet);
    let failures = AtomicUsize::new(0);
    if let Some(dir) = &job.out_dir {
        for m in &job.methods {
            let d = dir.join("records").join(file_stem(&m.method.name()));
            std::fs::create_dir_all(&d).map_err(|e| format!("{}: {e}", d.display()))?;
        }
    }
    std::thread::scope(|s| {
        for _ in 0..job.jobs.max(1).min(tasks.len()) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(m, t)) = tasks.get(i) else { break };
                let (src, file) = &job.terrains[t];
                let cfg = &job.methods[m];
                let mut ep =
                    match Episode::with_oracle(file.clone(), cfg.clone(), job.oracle.clone()) {
                        Ok(e) => e,
                        Err(e) => {
                            errors.lock().unwrap().push(format!("{src}: {e}"));
                            progress.inc("");
                            continue;
                        }
                    };
                if let Err(e) = ep.run(job.cancel.as_ref(), |_| {}) {
                    errors.lock().unwrap().push(format!("{src}: {e}"));
                }
                let rec = ep.record();
                if !rec.summary.completed {
                    failures.fetch_add(1, Ordering::Relaxed);
                }
                if let Some(dir) = &job.out_dir {
                    let p = record_path(dir, &cfg.method.name(), &file.name);
                    if let Err(e) = write_json_compact(&p, &rec) {
                        errors.lock().unwrap().push(e);
                    }
                }
                let note = format!(
                    "{} on {}: {}/{} cycles; {} incomplete so far",
                    cfg.method.name(),
                    file.name,
                    rec.summary.converged_cycles,
                    rec.summary.cycles_requested,
                    failures.load(Ordering::Relaxed)
                );
                slots.lock().unwrap()[i] = Some(rec);
                progress.inc(&note);
            });
        }
    });
    let errors = errors.into_inner().unwrap();
    if !errors.is_empty() {
        return Err(errors.join("\n"));
    }
    let slots = slots.into_inner().unwrap();
    let mut records: Vec<Vec<EpisodeRecord>> = vec![Vec::new(); nm];
    for (i, rec) in slots.into_iter().enumerate() {
        if let Some(r) = rec {
            records[tasks[i].0].push(r);
        }
    }
    let metrics = job
        .methods
        .iter()
        .zip(&records)
        .map(|(m, recs)| metrics_with_population(&m.method.name(), recs, &job.ground_truth_fails))
        .collect();
    Ok(EvalOutcome { records, metrics })
}

/// The method's statistics, and those over the episodes whose terrain is not one the ground
/// truth fails on (generator seed in `fails`), when some is.
pub fn metrics_with_population(
    method: &str,
    records: &[EpisodeRecord],
    fails: &[u64],
) -> MethodMetrics {
    let all: Vec<&EpisodeRecord> = records.iter().collect();
    let mut m = method_metrics(method, &all);
    let crossed: Vec<&EpisodeRecord> = records
        .iter()
        .filter(|r| {
            r.terrain
                .generator
                .as_ref()
                .is_none_or(|g| !fails.contains(&g.seed))
        })
        .collect();
    if crossed.len() < all.len() {
        m.ground_truth_population = Some(Box::new(method_metrics(method, &crossed)));
    }
    m
}

/// `DIR/records/<method>/<terrain>.json`.
pub fn record_path(dir: &Path, method: &str, terrain: &str) -> PathBuf {
    dir.join("records")
        .join(file_stem(method))
        .join(format!("{}.json", file_stem(terrain)))
}

/// Writes pretty JSON atomically (a temporary file renamed into place: a crash never leaves a
/// half-written record).
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), String> {
    let text = serde_json::to_string_pretty(value).map_err(|e| e.to_string())?;
    write_text(path, &text)
}

/// Writes compact JSON atomically (episode records: a 30-cycle n = 4 record is several MB pretty).
pub fn write_json_compact<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), String> {
    let text = serde_json::to_string(value).map_err(|e| e.to_string())?;
    write_text(path, &text)
}

/// Writes a text file atomically.
pub fn write_text(path: &Path, text: &str) -> Result<(), String> {
    if let Some(d) = path.parent() {
        std::fs::create_dir_all(d).map_err(|e| format!("{}: {e}", d.display()))?;
    }
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::rename(&tmp, path).map_err(|e| format!("{}: {e}", path.display()))
}
