//! `lgrhp tables`: the paper's Tables I–VI in one Markdown report, LG-RHP beside the baselines.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use clap::Args;
use lgrhp_rhp::eval::write_text;
use lgrhp_rhp::metrics::MethodMetrics;
use lgrhp_terrain::Split;

use crate::parse;
use crate::run_cmd::{eval_method, Common, EvalArgs, EvalMethod};

/// The paper's Tables I-VI as DIR/report.md, with plots.
///
/// `lgrhp eval` of the CS1 and CS2 validation terrains (DIR/cs1, DIR/cs2, each a full evaluation
/// report; --split test for the sealed test once every choice is frozen), whole-body tracking of
/// a sample of their episodes in MuJoCo (DIR/<suite>/tracking, docs/tracking.md), the budget
/// sweep, Table VI from `lgrhp train incremental` directories, and optionally one oracle for both
/// terrain kinds against the two separate ones (DIR/cs1-both, DIR/cs2-both). The `lg-rhp` rows are
/// lgrhp's LG-RHP (`lgrhp eval --method lg-rhp`); the authors' LG-RHP as published (`--authors`)
/// is evaluated beside it (DIR/cs1-authors, DIR/cs2-authors). A suite whose
/// DIR/<suite>/metrics.json exists is reused (delete it, or pass --rerun, to run it again).
#[derive(Args)]
#[command(arg_required_else_help = true)]
pub struct TablesArgs {
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Moderate suite (default terrains/cs1/manifest.json; `none` skips it).
    #[arg(long, value_name = "MANIFEST")]
    cs1: Option<String>,
    /// Large-slope suite (default terrains/cs2/manifest.json; `none` skips it).
    #[arg(long, value_name = "MANIFEST")]
    cs2: Option<String>,
    /// The manifests' split: validation (default), test (the sealed test: only once the choices
    /// are frozen), train or all.
    #[arg(long, value_name = "S", value_parser = split)]
    split: Option<Split>,
    /// Track in MuJoCo the first K episodes of each CS1 method (their first --track-cycles
    /// cycles) and every CS2 episode planned online (0: no tracking). Needs the viewer's Python
    /// (docs/viewer.md): --viewer-python PY, else $LGRHP_VIEWER_PYTHON, else
    /// target/viewer-venv/bin/python.
    #[arg(long, value_name = "K", default_value_t = 10, value_parser = count)]
    track: usize,
    /// CS1 cycles tracked per episode.
    #[arg(long, value_name = "C", default_value_t = 10, value_parser = count)]
    track_cycles: usize,
    /// The Python of the viewer's virtual environment.
    #[arg(long, value_name = "PY")]
    viewer_python: Option<PathBuf>,
    /// CS1's methods (long:2 is the paper's 1-step-PH baseline).
    #[arg(long, value_name = "M,...", value_delimiter = ',', default_value = "long:2,lg-rhp",
          value_parser = eval_method)]
    cs1_methods: Vec<EvalMethod>,
    /// CS2's methods (long:3 is the paper's 2-step-PH baseline).
    #[arg(long, value_name = "M,...", value_delimiter = ',', default_value = "long:3,lg-rhp",
          value_parser = eval_method)]
    cs2_methods: Vec<EvalMethod>,
    /// LG-RHP's oracle on CS1 (default: the shipped default).
    #[arg(long, value_name = "DIR")]
    oracle_cs1: Option<String>,
    /// LG-RHP's oracle on CS2 (default: the shipped default).
    #[arg(long, value_name = "DIR")]
    oracle_cs2: Option<String>,
    /// An oracle trained on both kinds, evaluated on both suites.
    #[arg(long, value_name = "DIR")]
    oracle_both: Option<String>,
    /// A `train incremental` output for Table VI (CS1).
    #[arg(long, value_name = "DIR")]
    incremental_cs1: Option<PathBuf>,
    /// The same for CS2.
    #[arg(long, value_name = "DIR")]
    incremental_cs2: Option<PathBuf>,
    /// Worker threads (default: the machine's cores).
    #[arg(long, value_name = "J", value_parser = parse::non_negative)]
    jobs: Option<usize>,
    /// Only the first K terrains of each suite (a quick look).
    #[arg(long, value_name = "K", value_parser = parse::non_negative)]
    limit: Option<usize>,
    /// Cycles per episode (default: each suite's).
    #[arg(long, value_name = "C", value_parser = parse::non_negative)]
    cycles: Option<usize>,
    /// Also the authors' LG-RHP with terminal viability TAU (beyond the authors, see `lgrhp
    /// episode --help`), as extra rows of every table (DIR/cs1-viability, DIR/cs2-viability):
    /// lgrhp's options one by one.
    #[arg(long, value_name = "TAU", value_parser = parse::viability)]
    viability: Option<f64>,
    /// With --viability: that LG-RHP keeps the phase limits too.
    #[arg(long, requires = "viability")]
    phase_limits: bool,
    /// With --viability: one more LG-RHP variant, that one with the look-ahead and the long-nN
    /// rescue of dead ends (`lgrhp episode --help`), as extra rows (DIR/cs1-rescue,
    /// DIR/cs2-rescue).
    #[arg(long, value_name = "N", requires = "viability", value_parser = parse::rescue)]
    rescue: Option<usize>,
    /// The rescue's horizon on CS2 (default: N); with M >= 3 the cycle after a rescue follows
    /// the rescue's second step.
    #[arg(long, value_name = "M", requires = "viability", value_parser = parse::rescue)]
    rescue_cs2: Option<usize>,
    /// With --viability: each of those LG-RHP variants once more with the anytime stop at the
    /// budget (`lgrhp episode --help`), as extra rows (DIR/<suite>-viability-deadline,
    /// DIR/<suite>-rescue-deadline).
    #[arg(long, requires = "viability")]
    deadline: bool,
    /// Run every evaluation again.
    #[arg(long)]
    rerun: bool,
}

