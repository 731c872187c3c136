//! Robustness of the cycle solver over many generated cycle problems.
//!
//! A small receding-horizon rollout (formulation 4; the real RHP crate comes later) walks the moderate
//! terrain of several seeds with a 4-step horizon and cold starts: cycle r plans over contact patches
//! r … r+3 and executes the first step (the next state is knot 24 of the plan, the swing foot moves to the
//! first landing and stands on contact patch r, the swing foot alternates). Every state reached is then
//! solved again with horizons of 1 (goal cost, no local objective), 2, 3 and 4 steps, cold and warm
//! (warm = the cold plan of the same horizon two cycles before, when the same foot swung, translated by
//! how far the CoM has moved since: the authors' warm start, formulation §1.8; none at cycles 0 and 1). The test asserts the convergence rates and checks every converged plan with the
//! independent checker, prints a table and writes it to `target/robustness_report.md`.
//!
//! Run with `cargo test --release -p lgrhp-ocp --test robustness -- --nocapture`; in debug it is far
//! too slow. `LGRHP_ROBUSTNESS_SEEDS` and `LGRHP_ROBUSTNESS_CYCLES` override the size of the run,
//! `LGRHP_ROBUSTNESS_TIME_LIMIT` the solver's time limit (seconds). Failed problems are written to
//! `target/robustness_failures/` for `lgrhp solve`.
#![allow(clippy::too_many_lines)] // a sweep reads top to bottom

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::io::{CycleProblemJson, CycleResultJson, FeetJson, PlanJson, StateJson};
use lgrhp_ocp::warm::translate_plan;
use lgrhp_ocp::{solve_problem, SolveOptions};
use lgrhp_terrain::generate::{moderate, MovingTerrain};
use lgrhp_terrain::Patch;

/// Seeds of the terrains walked (the default keeps the CI run to a few minutes; the report in
/// docs/solver.md comes from `LGRHP_ROBUSTNESS_SEEDS=8 LGRHP_ROBUSTNESS_CYCLES=8`).
const SEEDS: u64 = 3;
/// Cycles per rollout.
const CYCLES: usize = 5;
/// Horizon of the rollout.
const ROLLOUT_HORIZON: usize = 4;
/// Required convergence rate, cold and warm (measured: see docs/solver.md; the rate asked of the
/// solver is higher, this bar catches regressions).
const MIN_RATE: f64 = 0.9;
/// Tolerance of the independent checker on converged plans.
const CHECK_TOL: f64 = 1e-6;
/// Solver time limit (s). The default (realtime) preset's time limit is a real-time budget, not a
/// robustness criterion, and a wall-clock limit would make the outcome depend on the machine's load (with
/// the 2 s it once had, every cold 4-step solve stopped with `time_limit` and no rollout got past cycle 0).
/// The iteration limit still applies; solves over the preset's time limit are counted in the table.
const TIME_LIMIT_S: f64 = 600.0;

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    match std::env::var(name) {
        Ok(s) => s
            .parse()
            .unwrap_or_else(|_| panic!("{name}={s} does not parse")),
        Err(_) => default,
    }
}

fn patch_json(p: &Patch) -> Vec<Vec<f64>> {
    p.vertices_array().iter().map(|v| v.to_vec()).collect()
}

/// Where the robot stands at the start of a cycle.
#[derive(Clone, Debug)]
struct RobotState {
    state: StateJson,
    feet: FeetJson,
    left_patch: Patch,
    right_patch: Patch,
    swing_left: bool,
}

impl RobotState {
    fn initial(t: &MovingTerrain) -> Self {
        RobotState {
            state: StateJson {
                com: [0.0, 0.0, 0.75],
                com_vel: [0.0; 3],
                ang_mom: [0.0; 3],
            },
            feet: FeetJson {
                left: [0.0, 0.1, 0.0],
                right: [0.0, -0.1, 0.0],
            },
            left_patch: t.left_start.clone(),
            right_patch: t.right_start.clone(),
            swing_left: true,
        }
    }

