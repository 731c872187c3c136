//! `lgrhp episode` and `lgrhp eval`: receding-horizon walks and the evaluation harness.

use std::path::PathBuf;
use std::sync::Arc;

use clap::{Args, Parser, ValueEnum};
use lgrhp_rhp::eval::{run_eval, write_json_compact, EvalJob};
use lgrhp_rhp::metrics::MethodMetrics;
use lgrhp_rhp::report::{write_report, ReportContext};
use lgrhp_rhp::{Episode, EpisodeConfig, LgRhpVariant, Method, Predictor, WarmStart};
use lgrhp_terrain::file::{load_terrains, Manifest, TerrainFile};

use crate::parse;

/// The options `episode`, `eval` and `tables`' evaluations share: the budget, the warm start, the
/// solver, and LG-RHP's oracle and variant.
#[derive(Args, Clone, Debug)]
pub struct Common {
    /// Budget of cycle r = S x the motion duration of cycle r-1.
    #[arg(long, value_name = "S", default_value_t = 1.0, value_parser = parse::positive)]
    pub budget_scale: f64,
    /// Warm start: two-back (the authors', the long horizons' default) uses cycle r-2's plan;
    /// guided (LG-RHP's default) bends that plan to start at the state and end at the local
    /// objective, with the predicted landing and durations; shift (n >= 2) advances cycle r-1's
    /// plan; cold starts from the deterministic guess.
    #[arg(long, value_name = "WARM", value_parser = parse::warm)]
    pub warm: Option<WarmStart>,
    /// No cold re-solve when a warm-started cycle fails.
    #[arg(long)]
    pub no_fallback: bool,
    /// Friction model: pyramid (the authors' outer one), inscribed or cone.
    #[arg(long, value_name = "MODEL", default_value = "pyramid", value_parser = parse::friction_name)]
    pub friction: String,
    /// The friction coefficient to plan with, in (0, 1] (default 0.3, the formulation's); below
    /// it, a safety margin on the terrain's friction: e.g. 0.27 keeps every corner within 90 % of
    /// what the terrain offers. Every plan is checked with it; the record's config carries it.
    #[arg(long, value_parser = parse::mu)]
    pub mu: Option<f64>,
    /// Solver preset: realtime, offline or data.
    #[arg(long, default_value = "realtime", value_parser = parse::preset_name)]
    pub preset: String,
    /// Solver settings over the preset: a JSON object of SqpSettings fields (docs/solver.md),
    /// e.g. {"max_iterations": 50}; kept in the record's config. LG-RHP on a patch steeper than
    /// 15 deg uses a nonmonotone line search (nonmonotone_window 8) unless this sets one.
    #[arg(long, value_name = "FILE")]
    pub settings: Option<PathBuf>,
    /// No per-cycle lines (episode) or progress bar (eval).
    #[arg(long)]
    pub quiet: bool,
    /// LG-RHP's oracle (default: the shipped oracles/default, with oracles/large-slope on large
    /// slopes); DIR1,DIR2,... averages the predictions of several oracles (an ensemble).
    #[arg(long, value_name = "MODEL_DIR")]
    pub oracle: Option<String>,
    /// LG-RHP timing slack: durations within (1 +- E) x predicted (default 0.6 on moderate
    /// terrain, 0.15 with a patch steeper than 15 deg).
    #[arg(long, value_name = "E", value_parser = parse::slack)]
    pub slack: Option<f64>,
    /// LG-RHP as the authors published it: none of --phase-limits, --viability and --rescue
    /// unless given. Without it, `--method lg-rhp` is lgrhp's LG-RHP: terminal viability 0.28 s,
    /// the phase limits and the rescue (n = 3 on a terrain with a patch steeper than 15 deg, else
    /// 2), each beyond the authors and each measured to help (docs/oracle.md).
    #[arg(long)]
    pub authors: bool,
    /// LG-RHP: keep every phase within the long horizon's limits (double support 0.05-0.5 s,
    /// swing 0.7-1.2 s).
    #[arg(long, overrides_with = "no_phase_limits")]
    pub phase_limits: bool,
    /// LG-RHP: drop the phase limits (as the authors did).
    #[arg(long, overrides_with = "phase_limits")]
    pub no_phase_limits: bool,
    /// LG-RHP: the last knot's CoM moved on by TAU s at its velocity must also satisfy the CoM
    /// kinematic and height limits, so that the next cycle can start from it (0.28 ~ 1/omega, the
    /// capture-point time constant, measured best; 0: none).
    #[arg(long, value_name = "TAU", value_parser = parse::viability)]
    pub viability: Option<f64>,
    /// LG-RHP: solve each next cycle ahead, and where it fails (a dead end), plan the cycle again
    /// with the long horizon of N steps and execute its first step; with N >= 3 the next cycle
    /// then follows the rescue's second step (docs/oracle.md); 0: none.
    #[arg(long, value_name = "N", value_parser = parse::rescue)]
    pub rescue: Option<usize>,
    /// Beyond the authors: an anytime stop at the budget; a scored cycle's solver still iterating
    /// when its budget runs out returns its best feasible point (near_optimal) instead of a
    /// better one late.
    #[arg(long)]
    pub deadline: bool,
}

