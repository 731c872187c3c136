//! `resume_problem` goes on with a solve stopped at a limit as if it had not stopped (LG-RHP's
//! rescues begin in one cycle and go on in the next, docs/oracle.md): on the cold n = 3 rescue
//! of `examples/cs2-1054-cycle5-rescue-n3.problem.json`, a solve stopped twice and resumed takes
//! the iterations of the solve that was never stopped and ends at its plan.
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
fn a_stopped_solve_resumed_goes_on_as_if_it_had_not_stopped() {
    let problem = example("cs2-1054-cycle5-rescue-n3.problem.json");
    let full = solve_problem(&problem, &opts(SqpSettings::data().max_iterations)).unwrap();
    assert_eq!(full.result.status, "converged");
    assert!(full.sqp.iterations > 8, "{}", full.sqp.iterations);
    // stopped twice on the way (after the elastic first iteration, and later), resumed to the end
    let first = solve_problem(&problem, &opts(1)).unwrap();
    assert_eq!(first.result.status, "iteration_limit");
    assert!(first.sqp.log[0].elastic, "not the case this test is about");
    let second = resume_problem(&problem, &opts(6), &first.sqp).unwrap();
    assert_eq!(second.result.status, "iteration_limit");
    assert_eq!(second.sqp.iterations, 6);
    assert_eq!(second.sqp.log.len(), 5, "this call's iterations");
    assert_eq!(second.sqp.log[0].iteration, 2);
    let last = resume_problem(
        &problem,
        &opts(SqpSettings::data().max_iterations),
        &second.sqp,
    )
    .unwrap();
    assert_eq!(last.result.status, "converged");
    assert!(last.sqp.state.is_none());
    // the same iterations, the same point: every iteration's objective as the unstopped solve's
    assert_eq!(last.sqp.iterations, full.sqp.iterations);
    let stitched: Vec<f64> = [&first, &second, &last]
        .iter()
        .flat_map(|s| s.sqp.log.iter().map(|l| l.objective))
        .collect();
    let whole: Vec<f64> = full.sqp.log.iter().map(|l| l.objective).collect();
    assert_eq!(stitched.len(), whole.len());
    for (k, (a, b)) in stitched.iter().zip(&whole).enumerate() {
        assert!(
            (a - b).abs() <= 1e-9 * b.abs(),
            "iteration {}: {a} against {b}",
            k + 1
        );
    }
    let dx = last
        .sqp
        .x
        .iter()
        .zip(&full.sqp.x)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(dx <= 1e-9, "the plans differ by {dx}");
    let rep = check_plan(&problem, &last.result.plan).unwrap();
    assert!(rep.passes(1e-6), "{:?}", rep.worst());
    // a solve that did not stop at a limit has nothing to resume
    let err = resume_problem(&problem, &opts(100), &full.sqp).unwrap_err();
    assert_eq!(err.field, "resume");
    assert!(
        err.message.contains("`converged` cannot be resumed"),
        "{}",
        err.message
    );
}

/// `pause_s` stops a solve between two iterations, never inside one (an iteration it cuts short
/// is undone): resumed, it takes the iterations of the solve that never paused, wherever the
/// pause came (early in the first iteration, the elastic one and a large share of the solve, it
/// undoes that one: `k` = 0).
#[test]
fn a_paused_solve_resumed_takes_the_iterations_of_one_never_paused() {
    let problem = example("cs2-1054-cycle5-rescue-n3.problem.json");
    let max = SqpSettings::data().max_iterations;
    let full = solve_problem(&problem, &opts(max)).unwrap();
    // the pause is wall-clock: the fastest of two solves, so that a loaded machine's slow first
    // solve does not put the pause after the end of the paused one
    let again = solve_problem(&problem, &opts(max)).unwrap();
    assert_eq!(again.sqp.iterations, full.sqp.iterations);
    let time = full.sqp.solve_time_s.min(again.sqp.solve_time_s);
    for share in [0.02, 0.5] {
        // a solve given more of the machine than the measured ones may end before its pause:
        // it is then the same solve, and a shorter pause is tried
        let mut s = share;
        let paused = loop {
            let mut o = opts(max);
            o.settings.pause_s = Some(s * time);
            let p = solve_problem(&problem, &o).unwrap();
            if p.sqp.state.is_some() {
                break p;
            }
            assert_eq!(p.sqp.iterations, full.sqp.iterations, "ran through");
            s /= 4.0;
            assert!(s > 1e-4, "no pause took effect");
        };
        let state = paused.sqp.state.as_ref().expect("stopped with its state");
        let k = paused.sqp.iterations;
        assert_eq!(state.iterations(), k);
        assert_eq!(
            paused.sqp.log.len(),
            k,
            "the undone iteration is not in the log"
        );
        assert!(k < full.sqp.iterations, "paused after {k} iterations");
        // the iterations before the pause are the uninterrupted solve's, bit for bit
        for (a, b) in paused.sqp.log.iter().zip(&full.sqp.log) {
            assert_eq!(
                a.objective.to_bits(),
                b.objective.to_bits(),
                "iteration {}",
                a.iteration
            );
        }
        let done = resume_problem(&problem, &opts(max), &paused.sqp).unwrap();
        assert_eq!(done.result.status, "converged");
        assert_eq!(done.sqp.iterations, full.sqp.iterations, "paused after {k}");
        let rel = (done.result.objective - full.result.objective).abs() / full.result.objective;
        assert!(rel <= 1e-12, "paused after {k}: {rel}");
    }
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