fn split(v: &str) -> Result<Split, String> {
    v.parse()
}

fn count(v: &str) -> Result<usize, String> {
    v.parse().map_err(|_| format!("`{v}` is not a count"))
}

/// The paper's figures: (table, method, columns).
const PAPER_I: [(&str, [f64; 4]); 2] = [
    ("LG-RHP", [99.05, 98.63, 0.42, 0.95]),
    ("Baseline (1-step PH)", [99.9, 51.21, 48.69, 0.1]),
];
const PAPER_IV: [(&str, [f64; 4]); 2] = [
    ("LG-RHP", [95.99, 95.0, 0.99, 4.01]),
    ("Baseline (2-step PH)", [99.5, 7.99, 91.51, 0.5]),
];
const PAPER_V: [(&str, [f64; 3]); 2] = [
    ("LG-RHP", [76.1, 3.8, 20.1]),
    ("Baseline (2-step PH)", [0.0, 98.4, 1.6]),
];

/// The label of the authors' LG-RHP's rows (`--authors`).
const AUTHORS_ROW: &str = "lg-rhp, as published";

struct Suite {
    name: &'static str,
    manifest: String,
    methods: Vec<EvalMethod>,
    oracle: Option<String>,
}

/// The options of `lgrhp tables`, with the suites resolved.
struct Opts {
    root: PathBuf,
    cs1: Suite,
    cs2: Suite,
    a: TablesArgs,
}

impl Opts {
    fn new(a: TablesArgs) -> Result<Opts, String> {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let suite = |name, manifest: &Option<String>, methods: &[EvalMethod], oracle| {
            let mut manifest = manifest.clone().unwrap_or_else(|| {
                root.join(format!("terrains/{name}/manifest.json"))
                    .display()
                    .to_string()
            });
            if let (Some(sp), false) = (a.split, manifest == "none") {
                manifest = format!("{manifest}#{sp}");
            }
            Suite {
                name,
                manifest,
                methods: methods.to_vec(),
                oracle,
            }
        };
        let cs1 = suite("cs1", &a.cs1, &a.cs1_methods, a.oracle_cs1.clone());
        let cs2 = suite("cs2", &a.cs2, &a.cs2_methods, a.oracle_cs2.clone());
        for d in [&a.incremental_cs1, &a.incremental_cs2]
            .into_iter()
            .flatten()
        {
            if !d.join("incremental.json").exists() {
                return Err(format!(
                    "{}: no incremental.json (an output directory of lgrhp train incremental)",
                    d.display()
                ));
            }
        }
        Ok(Opts { root, cs1, cs2, a })
    }

