//! `lgrhp train incremental`: the incremental training scheme of formulation §6 (Table VI).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use lgrhp_oracle::{Dataset, Oracle, TrainConfig};
use lgrhp_rhp::dataset::{collect_parts, Part};
use lgrhp_rhp::eval::{record_path, run_eval, write_json, write_text, EvalJob};
use lgrhp_rhp::incremental::{
    run_recoveries, unseen_states, Recovery, RecoveryJob, REJOIN_THRESHOLD,
};
use lgrhp_rhp::record::EpisodeRecord;
use lgrhp_rhp::{Ensemble, EpisodeConfig, Method, Predictor};
use lgrhp_terrain::file::TerrainFile;
use lgrhp_terrain::suite::GeneratorKind;

use clap::Args;

use crate::data_cmd::{default_cycles_for, training_terrains};
use crate::parse;
use crate::train_cmd::{load_datasets, train_and_save, TrainOpts};

/// The incremental training scheme (formulation §6, the paper's Table VI).
///
/// Iteration i = 1..K: (1) train oracle O_i on the initial data (DIR..., ground-truth rollouts
/// written by `lgrhp dataset generate`) and the recoveries of iterations 1..i-1; (2) run LG-RHP
/// with O_i on the training terrains that have a ground-truth rollout, and report its episodic
/// success (every cycle converged); (3) (i < K) from each failed episode take the states N cycles
/// before the failure (N in --before), re-plan from them with the ground truth (n = 4,
/// --recovery-cycles cycles), keep the recoveries in which every cycle converged, trimmed where
/// they rejoin the ground truth (85-feature distance <= --threshold), and add their points.
///
/// OUT/iter-<i>/oracle is O_i; OUT/iter-<i>/rollouts holds the LG-RHP records;
/// OUT/iter-<i>/recoveries the recoveries and their data set; OUT/table6.md, OUT/table6.svg and
/// OUT/incremental.json the summary. Every step is resumable: run the same command again.
#[derive(Args)]
#[command(arg_required_else_help = true)]
pub struct IncrementalArgs {
    /// The initial data: ground-truth rollout directories.
    #[arg(long, value_name = "DIR", num_args = 1.., required = true)]
    data: Vec<PathBuf>,
    /// The suite manifest (its training split).
    #[arg(long = "terrains", value_name = "MANIFEST")]
    manifest: String,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Iterations.
    #[arg(long, value_name = "K", default_value_t = 4, value_parser = at_least_1)]
    iterations: usize,
    /// Parallel episodes.
    #[arg(long, value_name = "J", default_value_t = 2, value_parser = parse::non_negative)]
    jobs: usize,
    /// Cycles before the failure (default 1,2 on moderate, 1,2,3 on large slopes).
    #[arg(long, value_name = "N,...", value_delimiter = ',', value_parser = cycles_before)]
    before: Option<Vec<usize>>,
    /// Earliest cycle a recovery may start from (default 1 moderate, 2 large).
    #[arg(long, value_name = "S", value_parser = parse::non_negative)]
    start_index: Option<usize>,
    /// Cycles of each recovery (default 10 moderate, 8 large).
    #[arg(long, value_name = "R", value_parser = at_least_1)]
    recovery_cycles: Option<usize>,
    /// Rejoin threshold on the feature distance.
    #[arg(long, value_name = "D", default_value_t = REJOIN_THRESHOLD, value_parser = parse::positive)]
    threshold: f64,
    /// LG-RHP episode length (default 30 moderate, 8 large).
    #[arg(long, value_name = "C", value_parser = parse::non_negative)]
    cycles: Option<usize>,
    /// LG-RHP timing slack (default by terrain, as for `episode`).
    #[arg(long, value_name = "E", value_parser = parse::positive)]
    slack: Option<f64>,
    /// Plan every recovery cycle (the authors'); by default a recovery stops where it rejoins the
    /// ground truth, since the cycles after that are trimmed away anyway.
    #[arg(long)]
    full_recoveries: bool,
    /// Train M oracles per iteration on the same points, seeds S..S+M-1 (S = --seed), and use
    /// their ensemble (predictions averaged) as O_i for the rollouts and the table (1: one oracle,
    /// the authors'); members 2..M are OUT/iter-<i>/oracle-<m>.
    #[arg(long, value_name = "M", default_value_t = 1, value_parser = members)]
    members: usize,
    /// With --members M > 1, also run LG-RHP with each member alone and report their episodic
    /// success beside the ensemble's (the seed's spread); M more rollout sets per iteration.
    #[arg(long)]
    score_members: bool,
    /// No progress lines.
    #[arg(long)]
    quiet: bool,
    #[command(flatten, next_help_heading = "Training options (as for `lgrhp train`)")]
    train: TrainOpts,
}

