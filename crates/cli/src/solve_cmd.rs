//! `lgrhp solve` and `lgrhp check`: one planning cycle, and our checker of a plan.

use std::path::PathBuf;

use clap::Args;
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, FrictionModel, SolveOptions};
use lgrhp_sqp::SqpSettings;

use crate::{parse, parse_json, read_input};

/// Solve one planning cycle: the result JSON on stdout (or --out), a summary line on stderr.
///
/// Exit status: 0 for every solver outcome (see the result's "status"), 2 for bad input.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct SolveArgs {
    /// The cycle's problem (JSON); '-' reads stdin.
    #[arg(value_name = "PROBLEM.json")]
    input: String,
    /// Friction model: pyramid (the authors' outer pyramid), inscribed (the pyramid inside the
    /// cone, mu/sqrt(2) per axis) or cone (the exact cone).
    #[arg(long, value_name = "MODEL", default_value = "pyramid", value_parser = parse::friction)]
    friction: FrictionModel,
    /// Friction coefficient to plan with, in (0, 1] (default 0.3, the formulation's; below it, a
    /// safety margin on the terrain's friction).
    #[arg(long, value_parser = parse::mu)]
    mu: Option<f64>,
    /// Solver preset: realtime, offline or data (data: no wall-clock limit).
    #[arg(long, default_value = "realtime", value_parser = parse::preset_name)]
    preset: String,
    /// Solver settings JSON instead of the preset: fields of SqpSettings, missing ones default.
    #[arg(long, value_name = "FILE", conflicts_with = "preset")]
    settings: Option<String>,
    /// Write the result there instead of stdout.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// One line per SQP iteration on stderr.
    #[arg(long)]
    verbose: bool,
    /// Exact Lagrangian Hessian, clipped to PSD (default: Gauss-Newton).
    #[arg(long)]
    exact_hessian: bool,
    /// Print the result on one line.
    #[arg(long)]
    compact: bool,
}

/// Check a plan against its problem with our own checker (exit 1 if it is violated).
///
/// The friction model and coefficient are those of the result's solver.friction and solver.mu
/// unless given.
#[derive(Args)]
#[command(allow_negative_numbers = true)]
pub struct CheckArgs {
    /// The cycle's problem (JSON); '-' reads stdin.
    #[arg(value_name = "PROBLEM.json")]
    problem: String,
    /// The result of `lgrhp solve` on it (JSON).
    #[arg(value_name = "RESULT.json")]
    result: String,
    /// Largest constraint violation that passes.
    #[arg(long, default_value_t = 1e-6, value_parser = tolerance)]
    tol: f64,
    /// Friction model to check with: pyramid, inscribed or cone (default: the result's).
    #[arg(long, value_name = "MODEL", value_parser = parse::friction)]
    friction: Option<FrictionModel>,
    /// Friction coefficient to check with, in (0, 1] (default: the result's, else 0.3).
    #[arg(long, value_parser = parse::mu)]
    mu: Option<f64>,
}

fn tolerance(v: &str) -> Result<f64, String> {
    v.parse::<f64>()
        .ok()
        .filter(|t| t.is_finite() && *t >= 0.0)
        .ok_or_else(|| "needs a finite non-negative number".to_string())
}

/// `lgrhp check`: `Ok(true)` if the plan passes.
pub fn check(a: &CheckArgs) -> Result<bool, String> {
    let problem: CycleProblemJson =
        read_input(&a.problem).and_then(|t| parse_json(&a.problem, &t))?;
    let result: serde_json::Value =
        read_input(&a.result).and_then(|t| parse_json(&a.result, &t))?;
    let plan: lgrhp_ocp::io::PlanJson = match result.get("plan").cloned() {
        Some(p) => serde_json::from_value(p).map_err(|e| format!("{}: plan: {e}", a.result))?,
        None => return Err(format!("{}: no \"plan\" field", a.result)),
    };
    // the friction model the plan was made with (the result's `solver.friction`), unless given
    let friction = match a.friction {
        Some(f) => f,
        None => match result.pointer("/solver/friction").and_then(|v| v.as_str()) {
            Some(f) => f
                .parse::<FrictionModel>()
                .map_err(|e| format!("{}: solver.friction: {e}", a.result))?,
            None => FrictionModel::Pyramid,
        },
    };
    // and its friction coefficient (`solver.mu`; absent: the formulation's), unless given
    let mu = match a.mu {
        Some(m) => m,
        None => match result.pointer("/solver/mu").and_then(|v| v.as_f64()) {
            Some(m) => {
                parse::mu(&m.to_string()).map_err(|e| format!("{}: solver.mu: {e}", a.result))?
            }
            None => lgrhp_ocp::robot::MU,
        },
    };
    let report = lgrhp_ocp::check::check_plan_with_mu(&problem, &plan, friction, mu)
        .map_err(|e| format!("{}: {e}", a.result))?;
    print!("{}", lgrhp_ocp::check::format_report(&report));
    if report.passes(a.tol) {
        return Ok(true);
    }
    eprintln!(
        "lgrhp: plan violates its constraints by {:.3e} (tolerance {:e})",
        report.max_violation, a.tol
    );
    Ok(false)
}

/// `lgrhp solve`.
pub fn solve(a: &SolveArgs) -> Result<(), String> {
    let mut settings = match &a.settings {
        Some(path) => {
            let s = read_input(path).and_then(|t| parse_json::<SqpSettings>(path, &t))?;
            s.validate().map_err(|e| format!("{path}: {e}"))?;
            s
        }
        None => SqpSettings::preset(&a.preset).ok_or("unknown preset")?,
    };
    settings.verbose |= a.verbose;
    settings.validate().map_err(|e| e.to_string())?;
    let input = &a.input;
    let problem: CycleProblemJson = read_input(input).and_then(|t| parse_json(input, &t))?;
    let options = SolveOptions {
        friction: a.friction,
        settings,
        exact_hessian: a.exact_hessian,
        cancel: None,
        mu: a.mu,
    };
    let sol = solve_problem(&problem, &options).map_err(|e| format!("{input}: {e}"))?;
    let text = if a.compact {
        serde_json::to_string(&sol.result)
    } else {
        serde_json::to_string_pretty(&sol.result)
    }
    .map_err(|e| format!("cannot write the result: {e}"))?;
    match &a.out {
        Some(path) => std::fs::write(path, text + "\n")
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?,
        None => println!("{text}"),
    }
    eprintln!(
        "lgrhp: {} in {} iterations, {:.1} ms, objective {:.6}",
        sol.result.status, sol.result.iterations, sol.result.solve_ms, sol.result.objective
    );
    Ok(())
}
