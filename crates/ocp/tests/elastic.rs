//! The elastic QP relaxes only the rows the current point violates
//! (`SqpSettings::elastic_violated_rows_only`), on `examples/cs2-1054-cycle5-rescue-n3.problem.json`:
//! the cold long-horizon (n = 3) rescue of LG-RHP's cycle 5 on the CS2 test terrain 1054, whose first
//! linearisation is infeasible. Relaxing every row gives that elastic QP a relaxation per inequality
//! row and two per equality row; relaxing the violated ones keeps d = 0 feasible with far fewer,
//! and the solve ends at the same plan (docs/solver.md, "A leaner elastic QP").
//!
//! Iterations, not the wall clock, end both solves (the `data` preset's time limit): the same on
//! any machine.

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::solve::solve_problem;
use lgrhp_ocp::SolveOptions;
use lgrhp_sqp::SqpSettings;

mod common;
use common::example;

#[test]
fn the_elastic_qp_relaxes_only_the_violated_rows_and_finds_the_same_plan() {
    let problem = example("cs2-1054-cycle5-rescue-n3.problem.json");
    assert!(problem.warm_start.is_none());
    let solve = |lean: bool| {
        let opts = SolveOptions {
            settings: SqpSettings {
                elastic_violated_rows_only: lean,
                ..SqpSettings::data()
            },
            ..SolveOptions::default()
        };
        solve_problem(&problem, &opts).expect("a valid problem")
    };
    let all = solve(false);
    let lean = solve(true);
    let n = lean.result.solver.as_ref().expect("solver info").nlp_vars;
    for (name, sol) in [("every row", &all), ("violated rows", &lean)] {
        assert_eq!(sol.result.status, "converged", "{name}");
        let rep = check_plan(&problem, &sol.result.plan).expect("checkable");
        assert!(rep.passes(1e-6), "{name}: {:?}", rep.worst());
        let first = &sol.sqp.log[0];
        assert!(
            first.elastic,
            "{name}: the first linearisation is no longer infeasible: not the case this test is about"
        );
    }
    // the same local solution
    let rel = (lean.result.objective - all.result.objective).abs() / all.result.objective.abs();
    assert!(
        rel < 1e-6,
        "objectives {} and {}",
        lean.result.objective,
        all.result.objective
    );
    // the first (elastic) QP: with every row relaxed it has more relaxations than the step has
    // variables; with the violated rows only, less than half as many
    let relax_all = all.sqp.log[0].qp_vars - n;
    let relax_lean = lean.sqp.log[0].qp_vars - n;
    assert!(relax_all > n, "{relax_all} relaxations for {n} variables");
    assert!(
        2 * relax_lean < relax_all,
        "{relax_lean} relaxations against {relax_all}"
    );
    assert!(lean.sqp.log[0].qp_rows < all.sqp.log[0].qp_rows);
}