fn at_least_1(v: &str) -> Result<usize, String> {
    match parse::non_negative(v)? {
        0 => Err("at least 1".into()),
        n => Ok(n),
    }
}

fn cycles_before(v: &str) -> Result<usize, String> {
    match v.trim().parse::<usize>() {
        Ok(n) if n >= 1 => Ok(n),
        _ => Err("a list of cycle counts >= 1, e.g. 1,2".into()),
    }
}

fn members(v: &str) -> Result<usize, String> {
    match parse::non_negative(v)? {
        n if (1..=MAX_MEMBERS).contains(&n) => Ok(n),
        n => Err(format!(
            "between 1 and {MAX_MEMBERS} oracles per iteration, got {n}"
        )),
    }
}

struct Options {
    data: Vec<PathBuf>,
    manifest: String,
    out: PathBuf,
    iterations: usize,
    jobs: usize,
    before: Option<Vec<usize>>,
    start_index: Option<usize>,
    recovery_cycles: Option<usize>,
    threshold: f64,
    cycles: Option<usize>,
    slack: Option<f64>,
    full_recoveries: bool,
    members: usize,
    score_members: bool,
    quiet: bool,
    train: TrainConfig,
}

fn options(a: IncrementalArgs) -> Result<Options, String> {
    if a.score_members && a.members < 2 {
        return Err("--score-members needs --members M with M >= 2".into());
    }
    Ok(Options {
        train: a.train.config(),
        data: a.data,
        manifest: a.manifest,
        out: a.out,
        iterations: a.iterations,
        jobs: a.jobs.max(1),
        before: a.before,
        start_index: a.start_index,
        recovery_cycles: a.recovery_cycles,
        threshold: a.threshold,
        cycles: a.cycles,
        slack: a.slack,
        full_recoveries: a.full_recoveries,
        members: a.members,
        score_members: a.score_members,
        quiet: a.quiet,
    })
}

/// Upper bound of `--members` (each member is a training run and, scored, a rollout set).
const MAX_MEMBERS: usize = 16;

/// Directory of member m (1-based) of an iteration's oracle: `oracle` for the first, so that a
/// one-member run has the layout it always had.
fn member_dir(iter_dir: &Path, m: usize) -> PathBuf {
    if m == 1 {
        iter_dir.join("oracle")
    } else {
        iter_dir.join(format!("oracle-{m}"))
    }
}

/// One row of Table VI.
#[derive(serde::Serialize)]
struct IterationRow {
    iteration: usize,
    /// Points the oracle was trained on.
    points: usize,
    /// Mean over the members of their best validation loss.
    best_val_loss: Option<f64>,
    /// Oracles averaged into this iteration's (1: a single oracle).
    members: usize,
    /// Episodic success of each member alone (`--score-members`), in member order.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    member_success_pct: Vec<f64>,
    episodes: usize,
    completed: usize,
    success_pct: f64,
    cycles_converged: usize,
    cycles_planned: usize,
    /// Recoveries run after this iteration, those kept, and the points they added.
    recoveries: Option<usize>,
    recoveries_kept: Option<usize>,
    new_points: Option<usize>,
}

