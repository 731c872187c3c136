//! The lgrhp command line: solve planning cycles (and, later, run episodes, train oracles and
//! serve the planner).

use std::io::Read;
use std::process::ExitCode;

use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, FrictionModel, SolveOptions};
use lgrhp_sqp::SqpSettings;

mod bench_cmd;
mod data_cmd;
mod incremental_cmd;
mod provenance;
mod run_cmd;
mod serve_cmd;
mod tables_cmd;
mod terrain_cmd;
mod train_cmd;

const USAGE: &str = "\
lgrhp: online multi-contact receding-horizon planning for Talos

USAGE:
    lgrhp solve PROBLEM.json [OPTIONS]      solve one planning cycle ('-' reads stdin)
    lgrhp check PROBLEM.json RESULT.json [--tol 1e-6] [--friction M] [--mu MU]
                                            check a plan against its problem (exit 1 if violated), with
                                            the friction model and coefficient of the result's
                                            solver.friction and solver.mu unless given
    lgrhp episode --terrain FILE --lookahead N [--out FILE] ...
                                            one receding-horizon walk (lgrhp episode --help)
    lgrhp eval --terrains DIR|GLOB|MANIFEST --method long:N,... [--out DIR] ...
                                            episodes in parallel, the paper's tables (lgrhp eval --help)
    lgrhp terrain generate|validate|suite ...
                                            terrain files (see lgrhp terrain --help)
    lgrhp dataset generate|merge ...        oracle training data from n = 4 rollouts (lgrhp dataset --help)
    lgrhp train --data DIR... --out MODEL_DIR
                                            train an oracle with candle (lgrhp train --help)
    lgrhp train incremental --data DIR... --terrains MANIFEST --out DIR
                                            incremental training, Table VI (lgrhp train incremental --help)
    lgrhp tables --out DIR                  the paper's Tables I-VI in one report (lgrhp tables --help)
    lgrhp bench ground-truth [--cs1 N] [--cs2 N] [--out DIR]
                                            what the data generator's n = 4 cycles cost (lgrhp bench --help)
    lgrhp serve [--addr 127.0.0.1:8080] [--db FILE]
                                            the interactive planner: web UI, REST, WebSocket (lgrhp serve --help)

SOLVE OPTIONS:
    --friction pyramid|inscribed|cone
                              friction model (default pyramid: the authors' outer pyramid;
                              inscribed: the pyramid inside the cone, mu/sqrt(2) per axis;
                              cone: the exact cone)
    --mu MU                   friction coefficient to plan with, in (0, 1] (default 0.3; below it,
                              a safety margin on the terrain's friction)
    --preset realtime|offline|data
                              solver preset (default realtime; data: no wall-clock limit)
    --settings FILE           solver settings JSON (fields of SqpSettings; missing ones default)
    --out FILE                write the result there instead of stdout
    --verbose                 one line per SQP iteration on stderr
    --exact-hessian           exact Lagrangian Hessian, clipped to PSD (default: Gauss-Newton)
    --compact                 print the result on one line

Exit status: 0 for every solver outcome (see the result's \"status\"), 2 for bad input.
";

fn fail(msg: impl std::fmt::Display) -> ExitCode {
    eprintln!("lgrhp: {msg}");
    ExitCode::from(2)
}

fn read_input(path: &str) -> Result<String, String> {
    if path == "-" {
        let mut s = String::new();
        std::io::stdin()
            .read_to_string(&mut s)
            .map_err(|e| format!("cannot read stdin: {e}"))?;
        Ok(s)
    } else {
        std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))
    }
}

fn parse_json<T: serde::de::DeserializeOwned>(path: &str, text: &str) -> Result<T, String> {
    serde_json::from_str(text).map_err(|e| {
        let hint = if text.contains("NaN") || text.contains("Infinity") {
            " (NaN and Infinity are not JSON numbers)"
        } else {
            ""
        };
        format!("{path}: invalid JSON: {e}{hint}")
    })
}