impl Default for Common {
    /// The options' defaults, as the command line has them.
    fn default() -> Self {
        CommonOnly::parse_from(["common"]).common
    }
}

impl Common {
    /// Which LG-RHP: `--authors`, `--phase-limits`, `--no-phase-limits`, `--viability`, `--rescue`.
    fn variant(&self) -> LgRhpVariant {
        LgRhpVariant {
            authors: self.authors,
            phase_limits: match (self.phase_limits, self.no_phase_limits) {
                (true, _) => Some(true),
                (_, true) => Some(false),
                _ => None,
            },
            viability: self.viability,
            rescue: self.rescue,
        }
    }

    /// `--settings FILE`: solver settings over the preset. The fields and values are checked with
    /// the preset they go over, by the episode's configuration check (before any cycle runs).
    fn settings(&self) -> Result<Option<serde_json::Map<String, serde_json::Value>>, String> {
        let Some(path) = &self.settings else {
            return Ok(None);
        };
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("--settings: cannot read {}: {e}", path.display()))?;
        serde_json::from_str(&text).map(Some).map_err(|e| {
            format!(
                "--settings: {}: not a JSON object of solver settings: {e}",
                path.display()
            )
        })
    }
}

/// `Common` alone, for its defaults.
#[derive(Parser)]
struct CommonOnly {
    #[command(flatten)]
    common: Common,
}

/// The episode configuration of `method` with the options; `settings` is `c.settings()`.
fn config(method: Method, cycles: usize, c: &Common, settings: &Settings) -> EpisodeConfig {
    let mut cfg = EpisodeConfig {
        warm_start: c.warm.unwrap_or_else(|| WarmStart::default_for(&method)),
        method,
        cycles,
        budget_scale: c.budget_scale,
        cold_fallback: !c.no_fallback,
        friction: c.friction.clone(),
        mu: c.mu,
        preset: c.preset.clone(),
        phase_limits: false,
        viability: None,
        settings: settings.clone(),
        rescue: None,
        rescue_auto: false,
        deadline: c.deadline,
        warm_max_iterations: None,
        monotone_retry: false,
    };
    // LG-RHP's options (the long horizons plan their own lookahead: theirs stay unset)
    c.variant().apply(&mut cfg);
    cfg
}

/// Solver settings of `--settings`.
type Settings = Option<serde_json::Map<String, serde_json::Value>>;

/// The shipped default oracle: `$LGRHP_ORACLE_DIR`, else `oracles/default` of this source tree.
/// (`serve --oracle` reads the variable through clap.)
pub fn default_oracle_dir() -> PathBuf {
    std::env::var_os("LGRHP_ORACLE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(shipped_oracle_dir)
}

/// `oracles/default` of this source tree.
pub fn shipped_oracle_dir() -> PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../oracles/default")
}