pub fn run(args: IncrementalArgs) -> Result<(), String> {
    let o = options(args)?;
    o.train.validate().map_err(|e| e.to_string())?;
    let (terrains, source, kind) = training_terrains(&o.manifest)?;
    let large = kind == GeneratorKind::LargeSlope;
    let before = o
        .before
        .clone()
        .unwrap_or(if large { vec![1, 2, 3] } else { vec![1, 2] });
    let start_index = o.start_index.unwrap_or(if large { 2 } else { 1 });
    let recovery_cycles = o.recovery_cycles.unwrap_or(if large { 8 } else { 10 });
    let cycles = o.cycles.unwrap_or(default_cycles_for(kind));

    // the ground truth: completed rollouts of the data directories, on this suite's terrains
    let parts = collect_parts(&o.data)?;
    let gt: BTreeMap<u64, Part> = parts
        .into_iter()
        .filter(|p| p.completed)
        .map(|p| (p.seed, p))
        .collect();
    let terrains: Vec<(u64, TerrainFile)> = terrains
        .into_iter()
        .filter(|(s, _)| gt.contains_key(s))
        .collect();
    if terrains.is_empty() {
        return Err(format!(
            "train incremental: no training terrain of {source} has a completed ground-truth rollout in the data directories"
        ));
    }
    let seed_of: BTreeMap<String, u64> =
        terrains.iter().map(|(s, t)| (t.name.clone(), *s)).collect();
    let (initial, mut sources) = load_datasets(&o.data)?;
    let recovery_config = lgrhp_rhp::dataset::ground_truth_config(4, recovery_cycles);
    std::fs::create_dir_all(&o.out).map_err(|e| format!("{}: {e}", o.out.display()))?;
    eprintln!(
        "train incremental: {} training terrains of {source} with ground truth, {} initial points, {} iterations",
        terrains.len(),
        initial.len(),
        o.iterations
    );

    let mut augmented: Vec<Dataset> = Vec::new();
    let mut rows: Vec<IterationRow> = Vec::new();
    for it in 1..=o.iterations {
        let dir = o.out.join(format!("iter-{it}"));
        // 1. the oracle of this iteration: one or several members, seeds S, S+1, ...
        let mut data = initial.clone();
        for d in &augmented {
            data.extend(d);
        }
        let (members, best_val_loss) = iteration_members(&o, it, &dir, &data, &sources)?;
        let oracle_name = members
            .iter()
            .map(|(d, _)| d.display().to_string())
            .collect::<Vec<_>>()
            .join(",");
        let oracle: Arc<dyn Predictor> = if members.len() == 1 {
            members[0].1.clone()
        } else {
            Arc::new(Ensemble(members.iter().map(|(_, p)| p.clone()).collect()))
        };

        // 2. LG-RHP on the training terrains
        let mut config = EpisodeConfig::long(1, cycles);
        config.method = Method::LgRhp {
            oracle: oracle_name,
            slack: o.slack,
        };
        config.preset = "data".into();
        let rollouts = dir.join("rollouts");
        let records = lg_rhp_rollouts(&terrains, &config, &oracle, &rollouts, o.jobs, o.quiet)?;
        let completed = records.iter().filter(|r| r.summary.completed).count();
        // each member alone, for the seed's spread
        let member_success_pct = if o.score_members {
            score_members(&o, it, &members, &config, &terrains, &dir)?
        } else {
            Vec::new()
        };
        let mut row = IterationRow {
            iteration: it,
            points: data.len(),
            best_val_loss,
            members: o.members,
            member_success_pct,
            episodes: records.len(),
            completed,
            success_pct: 100.0 * completed as f64 / records.len().max(1) as f64,
            cycles_converged: records.iter().map(|r| r.summary.converged_cycles).sum(),
            cycles_planned: records.iter().map(|r| r.cycles.len()).sum(),
            recoveries: None,
            recoveries_kept: None,
            new_points: None,
        };
        eprintln!(
            "iteration {it}: LG-RHP completed {completed}/{} training episodes ({:.1} %)",
            records.len(),
            row.success_pct
        );

        // 3. recoveries from the failures, for the next iteration
        if it < o.iterations {
            let failures = Failures {
                records: &records,
                seed_of: &seed_of,
                before: &before,
                start_index,
            };
            let set = recoveries_after(it, &o, &failures, &gt, &recovery_config, &dir, &mut row)?;
            sources.push(serde_json::json!({
                "dir": dir.join("recoveries").display().to_string(),
                "points": set.len(),
                "source": format!("recoveries after iteration {it}"),
            }));
            augmented.push(set);
        }
        rows.push(row);
        write_summary(&o, &source, &before, start_index, recovery_cycles, &rows)?;
    }
    let last = o.out.join(format!("iter-{}", o.iterations));
    eprintln!(
        "train incremental: final oracle {} ; table {}",
        (1..=o.members)
            .map(|m| member_dir(&last, m).display().to_string())
            .collect::<Vec<_>>()
            .join(","),
        o.out.join("table6.md").display()
    );
    Ok(())
}