    /// The `lgrhp eval` runs of the report: per suite its methods, the authors' LG-RHP beside
    /// lgrhp's, the variants asked for and the oracle trained on both suites.
    fn runs(&self) -> Vec<Run> {
        let mut runs = Vec::new();
        for s in [&self.cs1, &self.cs2] {
            if s.manifest == "none" {
                continue;
            }
            let common = Common {
                oracle: s.oracle.clone(),
                ..Common::default()
            };
            let run = |name: String, methods: &[EvalMethod], common: Common, rows_of| Run {
                name,
                manifest: s.manifest.clone(),
                methods: methods.to_vec(),
                common,
                rows_of,
            };
            runs.push(run(s.name.into(), &s.methods, common.clone(), None));
            if s.methods.contains(&EvalMethod::LgRhp) {
                // the authors' LG-RHP, as published, beside lgrhp's
                let authors = Common {
                    authors: true,
                    ..common.clone()
                };
                runs.push(run(
                    format!("{}-authors", s.name),
                    &[EvalMethod::LgRhp],
                    authors,
                    Some((s.name.to_string(), AUTHORS_ROW.into())),
                ));
            }
            if let Some(tau) = self.a.viability {
                runs.extend(self.variant_runs(s, &common, tau));
            }
            if let Some(b) = &self.a.oracle_both {
                let both = Common {
                    oracle: Some(b.clone()),
                    ..common
                };
                runs.push(run(
                    format!("{}-both", s.name),
                    &[EvalMethod::LgRhp],
                    both,
                    None,
                ));
            }
        }
        runs
    }

    /// Variants of the authors' LG-RHP with viability τ, each naming what it adds.
    fn variant_runs(&self, s: &Suite, common: &Common, tau: f64) -> Vec<Run> {
        let base = Common {
            authors: true,
            viability: Some(tau),
            phase_limits: self.a.phase_limits,
            ..common.clone()
        };
        let mut label = format!("{AUTHORS_ROW} + viability {tau} s");
        if self.a.phase_limits {
            label.push_str(" + phase limits");
        }
        let run = |name: &str, common: Common, label: String| Run {
            name: format!("{}-{name}", s.name),
            manifest: s.manifest.clone(),
            methods: vec![EvalMethod::LgRhp],
            common,
            rows_of: Some((s.name.to_string(), label)),
        };
        let mut runs = vec![run("viability", base.clone(), label.clone())];
        let k = match s.name {
            "cs2" => self.a.rescue_cs2.or(self.a.rescue),
            _ => self.a.rescue,
        };
        if let Some(k) = k {
            let rescue = Common {
                rescue: Some(k),
                ..base
            };
            runs.push(run("rescue", rescue, format!("{label} + rescue n{k}")));
        }
        if self.a.deadline {
            // the same variants with the anytime stop at the budget
            let deadline: Vec<Run> = runs
                .iter()
                .map(|r| Run {
                    name: format!("{}-deadline", r.name),
                    manifest: r.manifest.clone(),
                    methods: r.methods.clone(),
                    common: Common {
                        deadline: true,
                        ..r.common.clone()
                    },
                    rows_of: r
                        .rows_of
                        .as_ref()
                        .map(|(suite, l)| (suite.clone(), format!("{l} + deadline"))),
                })
                .collect();
            runs.extend(deadline);
        }
        runs
    }