/// The `lg-rhp` method of the options, with its oracle loaded once.
fn lg_rhp(c: &Common) -> Result<(Method, Arc<dyn Predictor>), String> {
    let Some(d) = &c.oracle else {
        // the shipped default: oracles/default, with oracles/large-slope chosen on large slopes
        let oracle = lgrhp_rhp::load_default_oracle(&default_oracle_dir())
            .map_err(|e| format!("the default oracle: {e}"))?;
        return Ok((
            Method::LgRhp {
                oracle: "default".to_string(),
                slack: c.slack,
            },
            oracle,
        ));
    };
    let (name, dir) = (d.clone(), PathBuf::from(d));
    // DIR1,DIR2,...: an ensemble whose predictions are averaged
    let mut members: Vec<Arc<dyn Predictor>> = Vec::new();
    for d in dir.to_string_lossy().split(',') {
        let o = lgrhp_oracle::Oracle::load(std::path::Path::new(d))
            .map_err(|e| format!("--oracle {d}: {e}"))?;
        members.push(Arc::new(o));
    }
    let oracle: Arc<dyn Predictor> = if members.len() == 1 {
        members.pop().expect("one member")
    } else {
        Arc::new(lgrhp_rhp::Ensemble(members))
    };
    Ok((
        Method::LgRhp {
            oracle: name,
            slack: c.slack,
        },
        oracle,
    ))
}

/// Default episode length of a terrain: 8 cycles on large slopes (the paper's CS2), else 30.
fn default_cycles(t: &TerrainFile) -> usize {
    match &t.generator {
        Some(g) if g.kind == "large-slope" => 8,
        _ => 30,
    }
}

/// One receding-horizon walk: a line per cycle on stderr, a summary on stdout.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct EpisodeArgs {
    /// Terrain file (see terrains/README.md).
    #[arg(long, value_name = "FILE")]
    terrain: String,
    /// The planner.
    #[arg(long, value_enum, default_value_t = EpisodeMethod::Long)]
    method: EpisodeMethod,
    /// Steps per cycle of the long horizon, 1..8.
    #[arg(long, value_name = "N", default_value_t = 2, value_parser = parse::non_negative)]
    lookahead: usize,
    /// Cycles to plan (default 30; 8 on large-slope terrains).
    #[arg(long, value_name = "C", value_parser = parse::non_negative)]
    cycles: Option<usize>,
    /// Write the episode record there.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    #[command(flatten, next_help_heading = "Planning options")]
    common: Common,
}

/// The planner of one episode.
#[derive(Clone, Copy, ValueEnum)]
enum EpisodeMethod {
    /// The long-horizon planner: n-step TO with the goal cost, n = --lookahead.
    Long,
    /// LG-RHP: a 1-step TO guided by the oracle's local objective.
    LgRhp,
}

