//! `lgrhp episode` and `lgrhp eval`: receding-horizon walks and the evaluation harness.

use std::path::PathBuf;
use std::sync::Arc;

use lgrhp_ocp::robot::{terminal_viability_ok, MAX_TERMINAL_VIABILITY_S};
use lgrhp_rhp::eval::{run_eval, write_json_compact, EvalJob};
use lgrhp_rhp::metrics::MethodMetrics;
use lgrhp_rhp::report::{write_report, ReportContext};
use lgrhp_rhp::{Episode, EpisodeConfig, LgRhpVariant, Method, Predictor, WarmStart};
use lgrhp_terrain::file::{load_terrains, Manifest, TerrainFile};

pub const EPISODE_USAGE: &str = "\
lgrhp episode --terrain FILE --method long --lookahead N [OPTIONS]
    one receding-horizon walk: a line per cycle on stderr, a summary on stdout

    --terrain FILE          terrain file (see terrains/README.md)
    --method long|lg-rhp    the long-horizon planner (n-step TO with the goal cost), or LG-RHP
                            (a 1-step TO guided by the oracle's local objective)
    --oracle MODEL_DIR      LG-RHP's oracle (default: the shipped oracles/default); DIR1,DIR2,...
                            averages the predictions of several oracles (an ensemble)
    --slack E               LG-RHP timing slack: durations within (1 +- E) x predicted
                            (default 0.6 on moderate terrain, 0.15 with a patch steeper than 15 deg)
    --authors               LG-RHP as the authors published it: none of --phase-limits,
                            --viability and --rescue unless given. Without it, `--method
                            lg-rhp` is lgrhp's LG-RHP: terminal viability 0.28 s, the phase
                            limits and the rescue (n = 3 on a terrain with a patch steeper than
                            15 deg, else 2), each beyond the authors and each measured to help
                            (docs/oracle.md)
    --phase-limits, --no-phase-limits
                            LG-RHP: keep every phase within the long horizon's limits (double
                            support 0.05-0.5 s, swing 0.7-1.2 s), or not (the authors dropped them)
    --viability TAU         LG-RHP: the last knot's CoM moved on by TAU s at its velocity must also
                            satisfy the CoM kinematic and height limits, so that the next cycle
                            can start from it (0.28 ~ 1/omega, the capture-point time constant,
                            measured best; 0: none)
    --lookahead N           steps per cycle, 1..8 (default 2)
    --cycles C              cycles to plan (default 30; 8 on large-slope terrains)
    --out FILE              write the episode record there
    --budget-scale S        budget of cycle r = S x motion duration of cycle r-1 (default 1)
    --warm two-back|shift|guided|cold
                            warm start: two-back (the authors', the long horizons' default)
                            uses cycle r-2's plan; guided (LG-RHP's default) bends that plan
                            to start at the state and end at the local objective, with the
                            predicted landing and durations; shift (n >= 2) advances cycle
                            r-1's plan; cold starts from the deterministic guess
    --no-fallback           no cold re-solve when a warm-started cycle fails
    --friction pyramid|inscribed|cone
                            friction model (default pyramid, the authors' outer one)
    --mu MU                 the friction coefficient to plan with (default 0.3, the
                            formulation's); below it, a safety margin on the terrain's friction:
                            e.g. 0.27 keeps every corner within 90 % of what the terrain offers.
                            Every plan is checked with it; the record's config carries it
    --preset realtime|offline|data
                            solver preset (default realtime)
    --settings FILE         solver settings over the preset: a JSON object of SqpSettings
                            fields (docs/solver.md), e.g. {\"max_iterations\": 50}; kept in the
                            record's config. LG-RHP on a patch steeper than 15 deg uses a
                            nonmonotone line search (nonmonotone_window 8) unless this sets one
    --rescue N              LG-RHP: solve each next cycle ahead, and where it fails (a dead end),
                            plan the cycle again with the long horizon of N steps and execute its
                            first step; with N >= 3 the next cycle then follows the rescue's second
                            step (docs/oracle.md); 0: none
    --deadline              beyond the authors: an anytime stop at the budget; a scored cycle's
                            solver still iterating when its budget runs out returns its best
                            feasible point (near_optimal) instead of a better one late
    --quiet                 no per-cycle lines
";

pub const EVAL_USAGE: &str = "\
lgrhp eval --terrains DIR|GLOB|MANIFEST[#split] --method M[,M...] [OPTIONS]
    episodes of every method on every terrain, in parallel; metrics.json, report.md
    (the paper's tables) and SVG plots in --out

    --terrains SPEC         a directory of terrain files, a glob (terrains/demo/*.json), a file, or a
                            suite manifest (its validation split; MANIFEST#train, #validation,
                            #test (the sealed test: only once the choices are frozen) or #all)
    --method M,...          long:N (long horizon, N steps), long with --lookahead, lg-rhp
                            (with --oracle MODEL_DIR and --slack E as for `episode`), or
                            ground-truth (the rollouts of `lgrhp dataset generate`: n = 4 with its
                            warm starts, line search and retry; --friction and --mu apply, it
                            reports as long-n4); repeatable
    --lookahead N,...       horizons for a plain `long` (default 2)
    --cycles C              cycles per episode (default: the manifest's, else 30; 8 on large slopes)
    --limit K               only the first K terrains
    --jobs J                worker threads (default: the machine's cores)
    --out DIR               output directory (default eval-out)
    --title T               report title
    --budget-scale S, --warm W, --no-fallback, --friction F, --mu MU, --preset P, --settings FILE,
    --authors, --phase-limits, --no-phase-limits, --viability TAU, --rescue N, --deadline:
                            as for `episode` (all but --deadline apply to lg-rhp only)
    --quiet                 no progress bar
";

struct Common {
    budget_scale: f64,
    /// None: [`WarmStart::default_for`] the method.
    warm: Option<WarmStart>,
    fallback: bool,
    friction: String,
    mu: Option<f64>,
    preset: String,
    quiet: bool,
    oracle: Option<String>,
    slack: Option<f64>,
    /// `--authors`, `--phase-limits`, `--no-phase-limits`, `--viability`, `--rescue`: which LG-RHP
    variant: LgRhpVariant,
    /// `--settings FILE`: solver settings over the preset
    settings: Option<serde_json::Map<String, serde_json::Value>>,
    /// `--deadline`: the anytime stop at the budget
    deadline: bool,
}

impl Default for Common {
    fn default() -> Self {
        Common {
            budget_scale: 1.0,
            warm: None,
            fallback: true,
            friction: "pyramid".into(),
            mu: None,
            preset: "realtime".into(),
            quiet: false,
            oracle: None,
            slack: None,
            variant: LgRhpVariant::default(),
            settings: None,
            deadline: false,
        }
    }
}

/// Parses an option shared by both commands; `Ok(true)` if it consumed `args[*i]` (and its value).
fn common_option(args: &[String], i: &mut usize, c: &mut Common) -> Result<bool, String> {
    let val = |i: &mut usize| -> Result<String, String> {
        *i += 1;
        args.get(*i)
            .cloned()
            .ok_or_else(|| format!("{} needs a value", args[*i - 1]))
    };
    match args[*i].as_str() {
        "--budget-scale" => {
            let v = val(i)?;
            c.budget_scale = v
                .parse::<f64>()
                .ok()
                .filter(|s| s.is_finite() && *s > 0.0)
                .ok_or_else(|| format!("--budget-scale: `{v}` is not a positive number"))?;
        }
        "--warm" => c.warm = Some(val(i)?.parse().map_err(|e| format!("--warm: {e}"))?),
        "--no-fallback" => c.fallback = false,
        "--friction" => c.friction = val(i)?,
        "--mu" => c.mu = Some(crate::parse::mu(&val(i)?).map_err(|e| format!("--mu: {e}"))?),
        "--preset" => c.preset = val(i)?,
        "--settings" => {
            let path = val(i)?;
            let text = std::fs::read_to_string(&path)
                .map_err(|e| format!("--settings: cannot read {path}: {e}"))?;
            let map: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&text)
                .map_err(|e| {
                    format!("--settings: {path}: not a JSON object of solver settings: {e}")
                })?;
            // the fields and values are checked with the preset they go over, by the
            // episode's configuration check (before any cycle runs)
            c.settings = Some(map);
        }
        "--quiet" => c.quiet = true,
        "--oracle" => c.oracle = Some(val(i)?),
        "--authors" => c.variant.authors = true,
        "--phase-limits" => c.variant.phase_limits = Some(true),
        "--no-phase-limits" => c.variant.phase_limits = Some(false),
        "--deadline" => c.deadline = true,
        "--rescue" => {
            let v = val(i)?;
            c.variant.rescue = Some(
                v.parse::<usize>()
                    .map_err(|_| format!("--rescue: `{v}` is not a number of steps (0: none)"))?,
            );
        }
        "--viability" => {
            let v = val(i)?;
            c.variant.viability = Some(
                v.parse::<f64>()
                    .ok()
                    .filter(|&s| s == 0.0 || terminal_viability_ok(s))
                    .ok_or_else(|| {
                        format!(
                            "--viability: `{v}` is not a time in (0, {MAX_TERMINAL_VIABILITY_S}] s (0: none)"
                        )
                    })?,
            );
        }
        "--slack" => {
            let v = val(i)?;
            c.slack = Some(
                v.parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && *s > 0.0 && *s < 1.0)
                    .ok_or_else(|| format!("--slack: `{v}` is not a number in (0, 1)"))?,
            );
        }
        _ => return Ok(false),
    }
    Ok(true)
}

fn config(method: Method, cycles: usize, c: &Common) -> EpisodeConfig {
    let mut cfg = EpisodeConfig {
        warm_start: c.warm.unwrap_or_else(|| WarmStart::default_for(&method)),
        method,
        cycles,
        budget_scale: c.budget_scale,
        cold_fallback: c.fallback,
        friction: c.friction.clone(),
        mu: c.mu,
        preset: c.preset.clone(),
        phase_limits: false,
        viability: None,
        settings: c.settings.clone(),
        rescue: None,
        rescue_auto: false,
        deadline: c.deadline,
        warm_max_iterations: None,
        monotone_retry: false,
    };
    // LG-RHP's options (the long horizons plan their own lookahead: theirs stay unset)
    c.variant.apply(&mut cfg);
    cfg
}

/// The shipped default oracle: `$LGRHP_ORACLE_DIR`, else `oracles/default` of this source tree.
pub fn default_oracle_dir() -> PathBuf {
    std::env::var_os("LGRHP_ORACLE_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../oracles/default")
        })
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

fn parse_usize(opt: &str, v: &str) -> Result<usize, String> {
    v.parse::<usize>()
        .map_err(|_| format!("{opt}: `{v}` is not a non-negative integer"))
}

/// Default episode length of a terrain: 8 cycles on large slopes (the paper's CS2), else 30.
fn default_cycles(t: &TerrainFile) -> usize {
    match &t.generator {
        Some(g) if g.kind == "large-slope" => 8,
        _ => 30,
    }
}

pub fn episode(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        print!("{EPISODE_USAGE}");
        return Ok(());
    }
    let mut c = Common::default();
    let (mut terrain, mut out, mut cycles) = (None, None, None);
    let mut method = None;
    let mut lookahead = 2;
    let mut i = 0;
    while i < args.len() {
        if common_option(args, &mut i, &mut c)? {
            i += 1;
            continue;
        }
        let a = args[i].as_str();
        let mut val = || {
            i += 1;
            args.get(i)
                .cloned()
                .ok_or_else(|| format!("{a} needs a value"))
        };
        match a {
            "--terrain" => terrain = Some(val()?),
            "--out" => out = Some(PathBuf::from(val()?)),
            "--cycles" => cycles = Some(parse_usize("--cycles", &val()?)?),
            "--lookahead" => lookahead = parse_usize("--lookahead", &val()?)?,
            "--method" => method = Some(val()?),
            s => {
                return Err(format!(
                    "episode: unknown option {s} (see lgrhp episode --help)"
                ))
            }
        }
        i += 1;
    }
    let terrain = terrain.ok_or("episode needs --terrain FILE")?;
    let (method, oracle) = match method.as_deref() {
        None | Some("long") => (Method::Long { lookahead }, None),
        Some("lg-rhp") => {
            let (m, o) = lg_rhp(&c)?;
            (m, Some(o))
        }
        Some(m) => return Err(format!("--method: unknown method `{m}` (long or lg-rhp)")),
    };
    if c.variant.rescue.is_some_and(|k| k > 0) && !matches!(method, Method::LgRhp { .. }) {
        // (eval drops it for its long-horizon methods; one episode says so instead)
        return Err(
            "--rescue: only LG-RHP looks ahead and rescues (method long plans its own horizon)"
                .into(),
        );
    }
    let file = TerrainFile::read(std::path::Path::new(&terrain)).map_err(|e| e.to_string())?;
    let cycles = cycles.unwrap_or_else(|| default_cycles(&file));
    let cfg = config(method, cycles, &c);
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
    if let Some(p) = out {
        write_json_compact(&p, &rec)?;
        println!("record: {}", p.display());
    }
    Ok(())
}

pub fn eval(args: &[String]) -> Result<(), String> {
    if args.iter().any(|a| a == "--help" || a == "-h") {
        print!("{EVAL_USAGE}");
        return Ok(());
    }
    let mut c = Common::default();
    let (mut spec, mut cycles, mut limit, mut title) = (None, None, None, None);
    let mut methods: Vec<String> = Vec::new();
    let mut lookaheads: Vec<usize> = Vec::new();
    let mut jobs = std::thread::available_parallelism().map_or(2, |n| n.get());
    let mut out = PathBuf::from("eval-out");
    let mut i = 0;
    while i < args.len() {
        if common_option(args, &mut i, &mut c)? {
            i += 1;
            continue;
        }
        let a = args[i].as_str();
        let mut val = || {
            i += 1;
            args.get(i)
                .cloned()
                .ok_or_else(|| format!("{a} needs a value"))
        };
        match a {
            "--terrains" => spec = Some(val()?),
            "--method" => methods.extend(val()?.split(',').map(str::to_string)),
            "--lookahead" => {
                for v in val()?.split(',') {
                    lookaheads.push(parse_usize("--lookahead", v)?);
                }
            }
            "--cycles" => cycles = Some(parse_usize("--cycles", &val()?)?),
            "--limit" => limit = Some(parse_usize("--limit", &val()?)?),
            "--jobs" => jobs = parse_usize("--jobs", &val()?)?.max(1),
            "--out" => out = PathBuf::from(val()?),
            "--title" => title = Some(val()?),
            s => return Err(format!("eval: unknown option {s} (see lgrhp eval --help)")),
        }
        i += 1;
    }
    let spec = spec.ok_or("eval needs --terrains DIR|GLOB|MANIFEST")?;
    if methods.is_empty() {
        methods.push("long".into());
    }
    if lookaheads.is_empty() {
        lookaheads.push(2);
    }
    let (parsed, oracle, ground_truth) = eval_methods(&methods, &lookaheads, &c)?;
    let mut terrains = load_terrains(&spec).map_err(|e| e.to_string())?;
    if let Some(k) = limit {
        terrains.truncate(k);
    }
    let manifest = {
        let path = spec.split('#').next().unwrap_or(&spec);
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
    let cycles = cycles
        .or(manifest_cycles)
        .unwrap_or_else(|| terrains.first().map_or(30, |(_, t)| default_cycles(t)));
    let job = EvalJob {
        methods: parsed
            .into_iter()
            .map(|m| config(m, cycles, &c))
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
        title: title.unwrap_or_else(|| format!("lgrhp evaluation: {}", names.join(", "))),
        command: std::iter::once("lgrhp eval".to_string())
            .chain(args.iter().cloned())
            .collect::<Vec<_>>()
            .join(" "),
        terrains: format!("{spec} ({} terrains)", job.terrains.len()),
        provenance: crate::provenance::line(),
    };
    let report = write_report(&out, &ctx, &outcome)?;
    print_eval_summary(&outcome.metrics);
    println!("report: {}", report.display());
    Ok(())
}

/// `eval`'s methods, the oracle of `lg-rhp`, and whether the ground truth is asked for.
type EvalMethods = (Vec<Method>, Option<Arc<dyn Predictor>>, bool);

/// The methods of `--method` (`long` once per `--lookahead`).
fn eval_methods(
    methods: &[String],
    lookaheads: &[usize],
    c: &Common,
) -> Result<EvalMethods, String> {
    let mut parsed = Vec::new();
    let mut oracle = None;
    let mut ground_truth = false;
    for m in methods {
        if m == "ground-truth" {
            ground_truth = true;
            continue;
        }
        if m == "lg-rhp" {
            let (method, o) = lg_rhp(c)?;
            parsed.push(method);
            oracle = Some(o);
            continue;
        }
        match m.split_once(':') {
            None if m == "long" => {
                parsed.extend(lookaheads.iter().map(|&n| Method::Long { lookahead: n }))
            }
            Some(("long", n)) => parsed.push(Method::Long {
                lookahead: parse_usize("--method long:N", n)?,
            }),
            _ => {
                return Err(format!(
                    "--method: unknown method `{m}` (long, long:N, lg-rhp or ground-truth)"
                ))
            }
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