    /// The problem of cycle `r` with an `n`-step horizon (contact patches r … r+n−1), default goal.
    fn problem(&self, t: &MovingTerrain, r: usize, n: usize) -> CycleProblemJson {
        CycleProblemJson {
            left_patch: patch_json(&self.left_patch),
            right_patch: patch_json(&self.right_patch),
            horizon: t.horizon(r, n).iter().map(patch_json).collect(),
            state: self.state.clone(),
            feet: self.feet.clone(),
            swing: if self.swing_left { "left" } else { "right" }.to_string(),
            goal: None,
            local_objective: None,
            warm_start: None,
        }
    }

    /// Executes the first step of a plan of cycle `r`: knot 24, the first landing on contact patch r.
    fn advance(&self, t: &MovingTerrain, r: usize, plan: &PlanJson) -> Self {
        let k = &plan.knots[24];
        let mut next = self.clone();
        next.state = StateJson {
            com: k.com,
            com_vel: k.com_vel,
            ang_mom: k.ang_mom,
        };
        if self.swing_left {
            next.feet.left = plan.landings[0];
            next.left_patch = t.patches[r].clone();
        } else {
            next.feet.right = plan.landings[0];
            next.right_patch = t.patches[r].clone();
        }
        next.swing_left = !self.swing_left;
        next
    }
}

/// One solve of one problem.
#[derive(Clone, Debug)]
struct Outcome {
    seed: u64,
    cycle: usize,
    n: usize,
    warm: bool,
    status: lgrhp_ocp::io::CycleStatus,
    iterations: usize,
    solve_ms: f64,
    worst: Option<(String, f64)>,
    /// For converged plans: the checker's worst family and violation, when above the tolerance.
    check_failure: Option<String>,
    /// The problem, kept when the solve failed (written to `target/robustness_failures/`).
    problem: Option<CycleProblemJson>,
}

impl Outcome {
    fn converged(&self) -> bool {
        self.status.is_success()
    }

    fn describe(&self) -> String {
        let w = match &self.worst {
            Some((name, v)) => format!("{name} {v:.2e}"),
            None => "-".into(),
        };
        format!(
            "seed {} cycle {} n {} {}: {} after {} it, {:.0} ms, worst {}",
            self.seed,
            self.cycle,
            self.n,
            if self.warm { "warm" } else { "cold" },
            self.status,
            self.iterations,
            self.solve_ms,
            w
        )
    }
}

fn solve(
    problem: &CycleProblemJson,
    opts: &SolveOptions,
    (seed, cycle, n, warm): (u64, usize, usize, bool),
) -> (Outcome, PlanJson) {
    let sol = solve_problem(problem, opts)
        .unwrap_or_else(|e| panic!("seed {seed} cycle {cycle} n {n}: bad problem: {e:?}"));
    let r: CycleResultJson = sol.result;
    let mut out = Outcome {
        seed,
        cycle,
        n,
        warm,
        status: r.status,
        iterations: r.iterations,
        solve_ms: r.solve_ms,
        worst: r.worst_constraint.map(|w| (w.name, w.violation)),
        check_failure: None,
        problem: None,
    };
    if !out.converged() {
        out.problem = Some(problem.clone());
    }
    if out.converged() {
        let mut checked = problem.clone();
        checked.warm_start = None;
        match check_plan(&checked, &r.plan) {
            Ok(rep) if rep.passes(CHECK_TOL) => {}
            Ok(rep) => {
                let (fam, v) = rep.worst().unwrap_or(("?", f64::NAN));
                let at = rep.locations.get(fam).cloned().unwrap_or_default();
                out.check_failure = Some(format!("{fam} {v:.2e} at {at}"));
            }
            Err(e) => out.check_failure = Some(format!("checker error: {e}")),
        }
    }
    (out, r.plan)
}

