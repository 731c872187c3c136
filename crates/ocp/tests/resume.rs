//! `resume_problem` continues a solve stopped at a limit from its iterate and multipliers
//! (LG-RHP's rescues begin in one cycle and go on in the next, docs/oracle.md): on the cold
//! n = 3 rescue of `examples/cs2-1054-cycle5-rescue-n3.problem.json`, a solve stopped after a
//! few iterations and resumed ends at the plan of the solve that was never stopped.
//!
//! Iterations, not the wall clock, stop the first part (the `data` preset's time limit).

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::{resume_problem, solve_problem, SolveOptions};
use lgrhp_sqp::SqpSettings;

mod common;
use common::example;

fn opts(max_iterations: usize) -> SolveOptions {
    SolveOptions {
        settings: SqpSettings {
            max_iterations,
            ..SqpSettings::data()
        },
        ..SolveOptions::default()
    }
}

#[test]
fn a_stopped_solve_resumed_ends_at_the_plan_of_one_never_stopped() {
    let problem = example("cs2-1054-cycle5-rescue-n3.problem.json");
    let full = solve_problem(&problem, &opts(SqpSettings::data().max_iterations)).unwrap();
    assert_eq!(full.result.status, "converged");
    let stopped = solve_problem(&problem, &opts(4)).unwrap();
    assert_eq!(stopped.result.status, "iteration_limit");
    assert_eq!(stopped.sqp.iterations, 4);
    let resumed = resume_problem(&problem, &opts(100), &stopped.sqp).unwrap();
    assert_eq!(resumed.result.status, "converged");
    let rep = check_plan(&problem, &resumed.result.plan).unwrap();
    assert!(rep.passes(1e-6), "{:?}", rep.worst());
    let rel = (resumed.result.objective - full.result.objective).abs() / full.result.objective;
    assert!(
        rel < 1e-6,
        "objectives {} and {}",
        resumed.result.objective,
        full.result.objective
    );
    // it went on from where the first part stopped, not from the cold guess: its first
    // iteration starts at the stopped iterate's objective
    let f_stop = stopped.sqp.objective;
    let f0 = resumed.sqp.log[0].objective;
    assert!(
        (f0 - f_stop).abs() <= 1e-9 * f_stop.abs(),
        "resumed at f = {f0}, stopped at f = {f_stop}"
    );
    assert_ne!(f_stop, full.sqp.log[0].objective, "the first part moved");
}

#[test]
fn a_stopped_solve_of_another_problem_is_refused() {
    let problem = example("cs2-1054-cycle5-rescue-n3.problem.json");
    let other = example("seed0_n1.problem.json");
    let stopped = solve_problem(&other, &opts(1)).unwrap();
    let err = resume_problem(&problem, &opts(10), &stopped.sqp).unwrap_err();
    assert_eq!(err.field, "resume");
    assert!(err.message.contains("variables"), "{}", err.message);
}
