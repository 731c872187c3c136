//! The solver's soft deadline (`SqpSettings::deadline_s`), on the cycle whose dual residual
//! stalls: `examples/lg-rhp-cs2-1059-cycle6.problem.json` (LG-RHP with viability on the CS2 test
//! terrain 1059, cycle 6, guided warm start; docs/solver.md "Known limits"). Without a deadline
//! it iterates on towards the optimum for seconds; with one already past, it must stop at the
//! first feasible iterate, and only there: never before a feasible point exists.
//!
//! No wall-clock figure is asserted: a deadline of a nanosecond is past at every check, one of
//! a million seconds never is, so what the solver does is the same on any machine.

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::solve::solve_problem;
use lgrhp_ocp::SolveOptions;
use lgrhp_sqp::SqpSettings;

mod common;
use common::example;

fn opts(max_iterations: usize, deadline_s: Option<f64>) -> SolveOptions {
    SolveOptions {
        settings: SqpSettings {
            max_iterations,
            deadline_s,
            // iterations, not the wall clock, end the solves without a deadline
            ..SqpSettings::data()
        },
        ..SolveOptions::default()
    }
}

#[test]
fn a_past_deadline_stops_at_the_first_feasible_iterate_and_not_before() {
    let p = example("lg-rhp-cs2-1059-cycle6.problem.json");
    let tol = SqpSettings::data().tol_primal;
    let early = solve_problem(&p, &opts(40, Some(1e-9))).expect("solvable");
    let full = solve_problem(&p, &opts(40, None)).expect("solvable");
    let never = solve_problem(&p, &opts(40, Some(1e6))).expect("solvable");

    // the warm start is far from feasible (the guided start violates the dynamics): the
    // deadline does not stop the solve before a feasible point exists
    assert_eq!(early.result.status, "near_optimal");
    assert!(
        early.result.iterations >= 2,
        "stopped after {} iterations",
        early.result.iterations
    );
    assert!(
        early.sqp.kkt.primal <= tol,
        "primal {}",
        early.sqp.kkt.primal
    );
    // and it stopped at the first one: every iterate before it (the log holds each
    // iteration's residuals at the point it started from) exceeds the tolerance
    let before: Vec<f64> = early.sqp.log.iter().map(|l| l.kkt.primal).collect();
    assert_eq!(before.len(), early.result.iterations);
    assert!(
        before.iter().all(|&r| r > tol),
        "a feasible iterate before the stop: {before:?}"
    );
    assert!(early.result.iterations < full.result.iterations);
    let mut q = p.clone();
    q.warm_start = None;
    let rep = check_plan(&q, &early.result.plan).expect("checkable");
    assert!(rep.passes(1e-6), "worst {:?}", rep.worst());

    // the same iterates: more of them can only improve the best feasible point
    assert!(
        full.result.objective <= early.result.objective + 1e-9,
        "{} after {} iterations, {} after {}",
        full.result.objective,
        full.result.iterations,
        early.result.objective,
        early.result.iterations
    );
    // a deadline that never comes changes nothing
    assert_eq!(never.result.status, full.result.status);
    assert_eq!(never.result.iterations, full.result.iterations);
    assert_eq!(never.result.objective, full.result.objective);
}