    /// The metrics of one run: evaluated now, or read back from an earlier run unless `--rerun`.
    fn metrics(&self, r: &Run) -> Result<Vec<MethodMetrics>, String> {
        let dir = self.a.out.join(&r.name);
        if self.a.rerun || !dir.join("metrics.json").exists() {
            let eval = EvalArgs {
                terrains: r.manifest.clone(),
                methods: r.methods.clone(),
                lookaheads: Vec::new(),
                cycles: self.a.cycles,
                limit: self.a.limit,
                jobs: self.a.jobs,
                out: dir.clone(),
                title: Some(format!("lgrhp tables: {}", r.name)),
                common: r.common.clone(),
            };
            let command = eval.command_line();
            eprintln!("tables: {}: {command}", r.name);
            crate::run_cmd::eval(&eval, command)?;
        } else {
            eprintln!(
                "tables: {}: reusing {}",
                r.name,
                dir.join("metrics.json").display()
            );
        }
        let text = std::fs::read_to_string(dir.join("metrics.json"))
            .map_err(|e| format!("{}: {e}", dir.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}/metrics.json: {e}", dir.display()))
    }
}

pub fn run(args: TablesArgs) -> Result<(), String> {
    let o = Opts::new(args)?;
    let split_name = o.a.split.unwrap_or(Split::Validation).to_string();
    // fail before hours of evaluation, not after
    let python = if o.a.track > 0 {
        Some(viewer_python(o.a.viewer_python.clone(), &o.root)?)
    } else {
        None
    };
    let runs = o.runs();
    let mut results: Vec<(String, Vec<MethodMetrics>)> = Vec::new();
    for r in &runs {
        let mut m = o.metrics(r)?;
        match &r.rows_of {
            // a variant of a suite's method: extra rows of that suite's tables
            Some((suite, label)) => {
                for x in &mut m {
                    x.method = label.clone();
                }
                match results.iter_mut().find(|(n, _)| n == suite) {
                    Some((_, ms)) => ms.extend(m),
                    None => results.push((suite.clone(), m)),
                }
            }
            None => results.push((r.name.clone(), m)),
        }
    }
    let a = &o.a;
    let out = &a.out;
    let evaluated: Vec<&str> = runs.iter().map(|r| r.name.as_str()).collect();
    let tracking = match &python {
        Some(py) => track_suites(py, out, &evaluated, a.track, a.track_cycles, a.rerun)?,
        None => Vec::new(),
    };
    let mut md = report(
        &results,
        a.incremental_cs1.as_deref(),
        a.incremental_cs2.as_deref(),
        &a.oracle_both,
        &split_name,
    )?;
    tracking_section(&mut md, &tracking);
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    for ((kind, _), dir) in PAPER_TABLE6
        .iter()
        .zip([&a.incremental_cs1, &a.incremental_cs2])
    {
        if let Some(svg) = dir
            .as_ref()
            .map(|d| d.join("table6.svg"))
            .filter(|p| p.exists())
        {
            let to = out.join(table6_plot(kind));
            std::fs::copy(&svg, &to)
                .map_err(|e| format!("{} -> {}: {e}", svg.display(), to.display()))?;
        }
    }
    write_text(&out.join("report.md"), &md)?;
    eprintln!("tables: {}", out.join("report.md").display());
    Ok(())
}

/// The viewer's Python: the one given, `$LGRHP_VIEWER_PYTHON`, or `target/viewer-venv/bin/python`;
/// it must import the tracker.
fn viewer_python(given: Option<PathBuf>, root: &Path) -> Result<PathBuf, String> {
    let py = given
        .or_else(|| std::env::var_os("LGRHP_VIEWER_PYTHON").map(PathBuf::from))
        .unwrap_or_else(|| root.join("target/viewer-venv/bin/python"));
    let ok = std::process::Command::new(&py)
        .args(["-c", "import lgrhp_viewer.track.eval, mujoco"])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if ok {
        Ok(py)
    } else {
        Err(format!(
            "tables: whole-body tracking needs the viewer's Python with MuJoCo, and {} does not import lgrhp_viewer.track: \
             python3 -m venv target/viewer-venv && target/viewer-venv/bin/pip install -e viewer (docs/viewer.md), \
             or --viewer-python PY, or --track 0 to leave tracking out",
            py.display()
        ))
    }
}

/// Tracks each evaluated suite (CS1: the first `track` episodes of each method over
/// `track_cycles` cycles; CS2: every episode planned online), reusing a suite's tracking unless
/// `rerun`; the suites' tracking.json.
fn track_suites(
    py: &Path,
    out: &Path,
    evaluated: &[&str],
    track: usize,
    track_cycles: usize,
    rerun: bool,
) -> Result<Vec<(String, serde_json::Value)>, String> {
    let mut tracking = Vec::new();
    for (suite, sample, cycles, successes) in [
        ("cs1", track, Some(track_cycles), false),
        ("cs2", usize::MAX, None, true),
    ] {
        if !evaluated.contains(&suite) {
            continue;
        }
        let dir = out.join(suite);
        let json = dir.join("tracking/tracking.json");
        if rerun || !json.exists() {
            run_tracking(py, &dir, sample, cycles, successes)?;
        } else {
            eprintln!("tables: {suite}: reusing {}", json.display());
        }
        tracking.push((suite.to_string(), read_json(&json)?));
    }
    Ok(tracking)
}

/// `python -m lgrhp_viewer.track.eval DIR ...`: writes DIR/tracking/tracking.{json,md}.
fn run_tracking(
    py: &Path,
    dir: &Path,
    sample: usize,
    cycles: Option<usize>,
    successes: bool,
) -> Result<(), String> {
    let mut c = std::process::Command::new(py);
    c.args(["-m", "lgrhp_viewer.track.eval"]).arg(dir).args([
        "--sample",
        &sample.min(1_000_000).to_string(),
        "--progress",
    ]);
    if let Some(n) = cycles {
        c.args(["--cycles", &n.to_string()]);
    }
    if successes {
        c.arg("--successes");
    }
    eprintln!("tables: tracking {}: {c:?}", dir.display());
    let status = c
        .status()
        .map_err(|e| format!("tables: cannot run {}: {e}", py.display()))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!(
            "tables: tracking {} failed ({status}); its output is above",
            dir.display()
        ))
    }
}

