//! End-to-end solves of the reference cycles `seed0_n{1,2,4}`: cold starts with the default
//! options against the IPOPT objectives, the exact friction cone against the pyramid, and a warm
//! start from a solved plan after a small change of the initial state.
//!
//! Every solve is checked by the project's own checker (`lgrhp_ocp::check`) at 1e-6. The
//! realtime preset's 10 s wall-clock limit is lifted ([`UNTIMED_S`]): these tests are about
//! iterations and plans, and a loaded machine must not fail them. The solves run one at a time
//! (see [`serial`]) so that the printed times mean something.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

use lgrhp_ocp::check::{check_plan, format_report, CheckReport};
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, CycleSolution, FrictionModel, SolveOptions};

/// Violation tolerance of every checker pass.
const CHECK_TOL: f64 = 1e-6;
/// Relative agreement of the checker's recomputed objective with the reported one.
const OBJECTIVE_REL_TOL: f64 = 1e-9;
/// How much the cone objective may exceed the pyramid one (relative): "a few per cent".
const CONE_MAX_EXCESS: f64 = 0.03;

/// The wall-clock limit of every solve here: none in practice.
const UNTIMED_S: f64 = 3600.0;

/// Held while solving, so that solves do not run concurrently.
fn serial() -> MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// `shared/reference/cases`: beside the workspace, else from `LGRHP_SHARED` (the shared
/// directory).
fn cases_dir() -> PathBuf {
    let mut tried =
        vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/cases")];
    if let Ok(shared) = std::env::var("LGRHP_SHARED") {
        tried.push(PathBuf::from(shared).join("reference/cases"));
    }
    tried
        .iter()
        .find(|d| d.join("seed0_n1.ipopt.json").is_file())
        .cloned()
        .unwrap_or_else(|| {
            panic!("IPOPT reference cases not found; tried {tried:?} (set LGRHP_SHARED to the shared directory)")
        })
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// The example problem `examples/seed0_n{n}.problem.json`.
fn problem(n: usize) -> CycleProblemJson {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(format!("seed0_n{n}.problem.json"));
    serde_json::from_value(read_json(&path))
        .unwrap_or_else(|e| panic!("{} is not a cycle problem: {e}", path.display()))
}

/// The IPOPT objective of `seed0_n{n}`, read from the raw JSON (the files are not complete
/// `CycleResultJson`s: they lack `solve_ms`).
fn ipopt_objective(n: usize) -> f64 {
    let path = cases_dir().join(format!("seed0_n{n}.ipopt.json"));
    let v = read_json(&path);
    assert_eq!(
        v["status"],
        "converged",
        "{}: IPOPT did not converge",
        path.display()
    );
    v["objective"]
        .as_f64()
        .unwrap_or_else(|| panic!("{} has no numeric objective", path.display()))
}

fn solve(p: &CycleProblemJson, friction: FrictionModel) -> CycleSolution {
    let opts = SolveOptions {
        friction,
        ..SolveOptions::default()
    };
    solve_with(p, &opts, &format!("{} friction", friction.name()))
}

/// One solve with the given options, serialised (see [`serial`]), with a one-line summary.
fn solve_with(p: &CycleProblemJson, opts: &SolveOptions, tag: &str) -> CycleSolution {
    let mut opts = opts.clone();
    opts.settings.time_limit_s = UNTIMED_S;
    let _guard = serial();
    let sol = solve_problem(p, &opts).expect("the problem is valid");
    let r = &sol.result;
    println!(
        "{tag}: {} in {} iterations, {:.1} ms, objective {:.9}",
        r.status, r.iterations, r.solve_ms, r.objective
    );
    sol
}

/// Asserts the solve converged, runs the checker on its plan, asserts it passes at
/// [`CHECK_TOL`] and recomputes the reported objective.
fn assert_converged_and_checked(
    tag: &str,
    p: &CycleProblemJson,
    sol: &CycleSolution,
) -> CheckReport {
    let r = &sol.result;
    assert_eq!(
        r.status, "converged",
        "{tag}: status {} after {} iterations ({:.1} ms), worst constraint {:?}, kkt {:?}",
        r.status, r.iterations, r.solve_ms, r.worst_constraint, r.kkt
    );
    let report =
        check_plan(p, &r.plan).unwrap_or_else(|e| panic!("{tag}: plan cannot be checked: {e}"));
    println!("{tag}:\n{}", format_report(&report));
    assert!(
        report.passes(CHECK_TOL),
        "{tag}: checker fails at {CHECK_TOL:e}: worst {:?} at {:?}",
        report.worst(),
        report
            .worst()
            .and_then(|(family, _)| report.locations.get(family))
    );
    let rel = (report.objective - r.objective).abs() / r.objective.abs().max(1e-300);
    assert!(
        rel <= OBJECTIVE_REL_TOL,
        "{tag}: checker objective {:.12} differs from the reported {:.12} (relative {rel:.2e})",
        report.objective,
        r.objective
    );
    report
}

/// Cold start, default options: converged, checked, no worse than IPOPT by more than `rel_slack`.
fn cold_case(n: usize, rel_slack: f64) {
    let tag = format!("seed0_n{n}");
    let p = problem(n);
    assert!(
        p.warm_start.is_none(),
        "{tag}: the example problem must be a cold start"
    );
    let sol = solve(&p, FrictionModel::Pyramid);
    assert_converged_and_checked(&tag, &p, &sol);
    let ipopt = ipopt_objective(n);
    let ours = sol.result.objective;
    println!(
        "{tag}: objective {ours:.9}, IPOPT {ipopt:.9}, ratio {:.6}",
        ours / ipopt
    );
    assert!(
        ours <= ipopt * (1.0 + rel_slack),
        "{tag}: objective {ours:.9} exceeds IPOPT's {ipopt:.9} by more than {:.1} %",
        rel_slack * 100.0
    );
}

#[test]
fn seed0_n1_cold_matches_ipopt() {
    cold_case(1, 0.005);
}

#[test]
fn seed0_n2_cold_matches_ipopt() {
    cold_case(2, 0.005);
}

/// IPOPT's n4 solution violates the relative-foot constraints of steps 3 and 4 (see the cases'
/// README), so a correct solution may differ more: 1 %.
#[test]
fn seed0_n4_cold_matches_ipopt() {
    cold_case(4, 0.01);
}

/// The exact cone lies inside the pyramid: its plan passes the pyramid checker, and its
/// objective is no lower and only slightly higher.
fn cone_case(n: usize) {
    let tag = format!("seed0_n{n} cone");
    let p = problem(n);
    let pyramid = solve(&p, FrictionModel::Pyramid);
    assert_converged_and_checked(&format!("seed0_n{n} pyramid"), &p, &pyramid);
    let cone = solve(&p, FrictionModel::Cone);
    assert_converged_and_checked(&tag, &p, &cone);
    let (oc, op) = (cone.result.objective, pyramid.result.objective);
    println!(
        "{tag}: objective {oc:.9}, pyramid {op:.9}, ratio {:.6}",
        oc / op
    );
    assert!(
        oc >= op - 1e-6,
        "{tag}: objective {oc:.9} is below the pyramid's {op:.9}, but the cone is tighter"
    );
    assert!(
        oc <= op * (1.0 + CONE_MAX_EXCESS),
        "{tag}: objective {oc:.9} exceeds the pyramid's {op:.9} by more than {:.0} %",
        CONE_MAX_EXCESS * 100.0
    );
}

#[test]
fn seed0_n1_cone_inside_pyramid() {
    cone_case(1);
}

#[test]
fn seed0_n2_cone_inside_pyramid() {
    cone_case(2);
}

/// Solve n2, push the initial forward velocity by 3 cm/s and solve again from the first plan: it
/// converges, faster than the cold solve, to a plan that passes the checker.
#[test]
fn seed0_n2_warm_start_after_state_change() {
    let mut p = problem(2);
    let cold = solve(&p, FrictionModel::Pyramid);
    assert_converged_and_checked("seed0_n2 cold", &p, &cold);

    p.state.com_vel[0] += 0.03;
    p.warm_start = Some(cold.result.plan.clone());
    let warm = solve(&p, FrictionModel::Pyramid);
    assert!(
        warm.result.solver.as_ref().is_some_and(|s| s.warm_started),
        "the second solve should report a warm start: {:?}",
        warm.result.solver
    );
    assert_converged_and_checked("seed0_n2 warm (com_vel.x + 0.03)", &p, &warm);
    assert!(
        warm.result.iterations < cold.result.iterations,
        "warm start took {} iterations, the cold solve {}",
        warm.result.iterations,
        cold.result.iterations
    );
}

/// Asserts that two solves' objectives agree to `rel_tol` relative to the second.
fn assert_objectives_agree(what: &str, a: &CycleSolution, b: &CycleSolution, rel_tol: f64) {
    let rel = (a.result.objective - b.result.objective).abs() / b.result.objective;
    assert!(
        rel < rel_tol,
        "{what}: objectives differ, {:.9} and {:.9}",
        a.result.objective,
        b.result.objective
    );
}

/// The default options with these solver settings.
fn with_settings(settings: lgrhp_sqp::SqpSettings) -> SolveOptions {
    SolveOptions {
        settings,
        ..SolveOptions::default()
    }
}

/// Clarabel's two LDLᵀ backends (faer's supernodal, the default, and QDLDL) solve the same
/// QPs: the SQP takes the same path and ends at the same plan. (Without the active-set steps,
/// which take a QP's exact solution where the interior point's differs from it along the
/// corner-force redistributions the objective leaves nearly flat, so whether a step is
/// predicted, and the plan along those directions, may differ with the backend.)
#[test]
fn seed0_n2_ldl_backends_agree() {
    use lgrhp_sqp::{QpLinearSolver, SqpSettings};
    let p = problem(2);
    let ip_only = SqpSettings {
        active_set_steps: false,
        ..SqpSettings::default()
    };
    let faer = solve_with(&p, &with_settings(ip_only.clone()), "seed0_n2 faer");
    let qdldl = solve_with(
        &p,
        &with_settings(SqpSettings {
            qp_linear_solver: QpLinearSolver::Qdldl,
            ..ip_only
        }),
        "seed0_n2 qdldl",
    );
    assert_converged_and_checked("seed0_n2 faer", &p, &faer);
    assert_converged_and_checked("seed0_n2 qdldl", &p, &qdldl);
    assert_eq!(
        faer.result.iterations, qdldl.result.iterations,
        "the backends took different SQP paths"
    );
    assert_objectives_agree("faer against qdldl", &faer, &qdldl, 1e-7);
    // the motion agrees closely; the corner forces are determined only up to redistributions
    // the objective leaves nearly flat, and the interior point lands on a point of that face
    // which depends on the screened rows in each QP (the working set follows the steps, which
    // the backends round differently), so their sums and moments match, not each corner
    let (a, b) = (&faer.result.plan, &qdldl.result.plan);
    let worst = |f: &dyn Fn(&lgrhp_ocp::io::PlanJson) -> Vec<f64>| {
        f(a).iter()
            .zip(f(b).iter())
            .fold(0.0f64, |m, (u, v)| m.max((u - v).abs()))
    };
    let motion = worst(&|p| {
        p.knots
            .iter()
            .flat_map(|k| k.com.iter().chain(&k.com_vel).copied().collect::<Vec<_>>())
            .chain(p.durations.iter().copied())
            .chain(p.landings.iter().flatten().copied())
            .collect()
    });
    assert!(
        motion < 1e-5,
        "CoM, velocity, durations or landings differ by {motion:.2e}"
    );
    let momentum = worst(&|p| p.knots.iter().flat_map(|k| k.ang_mom).collect());
    assert!(
        momentum < 1e-4,
        "angular momentum differs by {momentum:.2e}"
    );
    let total_force = worst(&|p| {
        p.knots
            .iter()
            .flat_map(|k| {
                let mut s = [0.0; 3];
                for f in k.forces.left.iter().chain(&k.forces.right) {
                    for (sk, fk) in s.iter_mut().zip(f) {
                        *sk += fk;
                    }
                }
                s
            })
            .collect()
    });
    eprintln!(
        "backends: motion {motion:.2e}, momentum {momentum:.2e}, total force {total_force:.2e}"
    );
    assert!(
        total_force < 1e-2,
        "total contact force differs by {total_force:.2e} N"
    );
}

/// The neighbouring n = 4 problem of the cycle bench: its first full step is rejected for the
/// curvature of the bilinear moment rows; the second-order correction from the first iteration
/// (the default) rescues it and the solve needs fewer iterations than with the correction
/// held back to iteration 12, as before.
#[test]
fn seed0_n4_warm_second_order_correction_from_the_start() {
    use lgrhp_sqp::SqpSettings;
    let mut p = problem(4);
    let cold = solve(&p, FrictionModel::Pyramid);
    assert_converged_and_checked("seed0_n4 cold", &p, &cold);
    p.state.com_vel[0] += 0.03;
    p.warm_start = Some(cold.result.plan.clone());
    let early = solve_with(
        &p,
        &SolveOptions::default(),
        "seed0_n4 warm, correction from 0",
    );
    let late = solve_with(
        &p,
        &with_settings(SqpSettings {
            second_order_correction_from: 12,
            ..SqpSettings::default()
        }),
        "seed0_n4 warm, correction from 12",
    );
    assert_converged_and_checked("seed0_n4 warm (correction from 0)", &p, &early);
    assert_converged_and_checked("seed0_n4 warm (correction from 12)", &p, &late);
    assert!(
        early.result.iterations < late.result.iterations,
        "correction from the start: {} iterations, from 12: {}",
        early.result.iterations,
        late.result.iterations
    );
}

/// Neighbouring n = 4 problems (the lateral CoM velocity or position moved) whose full steps the
/// merit rejects: the second-order correction and the final polish as projections onto the
/// step's active set (the default) reach the same plan as the full QPs with fewer
/// interior-point iterations in all.
#[test]
fn seed0_n4_warm_active_set_corrections_save_interior_point_iterations() {
    use lgrhp_sqp::SqpSettings;
    let base = problem(4);
    let cold = solve(&base, FrictionModel::Pyramid);
    assert_converged_and_checked("seed0_n4 cold", &base, &cold);
    let qp_iterations =
        |s: &CycleSolution| s.result.solver.as_ref().expect("solver info").qp_iterations;
    for (tag, field, axis, delta) in [
        ("com_vel.y + 0.03", "com_vel", 1, 0.03),
        ("com.y + 0.01", "com", 1, 0.01),
    ] {
        let mut p = base.clone();
        match field {
            "com_vel" => p.state.com_vel[axis] += delta,
            _ => p.state.com[axis] += delta,
        }
        p.warm_start = Some(cold.result.plan.clone());
        let cheap = solve_with(&p, &SolveOptions::default(), tag);
        let full = solve_with(
            &p,
            &with_settings(SqpSettings {
                active_set_corrections: false,
                ..SqpSettings::default()
            }),
            tag,
        );
        assert_converged_and_checked(&format!("{tag}, active-set corrections"), &p, &cheap);
        assert_converged_and_checked(&format!("{tag}, full-QP corrections"), &p, &full);
        assert_objectives_agree(
            &format!("{tag}: active set against full QPs"),
            &cheap,
            &full,
            1e-6,
        );
        assert!(
            qp_iterations(&cheap) < qp_iterations(&full),
            "{tag}: {} interior-point iterations with active-set corrections, {} without",
            qp_iterations(&cheap),
            qp_iterations(&full)
        );
    }
}

/// Cycles 2 and 3 of a long-n4 walk on the demo terrain `terrains/demo/moderate.json`
/// (warm-started from the plan of two cycles before, as the receding-horizon loop does): the
/// active-set steps (each QP first solved on the last step's active set and taken only if it is
/// the QP's solution) reach the same plan with fewer interior-point iterations: never more on
/// either cycle, and at least 10 % fewer over the two (with the corner forces' proximal weight,
/// late 2026-12-17: 457 and 120 against 457 and 222; before it, 448 and 285 against 595 and 397).
#[test]
fn receding_horizon_warm_starts_active_set_steps_save_interior_point_iterations() {
    use lgrhp_sqp::SqpSettings;
    let qp_iterations =
        |s: &CycleSolution| s.result.solver.as_ref().expect("solver info").qp_iterations;
    let (mut with_steps, mut without) = (0, 0);
    for cycle in [2, 3] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!(
            "../../examples/long-n4-moderate-seed1-cycle{cycle}.problem.json"
        ));
        let p: CycleProblemJson = serde_json::from_value(read_json(&path)).unwrap();
        assert!(
            p.warm_start.is_some(),
            "{}: a warm-started cycle",
            path.display()
        );
        let tag = format!("long-n4 cycle {cycle}");
        let steps = solve_with(&p, &SolveOptions::default(), &tag);
        let ip = solve_with(
            &p,
            &with_settings(SqpSettings {
                active_set_steps: false,
                ..SqpSettings::default()
            }),
            &tag,
        );
        assert_converged_and_checked(&format!("{tag}, active-set steps"), &p, &steps);
        assert_converged_and_checked(&format!("{tag}, interior-point steps"), &p, &ip);
        assert_objectives_agree(&format!("{tag}: steps against IP"), &steps, &ip, 1e-6);
        assert!(
            qp_iterations(&steps) <= qp_iterations(&ip),
            "{tag}: {} interior-point iterations with active-set steps, {} without",
            qp_iterations(&steps),
            qp_iterations(&ip)
        );
        with_steps += qp_iterations(&steps);
        without += qp_iterations(&ip);
    }
    assert!(
        10 * with_steps < 9 * without,
        "cycles 2 and 3: {with_steps} interior-point iterations with active-set steps, {without} without"
    );
}