/// The rollout of one seed and the re-solves of every state it reaches.
fn run_seed(seed: u64, cycles: usize, opts: &SolveOptions) -> (Vec<Outcome>, Option<String>) {
    let terrain = moderate(seed, cycles + ROLLOUT_HORIZON - 1);
    let mut robot = RobotState::initial(&terrain);
    let mut outcomes = Vec::new();
    // Cold plans and initial CoM of the last two cycles, per horizon (index n − 1).
    let mut history: Vec<(Vec<Option<PlanJson>>, [f64; 3])> = Vec::new();
    for r in 0..cycles {
        let mut cold_plans: Vec<Option<PlanJson>> = vec![None; ROLLOUT_HORIZON];
        for n in 1..=ROLLOUT_HORIZON {
            let problem = robot.problem(&terrain, r, n);
            // Cold. For n = 4 this is the rollout's own solve.
            let (out, plan) = solve(&problem, opts, (seed, r, n, false));
            if out.converged() {
                cold_plans[n - 1] = Some(plan);
            }
            outcomes.push(out);
            // Warm from the cold plan of the same horizon two cycles before, translated.
            let before = history.len().checked_sub(2).map(|i| &history[i]);
            if let Some((Some(p), com)) = before.map(|(plans, com)| (&plans[n - 1], com)) {
                let c = robot.state.com;
                let t = [c[0] - com[0], c[1] - com[1], c[2] - com[2]];
                let mut warm = problem.clone();
                warm.warm_start = Some(translate_plan(p, t));
                let (out, _) = solve(&warm, opts, (seed, r, n, true));
                outcomes.push(out);
            }
        }
        let com_now = robot.state.com;
        match &cold_plans[ROLLOUT_HORIZON - 1] {
            Some(plan) => robot = robot.advance(&terrain, r, plan),
            None => {
                return (
                    outcomes,
                    Some(format!(
                        "seed {seed}: rollout stopped at cycle {r} (4-step cold solve failed)"
                    )),
                )
            }
        }
        history.push((cold_plans, com_now));
    }
    (outcomes, None)
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    if v.len() % 2 == 1 {
        v[m]
    } else {
        0.5 * (v[m - 1] + v[m])
    }
}