fn read_json(path: &Path) -> Result<serde_json::Value, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

/// The tracking summaries, a table per suite, beside the planning tables.
fn tracking_section(s: &mut String, tracking: &[(String, serde_json::Value)]) {
    if tracking.is_empty() {
        return;
    }
    let _ = writeln!(
        s,
        "\n## Whole-body tracking (Talos in MuJoCo)\n\n\
         The executed plans tracked by a whole-body inverse-dynamics QP at 500 Hz (docs/tracking.md): \
         on CS1 the first episodes of each method over their first cycles, on CS2 every episode planned online. \
         *Online but fell*: the planner completed the episode with every cycle online, and the robot fell.\n"
    );
    let cm = |v: &serde_json::Value| v.as_f64().map_or("—".into(), |x| f(100.0 * x, 2));
    for (suite, doc) in tracking {
        let cycles = doc["cycles"]
            .as_u64()
            .map_or("all".into(), |c| c.to_string());
        let _ = writeln!(
            s,
            "{} ([table]({suite}/tracking/tracking.md), cycles per episode: {cycles}):\n\n\
             | method | episodes | planned online | passed | falls | online but fell | mean CoM RMS (cm) | worst CoM max (cm) | worst slip (cm) | mean torque sat. (%) |\n\
             |---|---|---|---|---|---|---|---|---|---|",
            suite.to_uppercase()
        );
        if let Some(methods) = doc["summary"].as_object() {
            for (m, v) in methods {
                let _ = writeln!(
                    s,
                    "| {m} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    v["episodes"],
                    v["planned_online"],
                    v["passed"],
                    v["falls"],
                    v["online_but_fell"],
                    cm(&v["com_rms_mean_m"]),
                    cm(&v["com_max_worst_m"]),
                    cm(&v["slip_max_worst_m"]),
                    cm(&v["torque_saturation_mean"]),
                );
            }
        }
        let _ = writeln!(s);
    }
}

/// The paper's Table VI by suite: episodic success after incremental-training iterations 1–5 (%).
const PAPER_TABLE6: [(&str, [f64; 5]); 2] = [
    ("CS1", [67.2, 76.2, 80.3, 81.8, 82.1]),
    ("CS2", [71.5, 75.3, 79.5, 80.4, 81.0]),
];

/// The report's copy of a `train incremental` directory's plot.
fn table6_plot(kind: &str) -> String {
    format!("table6-{}.svg", kind.to_lowercase())
}

