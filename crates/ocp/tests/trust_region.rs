//! The trust region's zig-zag trigger (three full steps in a row that each cut the violation by
//! less than half) stays off once the violation is within 10 × `tol_primal`, on
//! `examples/cs2-1054-cycle5-rescue-n3.problem.json`: the long-horizon (n = 3) rescue of LG-RHP's
//! cycle 5 on the CS2 test terrain 1054, solved cold. Its active-set steps bring the violation within
//! 10 × the tolerance by iteration 14 and then converge linearly on the dual residual; the box used to
//! start there (iteration 17), and its interior-point QPs (the box's 2n extra rows, each QP at
//! Clarabel's iteration cap) took five more iterations and 1.5 s of the 4.9 s solve
//! (docs/solver.md, "Zig-zag near feasibility").
//!
//! Iterations, not the wall clock, end the solve (the `data` preset): the same on any machine.

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::solve::solve_problem;
use lgrhp_ocp::SolveOptions;
use lgrhp_sqp::SqpSettings;

mod common;
use common::example;

#[test]
fn slow_steps_near_feasibility_do_not_start_the_trust_region() {
    let problem = example("cs2-1054-cycle5-rescue-n3.problem.json");
    assert_eq!(problem.horizon.len(), 3);
    assert!(problem.warm_start.is_none());
    let settings = SqpSettings::data();
    let tol = settings.tol_primal;
    let opts = SolveOptions {
        settings,
        ..SolveOptions::default()
    };
    let sol = solve_problem(&problem, &opts).expect("a valid problem");
    assert_eq!(sol.result.status, "converged");
    let rep = check_plan(&problem, &sol.result.plan).expect("checkable");
    assert!(rep.passes(1e-6), "{:?}", rep.worst());
    let log = &sol.sqp.log;
    // the violation reaches 10 × the tolerance at some iteration, and from the next on no QP has
    // the box (each log entry holds the residuals at the start of its iteration)
    let near = log
        .iter()
        .position(|l| l.kkt.primal <= 10.0 * tol)
        .expect("the violation gets near the tolerance");
    assert!(
        near > 0,
        "feasible from the start: not the case this test is about"
    );
    for l in &log[near..] {
        assert!(
            !l.trust_region,
            "iteration {}: trust region at violation {:.1e} (tolerance {tol:.0e})",
            l.iteration, l.kkt.primal
        );
    }
    // and the tail is the active-set steps' (no interior-point QP once near feasibility)
    let tail_ip: u32 = log[near..].iter().map(|l| l.qp_iterations).sum();
    assert_eq!(
        tail_ip, 0,
        "interior-point iterations after iteration {near}"
    );
}