#[test]
fn cycle_solver_robustness_over_rollouts() {
    let seeds: u64 = env_or("LGRHP_ROBUSTNESS_SEEDS", SEEDS);
    let cycles: usize = env_or("LGRHP_ROBUSTNESS_CYCLES", CYCLES);
    let mut opts = SolveOptions::default();
    opts.settings.time_limit_s = env_or("LGRHP_ROBUSTNESS_TIME_LIMIT", TIME_LIMIT_S);

    let t0 = Instant::now();
    let threads = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(2)
        .min(seeds as usize)
        .max(1);
    let next = AtomicUsize::new(0);
    type SeedResult = (Vec<Outcome>, Option<String>);
    let results: Mutex<BTreeMap<u64, SeedResult>> = Mutex::new(BTreeMap::new());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| loop {
                let seed = next.fetch_add(1, Ordering::SeqCst) as u64;
                if seed >= seeds {
                    break;
                }
                let res = run_seed(seed, cycles, &opts);
                eprintln!(
                    "seed {seed} done at {:.1} s: {} solves",
                    t0.elapsed().as_secs_f64(),
                    res.0.len()
                );
                results
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .insert(seed, res);
            });
        }
    });
    let wall = t0.elapsed().as_secs_f64();
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    let all: Vec<&Outcome> = results.values().flat_map(|(o, _)| o).collect();
    let stops: Vec<&String> = results.values().filter_map(|(_, s)| s.as_ref()).collect();

    // Table.
    let budget_ms = 1e3 * SolveOptions::default().settings.time_limit_s;
    let mut table = String::new();
    let _ = writeln!(
        table,
        "| n | problems | cold converged | warm problems | warm converged | median cold it | median warm it | median cold ms | median warm ms | cold > {budget_ms:.0} ms | warm > {budget_ms:.0} ms |"
    );
    let _ = writeln!(table, "|---|---|---|---|---|---|---|---|---|---|---|");
    let rate = |o: &[&Outcome]| {
        let c = o.iter().filter(|x| x.converged()).count();
        (c, o.len())
    };
    for n in 1..=ROLLOUT_HORIZON {
        let cold: Vec<&Outcome> = all
            .iter()
            .copied()
            .filter(|o| o.n == n && !o.warm)
            .collect();
        let warm: Vec<&Outcome> = all.iter().copied().filter(|o| o.n == n && o.warm).collect();
        let (cc, ct) = rate(&cold);
        let (wc, wt) = rate(&warm);
        let it = |v: &[&Outcome]| median(v.iter().map(|o| o.iterations as f64).collect());
        let ms = |v: &[&Outcome]| median(v.iter().map(|o| o.solve_ms).collect());
        let over = |v: &[&Outcome]| v.iter().filter(|o| o.solve_ms > budget_ms).count();
        let _ = writeln!(
            table,
            "| {n} | {ct} | {cc} ({:.1} %) | {wt} | {wc} ({:.1} %) | {:.0} | {:.0} | {:.0} | {:.0} | {} | {} |",
            100.0 * cc as f64 / ct.max(1) as f64,
            100.0 * wc as f64 / wt.max(1) as f64,
            it(&cold),
            it(&warm),
            ms(&cold),
            ms(&warm),
            over(&cold),
            over(&warm),
        );
    }
    let cold: Vec<&Outcome> = all.iter().copied().filter(|o| !o.warm).collect();
    let warm: Vec<&Outcome> = all.iter().copied().filter(|o| o.warm).collect();
    let (cc, ct) = rate(&cold);
    let (wc, wt) = rate(&warm);
    let _ = writeln!(
        table,
        "| all | {ct} | {cc} ({:.1} %) | {wt} | {wc} ({:.1} %) | | | | | | |",
        100.0 * cc as f64 / ct.max(1) as f64,
        100.0 * wc as f64 / wt.max(1) as f64
    );

    let failures: Vec<&&Outcome> = all.iter().filter(|o| !o.converged()).collect();
    let bad_checks: Vec<&&Outcome> = all.iter().filter(|o| o.check_failure.is_some()).collect();
    let mut report = format!(
        "# Cycle solver robustness\n\n{seeds} seeds (moderate terrain) x {cycles} cycles, rollout horizon \
         {ROLLOUT_HORIZON}, cold rollout; each state re-solved with n = 1..{ROLLOUT_HORIZON}, cold and warm \
         (warm = the cold plan of the same n two cycles before, translated). Solver: SolveOptions::default() with \
         time_limit_s = {} s. {threads} threads, wall time {wall:.1} s.\n\n{table}",
        opts.settings.time_limit_s
    );
    if !stops.is_empty() {
        let _ = writeln!(report, "\nRollouts stopped early:");
        for s in &stops {
            let _ = writeln!(report, "- {s}");
        }
    }
    if !failures.is_empty() {
        let _ = writeln!(report, "\nFailed solves:");
        for o in &failures {
            let _ = writeln!(report, "- {}", o.describe());
        }
    }
    if !bad_checks.is_empty() {
        let _ = writeln!(
            report,
            "\nConverged plans failing check_plan at {CHECK_TOL:e}:"
        );
        for o in &bad_checks {
            let _ = writeln!(
                report,
                "- {}: {}",
                o.describe(),
                o.check_failure.as_deref().unwrap_or("")
            );
        }
    }
    println!("\n{report}");
    let target = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target");
    std::fs::create_dir_all(&target).expect("create target/");
    std::fs::write(target.join("robustness_report.md"), &report).expect("write the report");
    let fail_dir = target.join("robustness_failures");
    let _ = std::fs::remove_dir_all(&fail_dir);
    if !failures.is_empty() {
        std::fs::create_dir_all(&fail_dir).expect("create target/robustness_failures/");
        for o in &failures {
            let name = format!(
                "seed{}_cycle{}_n{}_{}.problem.json",
                o.seed,
                o.cycle,
                o.n,
                if o.warm { "warm" } else { "cold" }
            );
            let text = serde_json::to_string_pretty(&o.problem).expect("problem serialises");
            std::fs::write(fail_dir.join(name), text).expect("write a failed problem");
        }
        println!("failed problems written to {}", fail_dir.display());
    }

    assert!(
        ct + wt >= 40,
        "only {ct} cold and {wt} warm problems (rollouts stopped early?)"
    );
    assert!(
        bad_checks.is_empty(),
        "{} converged plans fail check_plan",
        bad_checks.len()
    );
    assert!(
        cc as f64 >= MIN_RATE * ct as f64,
        "cold convergence {cc}/{ct} below {MIN_RATE}"
    );
    assert!(
        wc as f64 >= MIN_RATE * wt as f64,
        "warm convergence {wc}/{wt} below {MIN_RATE}"
    );
}