/// One `lgrhp eval` run of the report.
struct Run {
    name: String,
    manifest: String,
    methods: Vec<EvalMethod>,
    /// The oracle and LG-RHP variant.
    common: Common,
    /// Rows of another suite's tables, under this method label, instead of a suite of its own.
    rows_of: Option<(String, String)>,
}

fn f(v: f64, digits: usize) -> String {
    if v.is_finite() {
        format!("{v:.digits$}")
    } else {
        "n/a".into()
    }
}

fn cycle_table(s: &mut String, ms: &[MethodMetrics], paper: &[(&str, [f64; 4])]) {
    let _ = writeln!(s, "| method | attempted | offline % | online % | time out % | fail % |\n|---|---|---|---|---|---|");
    for (name, v) in paper {
        let _ = writeln!(
            s,
            "| paper: {name} | | {} | {} | {} | {} |",
            v[0], v[1], v[2], v[3]
        );
    }
    for m in ms {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            m.method,
            m.attempted,
            f(m.offline_pct, 2),
            f(m.online_pct, 2),
            f(m.time_out_pct, 2),
            f(m.fail_pct, 2)
        );
    }
}

fn report(
    results: &[(String, Vec<MethodMetrics>)],
    inc1: Option<&Path>,
    inc2: Option<&Path>,
    both: &Option<String>,
    split: &str,
) -> Result<String, String> {
    let get = |k: &str| {
        results
            .iter()
            .find(|(n, _)| *n == k)
            .map(|(_, m)| m.as_slice())
    };
    let mut s = String::from("# lgrhp: the paper's Tables I–VI\n\n");
    let _ = writeln!(s, "Run: {}\n", crate::provenance::line());
    let _ = writeln!(
        s,
        "Terrains: the suites' {split} split{}. The paper's budget (motion duration of the previous cycle), cycles 0 and 1 not scored. \
         Each suite's full report (plots, Fig. 5 time bars, per-status failures) is in its directory: [cs1](cs1/report.md), [cs2](cs2/report.md).\n",
        if split == "test" {
            " (sealed: evaluated once the choices were frozen)"
        } else {
            " (where the choices are made; the sealed test split is `--split test`)"
        }
    );
    let _ = writeln!(
        s,
        "The rows `lg-rhp` are lgrhp's LG-RHP (`lgrhp eval --method lg-rhp`: the authors' with terminal viability 0.28 s, the phase limits and the look-ahead rescue, n = 2 on CS1 and n = 3 on CS2; docs/oracle.md). \
         The rows `{AUTHORS_ROW}` are the authors' LG-RHP as the paper describes it (`--method lg-rhp --authors`), and `{AUTHORS_ROW} + ...` add lgrhp's options to it one by one.\n"
    );
    if let Some(ms) = get("cs1") {
        cs1_tables(&mut s, ms, get("cs2").unwrap_or(&[]));
    }
    if let Some(ms) = get("cs2") {
        cs2_tables(&mut s, ms);
        lgrhp_rhp::report::population_section(&mut s, ms, "###");
    }
    let _ = writeln!(
        s,
        "\n## Table VI: incremental training, episodic success on the training terrains\n"
    );
    let papers: Vec<String> = PAPER_TABLE6
        .iter()
        .map(|(kind, v)| {
            let v: Vec<String> = v.iter().map(|x| f(*x, 1)).collect();
            format!("{kind} {} %", v.join(", "))
        })
        .collect();
    let _ = writeln!(s, "Paper: {} (iterations 1–5).\n", papers.join("; "));
    let mut any = false;
    for (&(kind, ref paper), dir) in PAPER_TABLE6.iter().zip([inc1, inc2]) {
        if let Some(dir) = dir {
            table6_rows(&mut s, kind, paper, dir)?;
            any = true;
        }
    }
    if !any {
        let _ = writeln!(
            s,
            "(no --incremental-cs1/--incremental-cs2 directory given)"
        );
    }
    budget_sweep_section(&mut s, results);
    if let Some(b) = both {
        both_kinds_section(&mut s, b, get);
    }
    Ok(s)
}