/// `lgrhp check PROBLEM RESULT [--tol T]`: our own checker; exit 0 if the plan passes.
fn cmd_check(args: &[String]) -> ExitCode {
    let mut files = Vec::new();
    let mut tol = 1e-6;
    let mut friction: Option<FrictionModel> = None;
    let mut mu: Option<f64> = None;
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--tol" => match args.get(i + 1).map(|v| v.parse::<f64>()) {
                Some(Ok(t)) if t.is_finite() && t >= 0.0 => {
                    tol = t;
                    i += 1;
                }
                _ => return fail("--tol needs a finite non-negative number"),
            },
            "--friction" => match args.get(i + 1).map(|v| v.parse::<FrictionModel>()) {
                Some(Ok(f)) => {
                    friction = Some(f);
                    i += 1;
                }
                Some(Err(e)) => return fail(format!("--friction: {e}")),
                None => return fail("--friction needs a value"),
            },
            "--mu" => match args.get(i + 1).map(|v| parse_mu(v)) {
                Some(Ok(m)) => {
                    mu = Some(m);
                    i += 1;
                }
                Some(Err(e)) => return fail(e),
                None => return fail("--mu needs a value"),
            },
            s if s.starts_with("--") => return fail(format!("unknown option {s}")),
            s => files.push(s.to_string()),
        }
        i += 1;
    }
    if files.len() != 2 {
        return fail("check needs PROBLEM.json and RESULT.json");
    }
    let problem: CycleProblemJson =
        match read_input(&files[0]).and_then(|t| parse_json(&files[0], &t)) {
            Ok(p) => p,
            Err(e) => return fail(e),
        };
    let result: serde_json::Value =
        match read_input(&files[1]).and_then(|t| parse_json(&files[1], &t)) {
            Ok(v) => v,
            Err(e) => return fail(e),
        };
    let plan: lgrhp_ocp::io::PlanJson =
        match result.get("plan").cloned().map(serde_json::from_value) {
            Some(Ok(p)) => p,
            Some(Err(e)) => return fail(format!("{}: plan: {e}", files[1])),
            None => return fail(format!("{}: no \"plan\" field", files[1])),
        };
    // the friction model the plan was made with (the result's `solver.friction`), unless given
    let friction = match friction {
        Some(f) => f,
        None => match result
            .pointer("/solver/friction")
            .and_then(|v| v.as_str())
            .map(str::parse::<FrictionModel>)
        {
            Some(Ok(f)) => f,
            Some(Err(e)) => return fail(format!("{}: solver.friction: {e}", files[1])),
            None => FrictionModel::Pyramid,
        },
    };
    // and its friction coefficient (`solver.mu`; absent: the formulation's), unless given
    let mu = match mu {
        Some(m) => m,
        None => match result.pointer("/solver/mu").and_then(|v| v.as_f64()) {
            Some(m) => match parse_mu(&m.to_string()) {
                Ok(m) => m,
                Err(e) => return fail(format!("{}: solver.{e}", files[1])),
            },
            None => lgrhp_ocp::robot::MU,
        },
    };
    match lgrhp_ocp::check::check_plan_with_mu(&problem, &plan, friction, mu) {
        Ok(report) => {
            print!("{}", lgrhp_ocp::check::format_report(&report));
            if report.passes(tol) {
                ExitCode::SUCCESS
            } else {
                eprintln!(
                    "lgrhp: plan violates its constraints by {:.3e} (tolerance {tol:e})",
                    report.max_violation
                );
                ExitCode::from(1)
            }
        }
        Err(e) => fail(format!("{}: {e}", files[1])),
    }
}