pub fn episode(a: &EpisodeArgs) -> Result<(), String> {
    let c = &a.common;
    let settings = c.settings()?;
    let terrain = &a.terrain;
    let (method, oracle) = match a.method {
        EpisodeMethod::Long => (
            Method::Long {
                lookahead: a.lookahead,
            },
            None,
        ),
        EpisodeMethod::LgRhp => {
            let (m, o) = lg_rhp(c)?;
            (m, Some(o))
        }
    };
    if c.rescue.is_some_and(|k| k > 0) && !matches!(method, Method::LgRhp { .. }) {
        // (eval drops it for its long-horizon methods; one episode says so instead)
        return Err(
            "--rescue: only LG-RHP looks ahead and rescues (method long plans its own horizon)"
                .into(),
        );
    }
    let file = TerrainFile::read(std::path::Path::new(terrain)).map_err(|e| e.to_string())?;
    let cycles = a.cycles.unwrap_or_else(|| default_cycles(&file));
    let cfg = config(method, cycles, c, &settings);
    let mut ep = Episode::with_oracle(file, cfg, oracle).map_err(|e| format!("{terrain}: {e}"))?;
    let quiet = c.quiet;
    ep.run(None, |cy| {
        if !quiet {
            let budget = match (cy.budget_s, cy.online) {
                (Some(b), Some(true)) => format!("budget {b:.3} s, online"),
                (Some(b), _) => format!("budget {b:.3} s, OVER BUDGET"),
                _ => "not scored".into(),
            };
            let starts: Vec<&str> = cy.attempts.iter().map(|a| a.start.as_str()).collect();
            eprintln!(
                "cycle {:3}: {} in {} it ({}), {:.3} s, {budget}, step {:.2} s",
                cy.index,
                cy.result.status,
                cy.result.iterations,
                starts.join(" then "),
                cy.compute_s,
                cy.motion_s
            );
        }
    })
    .map_err(|e| format!("{terrain}: {e}"))?;
    let rec = ep.record();
    let s = &rec.summary;
    println!(
        "{} on {}: {}/{} cycles converged{}, {} online / {} over budget (scored cycles), {} cold fallbacks, \
         {} plans failing the checker, {:.1} s computation, {:.2} m walked",
        rec.method,
        rec.terrain.name,
        s.converged_cycles,
        s.cycles_requested,
        match (s.failed_at, &s.failure_status) {
            (Some(r), Some(st)) => format!(" (cycle {r}: {st})"),
            _ => String::new(),
        },
        s.online_cycles,
        s.over_budget_cycles,
        s.cold_fallbacks,
        s.check_failures,
        s.total_compute_s,
        s.distance_x
    );
    if let Some(p) = &a.out {
        write_json_compact(p, &rec)?;
        println!("record: {}", p.display());
    }
    Ok(())
}

/// Episodes of every method on every terrain, in parallel; metrics.json, report.md (the paper's
/// tables) and SVG plots in --out.
///
/// The planning options are those of `episode`; all but --deadline apply to lg-rhp only.
#[derive(Args, Clone)]
#[command(allow_negative_numbers = true)]
pub struct EvalArgs {
    /// A directory of terrain files, a glob (terrains/demo/*.json), a file, or a suite manifest
    /// (its validation split; MANIFEST#train, #validation, #test (the sealed test: only once the
    /// choices are frozen) or #all).
    #[arg(long, value_name = "SPEC")]
    pub terrains: String,
    /// Methods, comma-separated or repeated: long:N (long horizon, N steps), long (once per
    /// --lookahead), lg-rhp (with --oracle and --slack as for `episode`), or ground-truth (the
    /// rollouts of `lgrhp dataset generate`: n = 4 with its warm starts, line search and retry;
    /// --friction and --mu apply, it reports as long-n4) [default: long].
    #[arg(long = "method", value_name = "M,...", value_delimiter = ',', value_parser = eval_method)]
    pub methods: Vec<EvalMethod>,
    /// Horizons of a plain `long` [default: 2].
    #[arg(long = "lookahead", value_name = "N,...", value_delimiter = ',', value_parser = parse::non_negative)]
    pub lookaheads: Vec<usize>,
    /// Cycles per episode (default: the manifest's, else 30; 8 on large slopes).
    #[arg(long, value_name = "C", value_parser = parse::non_negative)]
    pub cycles: Option<usize>,
    /// Only the first K terrains.
    #[arg(long, value_name = "K", value_parser = parse::non_negative)]
    pub limit: Option<usize>,
    /// Worker threads (default: the machine's cores).
    #[arg(long, value_name = "J", value_parser = parse::non_negative)]
    pub jobs: Option<usize>,
    /// Output directory.
    #[arg(long, value_name = "DIR", default_value = "eval-out")]
    pub out: PathBuf,
    /// Report title.
    #[arg(long, value_name = "T")]
    pub title: Option<String>,
    #[command(flatten, next_help_heading = "Planning options")]
    pub common: Common,
}