/// Tables I–III: CS1's cycle-wise success, computation time against budget (both suites), CS1's
/// consecutive online cycles.
fn cs1_tables(s: &mut String, ms: &[MethodMetrics], cs2: &[MethodMetrics]) {
    let _ = writeln!(s, "## Table I: cycle-wise success, CS1 (moderate slopes)\n");
    cycle_table(s, ms, &PAPER_I);
    let _ = writeln!(
        s,
        "\n## Table II: computation time against budget, online cycles\n"
    );
    let _ = writeln!(s, "| suite | method | computation (s) | budget (s) | share of the budget |\n|---|---|---|---|---|");
    let _ = writeln!(
        s,
        "| CS1 | paper: LG-RHP | 0.37 ± 0.19 | 1.97 ± 0.23 | 19 % |"
    );
    let _ = writeln!(
        s,
        "| CS2 | paper: LG-RHP | 0.36 ± 0.23 | 2.01 ± 0.48 | 18 % |"
    );
    for (suite, key) in [("CS1", "cs1"), ("CS2", "cs2")] {
        for m in if key == "cs1" { ms } else { cs2 } {
            let (c, b) = (&m.online_compute_s, &m.online_budget_s);
            let _ = writeln!(
                s,
                "| {suite} | {} | {} ± {} | {} ± {} | {} % |",
                m.method,
                f(c.mean, 3),
                f(c.std, 3),
                f(b.mean, 3),
                f(b.std, 3),
                f(100.0 * c.mean / b.mean, 1)
            );
        }
    }
    let _ = writeln!(
        s,
        "\n## Table III: consecutive online cycles from cycle 2 (95 % CI, max 28), CS1\n"
    );
    let _ = writeln!(s, "| method | episodes | mean ± CI |\n|---|---|---|");
    let _ = writeln!(
        s,
        "| paper: LG-RHP | | 23.5 ± 2.0 |\n| paper: Baseline (1-step PH) | | 0.6 ± 0.3 |"
    );
    for m in ms {
        let _ = writeln!(
            s,
            "| {} | {} | {} ± {} |",
            m.method,
            m.consecutive_online_episodes,
            f(m.consecutive_online_mean, 2),
            f(m.consecutive_online_ci95, 2)
        );
    }
}

/// Tables IV and V: CS2's cycle-wise and episodic success.
fn cs2_tables(s: &mut String, ms: &[MethodMetrics]) {
    let _ = writeln!(s, "\n## Table IV: cycle-wise success, CS2 (large slope)\n");
    cycle_table(s, ms, &PAPER_IV);
    let _ = writeln!(s, "\n## Table V: episodic success, CS2\n");
    let _ = writeln!(
        s,
        "| method | episodes | success % | time out % | fail % |\n|---|---|---|---|---|"
    );
    for (name, v) in PAPER_V {
        let _ = writeln!(s, "| paper: {name} | | {} | {} | {} |", v[0], v[1], v[2]);
    }
    for m in ms {
        // no episode counted: n/a, not 0 %
        let c = if m.episodic_counted == 0 {
            f64::NAN
        } else {
            m.episodic_counted as f64
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            m.method,
            m.episodic_counted,
            f(100.0 * m.episodic_success as f64 / c, 1),
            f(100.0 * m.episodic_time_out as f64 / c, 1),
            f(100.0 * m.episodic_fail as f64 / c, 1)
        );
    }
}