fn cmd_solve(args: &[String]) -> ExitCode {
    let mut input = None;
    let mut friction = FrictionModel::Pyramid;
    let mut mu: Option<f64> = None;
    let mut settings = SqpSettings::realtime();
    let mut out = None;
    let mut compact = false;
    let mut verbose = false;
    let mut exact_hessian = false;
    let mut i = 0;
    while i < args.len() {
        let a = args[i].as_str();
        let value = |i: usize| args.get(i + 1).cloned().ok_or(format!("{a} needs a value"));
        match a {
            "--friction" => match value(i).and_then(|v| v.parse::<FrictionModel>()) {
                Ok(f) => friction = f,
                Err(e) => return fail(e),
            },
            "--mu" => match value(i).and_then(|v| parse_mu(&v)) {
                Ok(m) => mu = Some(m),
                Err(e) => return fail(e),
            },
            "--preset" => match value(i) {
                Ok(v) => match SqpSettings::preset(&v) {
                    Some(s) => settings = s,
                    None => {
                        return fail(format!(
                            "unknown preset '{v}': expected realtime, offline or data"
                        ))
                    }
                },
                Err(e) => return fail(e),
            },
            "--settings" => {
                let path = match value(i) {
                    Ok(v) => v,
                    Err(e) => return fail(e),
                };
                match read_input(&path).and_then(|t| parse_json::<SqpSettings>(&path, &t)) {
                    Ok(s) => match s.validate() {
                        Ok(()) => settings = s,
                        Err(e) => return fail(format!("{path}: {e}")),
                    },
                    Err(e) => return fail(e),
                }
            }
            "--out" => match value(i) {
                Ok(v) => out = Some(v),
                Err(e) => return fail(e),
            },
            "--compact" => {
                compact = true;
                i += 1;
                continue;
            }
            "--verbose" => {
                verbose = true;
                i += 1;
                continue;
            }
            "--exact-hessian" => {
                exact_hessian = true;
                i += 1;
                continue;
            }
            "-h" | "--help" => {
                print!("{USAGE}");
                return ExitCode::SUCCESS;
            }
            s if s.starts_with("--") => {
                return fail(format!("unknown option {s} (see lgrhp solve --help)"))
            }
            s => {
                if input.is_some() {
                    return fail(format!("unexpected argument '{s}'"));
                }
                input = Some(s.to_string());
                i += 1;
                continue;
            }
        }
        i += 2;
    }
    let Some(input) = input else {
        return fail("solve needs a problem file (see lgrhp --help)");
    };
    settings.verbose |= verbose;
    if let Err(e) = settings.validate() {
        return fail(e);
    }
    let problem: CycleProblemJson = match read_input(&input).and_then(|t| parse_json(&input, &t)) {
        Ok(p) => p,
        Err(e) => return fail(e),
    };
    let sol = match solve_problem(
        &problem,
        &SolveOptions {
            friction,
            settings,
            exact_hessian,
            cancel: None,
            mu,
        },
    ) {
        Ok(s) => s,
        Err(e) => return fail(format!("{input}: {e}")),
    };
    let text = if compact {
        serde_json::to_string(&sol.result)
    } else {
        serde_json::to_string_pretty(&sol.result)
    };
    let text = match text {
        Ok(t) => t,
        Err(e) => return fail(format!("cannot write the result: {e}")),
    };
    match out {
        Some(path) => {
            if let Err(e) = std::fs::write(&path, text + "\n") {
                return fail(format!("cannot write {path}: {e}"));
            }
        }
        None => println!("{text}"),
    }
    eprintln!(
        "lgrhp: {} in {} iterations, {:.1} ms, objective {:.6}",
        sol.result.status, sol.result.iterations, sol.result.solve_ms, sol.result.objective
    );
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    // log lines on stderr at the level LGRHP_LOG names (the solver's spans at debug and trace)
    lgrhp_server::init_logging();
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args.first().map(String::as_str) {
        Some("solve") => cmd_solve(&args[1..]),
        Some("-h") | Some("--help") => {
            print!("{USAGE}");
            ExitCode::SUCCESS
        }
        None => {
            eprint!("{USAGE}");
            ExitCode::from(2)
        }
        Some("check") => cmd_check(&args[1..]),
        Some("episode") => match run_cmd::episode(&args[1..]) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Some("eval") => match run_cmd::eval(&args[1..]) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Some("terrain") => match terrain_cmd::run(&args[1..]) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Some("dataset") => match data_cmd::run(&args[1..]) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Some("train") => match train_cmd::run(&args[1..]) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Some("tables") => match tables_cmd::run(&args[1..]) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Some("bench") => match bench_cmd::run(&args[1..]) {
            Ok(true) => ExitCode::SUCCESS,
            Ok(false) => ExitCode::from(1),
            Err(e) => fail(e),
        },
        Some("serve") => match serve_cmd::run(&args[1..]) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => fail(e),
        },
        Some(c) => fail(format!("unknown command '{c}' (see lgrhp --help)")),
    }
}

/// A friction coefficient to plan or check with: a number in (0, 1].
pub fn parse_mu(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|m| m.is_finite() && *m > 0.0 && *m <= 1.0)
        .ok_or_else(|| format!("mu: `{v}` is not a friction coefficient in (0, 1]"))
}