impl EvalArgs {
    /// The command line of these arguments: the options whose values are not the defaults.
    pub fn command_line(&self) -> String {
        fn list<T: std::fmt::Display>(v: &[T]) -> String {
            v.iter().map(T::to_string).collect::<Vec<_>>().join(",")
        }
        let (c, d) = (&self.common, Common::default());
        let mut w = vec![
            "lgrhp eval".to_string(),
            format!("--terrains {}", self.terrains),
        ];
        let mut opt = |flag: &str, v: Option<String>| w.extend(v.map(|v| format!("--{flag} {v}")));
        opt(
            "method",
            (!self.methods.is_empty()).then(|| list(&self.methods)),
        );
        opt(
            "lookahead",
            (!self.lookaheads.is_empty()).then(|| list(&self.lookaheads)),
        );
        opt("cycles", self.cycles.map(|v| v.to_string()));
        opt("limit", self.limit.map(|v| v.to_string()));
        opt("jobs", self.jobs.map(|v| v.to_string()));
        opt("out", Some(self.out.display().to_string()));
        opt("title", self.title.clone());
        opt(
            "budget-scale",
            (c.budget_scale != d.budget_scale).then(|| c.budget_scale.to_string()),
        );
        opt("warm", c.warm.map(|v| v.as_str().to_string()));
        opt(
            "friction",
            (c.friction != d.friction).then(|| c.friction.clone()),
        );
        opt("mu", c.mu.map(|v| v.to_string()));
        opt("preset", (c.preset != d.preset).then(|| c.preset.clone()));
        opt(
            "settings",
            c.settings.as_ref().map(|p| p.display().to_string()),
        );
        opt("oracle", c.oracle.clone());
        opt("slack", c.slack.map(|v| v.to_string()));
        opt("viability", c.viability.map(|v| v.to_string()));
        opt("rescue", c.rescue.map(|v| v.to_string()));
        for (flag, on) in [
            ("no-fallback", c.no_fallback),
            ("quiet", c.quiet),
            ("authors", c.authors),
            ("phase-limits", c.phase_limits),
            ("no-phase-limits", c.no_phase_limits),
            ("deadline", c.deadline),
        ] {
            if on {
                w.push(format!("--{flag}"));
            }
        }
        w.join(" ")
    }
}

/// A method of `eval --method`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EvalMethod {
    /// `long`: once per `--lookahead`.
    Long,
    /// `long:N`.
    LongN(usize),
    LgRhp,
    GroundTruth,
}

impl std::fmt::Display for EvalMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EvalMethod::Long => f.write_str("long"),
            EvalMethod::LongN(n) => write!(f, "long:{n}"),
            EvalMethod::LgRhp => f.write_str("lg-rhp"),
            EvalMethod::GroundTruth => f.write_str("ground-truth"),
        }
    }
}

/// `long`, `long:N`, `lg-rhp` or `ground-truth`.
pub fn eval_method(m: &str) -> Result<EvalMethod, String> {
    match m.split_once(':') {
        _ if m == "long" => Ok(EvalMethod::Long),
        _ if m == "lg-rhp" => Ok(EvalMethod::LgRhp),
        _ if m == "ground-truth" => Ok(EvalMethod::GroundTruth),
        Some(("long", n)) => n
            .parse()
            .map(EvalMethod::LongN)
            .map_err(|_| format!("long:N: `{n}` is not a non-negative integer")),
        _ => Err(format!(
            "unknown method `{m}` (long, long:N, lg-rhp or ground-truth)"
        )),
    }
}