/// Each member of an ensemble alone on the training terrains: its success %.
fn score_members(
    o: &Options,
    it: usize,
    members: &Members,
    config: &EpisodeConfig,
    terrains: &[(u64, TerrainFile)],
    dir: &Path,
) -> Result<Vec<f64>, String> {
    let mut pcts = Vec::new();
    for (m, (mdir, member)) in members.iter().enumerate() {
        let mut mc = config.clone();
        mc.method = Method::LgRhp {
            oracle: mdir.display().to_string(),
            slack: o.slack,
        };
        let out = dir.join(format!("rollouts-member-{}", m + 1));
        let recs = lg_rhp_rollouts(terrains, &mc, member, &out, o.jobs, o.quiet)?;
        let done = recs.iter().filter(|r| r.summary.completed).count();
        let pct = 100.0 * done as f64 / recs.len().max(1) as f64;
        eprintln!(
            "iteration {it}: member {} alone completed {done}/{} ({pct:.1} %)",
            m + 1,
            recs.len()
        );
        pcts.push(pct);
    }
    Ok(pcts)
}

/// An iteration's LG-RHP rollouts and where their unseen states are taken.
struct Failures<'a> {
    records: &'a [EpisodeRecord],
    seed_of: &'a BTreeMap<String, u64>,
    before: &'a [usize],
    start_index: usize,
}

/// Recoveries (ground-truth rollouts) from the states where iteration `it`'s LG-RHP left the
/// ground truth, written to `dir/recoveries`; their data points, counted in `row`.
fn recoveries_after(
    it: usize,
    o: &Options,
    f: &Failures<'_>,
    gt: &BTreeMap<u64, Part>,
    recovery_config: &EpisodeConfig,
    dir: &Path,
    row: &mut IterationRow,
) -> Result<Dataset, String> {
    let mut states = Vec::new();
    for r in f.records {
        let seed = f.seed_of[&r.terrain.name];
        states.extend(unseen_states(r, seed, f.before, f.start_index)?);
    }
    let rec_dir = dir.join("recoveries");
    let job = RecoveryJob {
        states: &states,
        gt,
        config: recovery_config.clone(),
        threshold: o.threshold,
        stop_at_rejoin: !o.full_recoveries,
        jobs: o.jobs,
        dir: rec_dir.clone(),
        quiet: o.quiet,
        cancel: None,
    };
    let recoveries = run_recoveries(&job)?;
    let set = recovery_dataset(&recoveries);
    write_recovery_set(&rec_dir, &set, &recoveries, f.before)?;
    row.recoveries = Some(recoveries.len());
    row.recoveries_kept = Some(recoveries.iter().filter(|r| r.completed).count());
    row.new_points = Some(set.len());
    eprintln!(
        "iteration {it}: {} recoveries, {} kept, {} new points",
        recoveries.len(),
        row.recoveries_kept.unwrap_or(0),
        set.len()
    );
    Ok(set)
}

/// An iteration's oracles: each member's directory and loaded network.
type Members = Vec<(PathBuf, Arc<dyn Predictor>)>;

/// The oracles of iteration `it` (member m in [`member_dir`], seed `--seed` + m − 1): trained on
/// `data`, or reused when a previous run left them (refused if trained with another seed); and
/// the mean of their best validation losses.
fn iteration_members(
    o: &Options,
    it: usize,
    dir: &Path,
    data: &Dataset,
    sources: &[serde_json::Value],
) -> Result<(Members, Option<f64>), String> {
    let mut members: Members = Vec::new();
    let mut val_losses = Vec::new();
    for m in 1..=o.members {
        let oracle_dir = member_dir(dir, m);
        let mut train = o.train.clone();
        train.seed = o.train.seed + (m as u64 - 1);
        let existing = oracle_dir
            .join("manifest.json")
            .exists()
            .then(|| Oracle::load(&oracle_dir).ok())
            .flatten();
        if let Some(e) = &existing {
            let was = e.config().train_config.seed;
            if was != train.seed {
                return Err(format!(
                    "{}: trained with seed {was}, but this run gives member {m} seed {} (--seed {} + {}); resume with the same --seed or use another --out",
                    oracle_dir.display(),
                    train.seed,
                    o.train.seed,
                    m - 1
                ));
            }
        }
        let (oracle, loss) = if let Some(e) = existing {
            eprintln!(
                "iteration {it}: oracle {} exists, reused",
                oracle_dir.display()
            );
            (e, read_best_val_loss(&oracle_dir))
        } else {
            eprintln!(
                "iteration {it}: training member {m}/{} (seed {}) on {} points",
                o.members,
                train.seed,
                data.len()
            );
            let report = train_and_save(data, sources.to_vec(), &train, &oracle_dir, o.quiet)?;
            let oracle =
                Oracle::load(&oracle_dir).map_err(|e| format!("{}: {e}", oracle_dir.display()))?;
            (oracle, Some(report.best_val_loss))
        };
        val_losses.extend(loss);
        members.push((oracle_dir, Arc::new(oracle)));
    }
    let best_val_loss = (val_losses.len() == o.members)
        .then(|| val_losses.iter().sum::<f64>() / val_losses.len() as f64);
    Ok((members, best_val_loss))
}