/// Table VI of one `lgrhp train incremental` directory.
fn table6_rows(s: &mut String, kind: &str, paper: &[f64], dir: &Path) -> Result<(), String> {
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("incremental.json"))
            .map_err(|e| format!("{}: {e}", dir.display()))?,
    )
    .map_err(|e| format!("{}/incremental.json: {e}", dir.display()))?;
    let rows: Vec<&serde_json::Value> = v["iterations"].as_array().into_iter().flatten().collect();
    let members = rows
        .iter()
        .filter_map(|r| r["members"].as_u64())
        .max()
        .unwrap_or(1);
    let scored = rows.iter().any(|r| {
        r["member_success_pct"]
            .as_array()
            .is_some_and(|a| !a.is_empty())
    });
    let _ = writeln!(s, "{kind} ({}):\n", dir.display());
    if members > 1 {
        let _ = writeln!(
            s,
            "Each iteration's oracle is the ensemble of {members} oracles trained on the same points with consecutive seeds.\n"
        );
    }
    let _ = writeln!(
        s,
        "| iteration | training points | episodes completed | success % | paper % |{}\n|---|---|---|---|---|{}",
        if scored { " members alone: mean % (min–max) |" } else { "" },
        if scored { "---|" } else { "" }
    );
    for r in rows {
        let paper_pct = r["iteration"]
            .as_u64()
            .and_then(|i| paper.get((i as usize).checked_sub(1)?))
            .map(|x| f(*x, 1))
            .unwrap_or_default();
        let spread = if scored {
            let v: Vec<f64> = r["member_success_pct"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(|x| x.as_f64())
                .collect();
            if v.is_empty() {
                " – |".to_string()
            } else {
                let (lo, hi) = v
                    .iter()
                    .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                        (a.min(*x), b.max(*x))
                    });
                format!(
                    " {} ({}–{}) |",
                    f(v.iter().sum::<f64>() / v.len() as f64, 1),
                    f(lo, 0),
                    f(hi, 0)
                )
            }
        } else {
            String::new()
        };
        let _ = writeln!(
            s,
            "| {} | {} | {}/{} | {} | {paper_pct} |{spread}",
            r["iteration"],
            r["points"],
            r["completed"],
            r["episodes"],
            r["success_pct"]
                .as_f64()
                .map(|x| f(x, 1))
                .unwrap_or_default()
        );
    }
    if dir.join("table6.svg").exists() {
        let _ = writeln!(s, "\n![Table VI, {kind}]({})", table6_plot(kind));
    }
    let _ = writeln!(s);
    Ok(())
}

/// Online % with every budget scaled.
fn budget_sweep_section(s: &mut String, results: &[(String, Vec<MethodMetrics>)]) {
    let _ = writeln!(s, "\n## Budget sweep: online % with every budget × s\n");
    let _ = writeln!(s, "| suite | method | smallest s with ≥ 95 % online | online % at s = 1, 0.5, 0.25, 0.2, 0.15, 0.1, 0.05, 0.02 |\n|---|---|---|---|");
    for (key, ms) in results {
        for m in ms {
            let sweep: Vec<String> = m.budget_sweep.iter().map(|(_, v)| f(*v, 1)).collect();
            let _ = writeln!(
                s,
                "| {key} | {}{} | {} | {} |",
                m.method,
                lgrhp_rhp::report::post_hoc_mark(m),
                m.min_budget_scale_95
                    .map(|v| f(v, 3))
                    .unwrap_or_else(|| "none".into()),
                sweep.join(", ")
            );
        }
    }
    if results
        .iter()
        .any(|(_, ms)| ms.iter().any(|m| m.budget_sweep_post_hoc))
    {
        let _ = writeln!(s, "\n{}", lgrhp_rhp::report::POST_HOC_NOTE);
    }
    let _ = writeln!(
        s,
        "\nPlots: [CS1](cs1/budget_sweep.svg), [CS2](cs2/budget_sweep.svg)."
    );
}

/// One oracle for both terrain kinds against the separate ones.
fn both_kinds_section<'a>(
    s: &mut String,
    b: &str,
    get: impl Fn(&str) -> Option<&'a [MethodMetrics]>,
) {
    let _ = writeln!(
        s,
        "\n## One oracle for both terrain kinds ({b}) against the separate ones (lgrhp's LG-RHP)\n"
    );
    let _ = writeln!(
        s,
        "| suite | oracle | offline % | online % | episodes completed |\n|---|---|---|---|---|"
    );
    for (suite, sep, comb) in [("CS1", "cs1", "cs1-both"), ("CS2", "cs2", "cs2-both")] {
        for (label, key) in [("separate", sep), ("both kinds", comb)] {
            if let Some(m) = get(key).and_then(|ms| ms.iter().find(|m| m.method == "lg-rhp")) {
                let _ = writeln!(
                    s,
                    "| {suite} | {label} | {} | {} | {}/{} |",
                    f(m.offline_pct, 2),
                    f(m.online_pct, 2),
                    m.episodes_completed,
                    m.episodes
                );
            }
        }
    }
}