/// `lgrhp eval`; `command` is the command line the report records.
pub fn eval(a: &EvalArgs, command: String) -> Result<(), String> {
    let c = &a.common;
    let settings = c.settings()?;
    let spec = &a.terrains;
    let methods: &[EvalMethod] = if a.methods.is_empty() {
        &[EvalMethod::Long]
    } else {
        &a.methods
    };
    let lookaheads: &[usize] = if a.lookaheads.is_empty() {
        &[2]
    } else {
        &a.lookaheads
    };
    let jobs = a
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()))
        .max(1);
    let out = &a.out;
    let (parsed, oracle, ground_truth) = eval_methods(methods, lookaheads, c)?;
    let mut terrains = load_terrains(spec).map_err(|e| e.to_string())?;
    if let Some(k) = a.limit {
        terrains.truncate(k);
    }
    let manifest = {
        let path = spec.split('#').next().unwrap_or(spec);
        if path.ends_with(".json") {
            Manifest::read(std::path::Path::new(path)).ok()
        } else {
            None
        }
    };
    let manifest_cycles = manifest.as_ref().map(|m| m.cycles);
    let ground_truth_fails = manifest
        .and_then(|m| m.ground_truth_fails)
        .map_or_else(Vec::new, |g| g.seeds);
    let cycles = a
        .cycles
        .or(manifest_cycles)
        .unwrap_or_else(|| terrains.first().map_or(30, |(_, t)| default_cycles(t)));
    let job = EvalJob {
        methods: parsed
            .into_iter()
            .map(|m| config(m, cycles, c, &settings))
            .chain(ground_truth.then(|| {
                // the data generator's configuration, with the planning friction of the options
                let mut g = lgrhp_rhp::dataset::ground_truth_config(4, cycles);
                g.friction = c.friction.clone();
                g.mu = c.mu;
                g
            }))
            .collect(),
        terrains,
        jobs,
        out_dir: Some(out.clone()),
        quiet: c.quiet,
        cancel: None,
        oracle,
        ground_truth_fails,
    };
    lgrhp_rhp::eval::validate(&job)?;
    if !c.quiet {
        eprintln!(
            "eval: {} methods x {} terrains x {} cycles on {} workers -> {}",
            job.methods.len(),
            job.terrains.len(),
            cycles,
            jobs,
            out.display()
        );
    }
    let outcome = run_eval(&job)?;
    let names: Vec<String> = job.methods.iter().map(|m| m.method.name()).collect();
    let ctx = ReportContext {
        title: a
            .title
            .clone()
            .unwrap_or_else(|| format!("lgrhp evaluation: {}", names.join(", "))),
        command,
        terrains: format!("{spec} ({} terrains)", job.terrains.len()),
        provenance: crate::provenance::line(),
    };
    let report = write_report(out, &ctx, &outcome)?;
    print_eval_summary(&outcome.metrics);
    println!("report: {}", report.display());
    Ok(())
}

/// `eval`'s methods, the oracle of `lg-rhp`, and whether the ground truth is asked for.
type EvalMethods = (Vec<Method>, Option<Arc<dyn Predictor>>, bool);

/// The methods of `--method` (`long` once per `--lookahead`).
fn eval_methods(
    methods: &[EvalMethod],
    lookaheads: &[usize],
    c: &Common,
) -> Result<EvalMethods, String> {
    let mut parsed = Vec::new();
    let mut oracle = None;
    let mut ground_truth = false;
    for m in methods {
        match *m {
            EvalMethod::GroundTruth => ground_truth = true,
            EvalMethod::LgRhp => {
                let (method, o) = lg_rhp(c)?;
                parsed.push(method);
                oracle = Some(o);
            }
            EvalMethod::Long => {
                parsed.extend(lookaheads.iter().map(|&n| Method::Long { lookahead: n }))
            }
            EvalMethod::LongN(n) => parsed.push(Method::Long { lookahead: n }),
        }
    }
    if ground_truth
        && parsed
            .iter()
            .any(|m| matches!(m, Method::Long { lookahead: 4 }))
    {
        return Err(
            "--method: ground-truth and long:4 both report as long-n4; evaluate them separately"
                .into(),
        );
    }
    Ok((parsed, oracle, ground_truth))
}

/// One line per method: the cycle-wise rates, convergence, episodes completed, checker failures.
fn print_eval_summary(metrics: &[MethodMetrics]) {
    // no scored cycle (every episode failed at cycle 0 or 1): no percentage to show
    let pc = |v: f64| {
        if v.is_finite() {
            format!("{v:6.2} %")
        } else {
            "   n/a  ".to_string()
        }
    };
    for m in metrics {
        println!(
            "{:10} cycles: offline {}  online {}  time out {}  fail {}  | converged {}/{} | episodes completed {}/{} | checker failures {}",
            m.method,
            pc(m.offline_pct),
            pc(m.online_pct),
            pc(m.time_out_pct),
            pc(m.fail_pct),
            m.cycles_converged,
            m.cycles_planned,
            m.episodes_completed,
            m.episodes,
            m.check_failures
        );
    }
}