fn read_best_val_loss(dir: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("manifest.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v.get("best_val_loss").and_then(|x| x.as_f64())
}

/// LG-RHP on every terrain, reusing the records already written (resume).
fn lg_rhp_rollouts(
    terrains: &[(u64, TerrainFile)],
    config: &EpisodeConfig,
    oracle: &Arc<dyn Predictor>,
    dir: &Path,
    jobs: usize,
    quiet: bool,
) -> Result<Vec<EpisodeRecord>, String> {
    let method = config.method.name();
    let hash = lgrhp_rhp::record::config_hash(config);
    // records already written by this configuration are kept (resume); the rest are run
    let mut records: Vec<Option<EpisodeRecord>> = terrains
        .iter()
        .map(|(_, t)| {
            EpisodeRecord::read(&record_path(dir, &method, &t.name))
                .ok()
                .filter(|r| r.config_hash == hash && r.summary.cycles_requested == config.cycles)
        })
        .collect();
    let todo: Vec<usize> = (0..terrains.len())
        .filter(|&k| records[k].is_none())
        .collect();
    if !todo.is_empty() {
        let job = EvalJob {
            methods: vec![config.clone()],
            terrains: todo
                .iter()
                .map(|&k| (format!("seed {}", terrains[k].0), terrains[k].1.clone()))
                .collect(),
            jobs,
            out_dir: Some(dir.to_path_buf()),
            quiet,
            cancel: None,
            oracle: Some(oracle.clone()),
            ground_truth_fails: Vec::new(),
        };
        let out = run_eval(&job)?;
        for (&k, rec) in todo
            .iter()
            .zip(out.records.into_iter().next().unwrap_or_default())
        {
            records[k] = Some(rec);
        }
    }
    records
        .into_iter()
        .zip(terrains)
        .map(|(r, (_, t))| r.ok_or_else(|| format!("{}: no LG-RHP record", t.name)))
        .collect()
}

fn recovery_dataset(recoveries: &[Recovery]) -> Dataset {
    let mut set = Dataset::new();
    for r in recoveries.iter().filter(|r| r.completed) {
        for (x, y) in r.inputs.iter().zip(&r.outputs) {
            if let (Ok(x), Ok(y)) = (
                <[f64; 85]>::try_from(x.as_slice()),
                <[f64; 14]>::try_from(y.as_slice()),
            ) {
                set.push(&x, &y, r.seed);
            }
        }
    }
    set
}

fn write_recovery_set(
    dir: &Path,
    set: &Dataset,
    recoveries: &[Recovery],
    before: &[usize],
) -> Result<(), String> {
    if !set.is_empty() {
        set.save(&dir.join("data.safetensors"))
            .map_err(|e| e.to_string())?;
    }
    let kept: Vec<&Recovery> = recoveries.iter().filter(|r| r.completed).collect();
    let lengths: Vec<usize> = kept.iter().map(|r| r.inputs.len()).collect();
    write_json(
        &dir.join("manifest.json"),
        &serde_json::json!({
            "lgrhp_version": env!("CARGO_PKG_VERSION"),
            "source": "recoveries from LG-RHP failures (formulation §6)",
            "config_hash": recoveries.first().map(|r| r.config_hash.clone()),
            "before": before,
            "recoveries": recoveries.len(),
            "recoveries_kept": kept.len(),
            "points": set.len(),
            "kept_lengths": lengths,
        }),
    )
}

fn write_summary(
    o: &Options,
    source: &str,
    before: &[usize],
    start_index: usize,
    recovery_cycles: usize,
    rows: &[IterationRow],
) -> Result<(), String> {
    write_json(
        &o.out.join("incremental.json"),
        &serde_json::json!({
            "terrains": source,
            "data": o.data.iter().map(|d| d.display().to_string()).collect::<Vec<_>>(),
            "before": before,
            "start_index": start_index,
            "recovery_cycles": recovery_cycles,
            "threshold": o.threshold,
            "iterations": rows,
        }),
    )?;
    let mut md = String::from("# Incremental training (Table VI)\n\n");
    md.push_str(&format!(
        "Terrains: {source} (those with a ground-truth rollout). Recoveries from {} cycle(s) before each failure, {recovery_cycles} cycles of n = 4, trimmed at feature distance <= {}.\n\n",
        before.iter().map(|b| b.to_string()).collect::<Vec<_>>().join(", "),
        o.threshold
    ));
    let members = rows.iter().map(|r| r.members).max().unwrap_or(1);
    let scored = rows.iter().any(|r| !r.member_success_pct.is_empty());
    if members > 1 {
        md.push_str(&format!(
            "Each iteration's oracle is the ensemble (predictions averaged) of {members} oracles trained on the same points with seeds {}..{}; the validation MSE is their mean.{}\n\n",
            o.train.seed,
            o.train.seed + members as u64 - 1,
            if scored {
                " The last column is each member's episodic success alone."
            } else {
                ""
            }
        ));
    }
    md.push_str("| iteration | training points | best validation MSE | LG-RHP episodes completed | episodic success % | cycles converged | recoveries (kept) | new points |");
    md.push_str(if scored {
        " members alone: success % (mean) |\n|---|---|---|---|---|---|---|---|---|\n"
    } else {
        "\n|---|---|---|---|---|---|---|---|\n"
    });
    for r in rows {
        md.push_str(&format!(
            "| {} | {} | {} | {}/{} | {:.1} | {}/{} | {} | {} |",
            r.iteration,
            r.points,
            r.best_val_loss
                .map(|v| format!("{v:.3e}"))
                .unwrap_or_else(|| "-".into()),
            r.completed,
            r.episodes,
            r.success_pct,
            r.cycles_converged,
            r.cycles_planned,
            match (r.recoveries, r.recoveries_kept) {
                (Some(a), Some(k)) => format!("{a} ({k})"),
                _ => "-".into(),
            },
            r.new_points
                .map(|v| v.to_string())
                .unwrap_or_else(|| "-".into()),
        ));
        if scored {
            let v = &r.member_success_pct;
            md.push_str(&if v.is_empty() {
                " - |".to_string()
            } else {
                format!(
                    " {} ({:.1}) |",
                    v.iter()
                        .map(|x| format!("{x:.0}"))
                        .collect::<Vec<_>>()
                        .join(", "),
                    v.iter().sum::<f64>() / v.len() as f64
                )
            });
        }
        md.push('\n');
    }
    md.push_str("\n![Episodic success per iteration](table6.svg)\n");
    write_text(&o.out.join("table6.md"), &md)?;
    let mut chart = lgrhp_rhp::svg::Chart::new(
        "LG-RHP episodic success on the training terrains",
        "iteration",
        "episodes completed (%)",
        (0.5, rows.len() as f64 + 0.5),
        (0.0, 100.0),
    );
    for r in rows {
        chart.bar(
            r.iteration as f64,
            0.6,
            r.success_pct,
            lgrhp_rhp::svg::PALETTE[0],
            &format!(
                "iteration {}: {}/{} ({:.1} %), {} points",
                r.iteration, r.completed, r.episodes, r.success_pct, r.points
            ),
        );
        // the members side by side across the bar, so that equal values stay apart
        let k = r.member_success_pct.len();
        for (m, pct) in r.member_success_pct.iter().enumerate() {
            chart.marker(
                r.iteration as f64 + 0.4 * ((m as f64 + 0.5) / k as f64 - 0.5),
                *pct,
                lgrhp_rhp::svg::PALETTE[1],
                &format!(
                    "iteration {}, member {} alone: {pct:.1} %",
                    r.iteration,
                    m + 1
                ),
            );
        }
    }
    if members > 1 {
        chart.legend(
            &format!("ensemble of {members} oracles"),
            lgrhp_rhp::svg::PALETTE[0],
        );
        if scored {
            chart.legend("each member alone", lgrhp_rhp::svg::PALETTE[1]);
        }
    }
    write_text(&o.out.join("table6.svg"), &chart.render())
}
