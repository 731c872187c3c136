//! A cycle with no plan is reported as `locally_infeasible`, not run into a limit.
//!
//! `examples/lg-rhp-cs2-1034-cycle6.problem.json` is cycle 6 of LG-RHP on the CS2 test terrain of
//! seed 1034 (the large-slope oracle with terminal viability): the state the previous cycles
//! left the robot in admits no landing on the next patch. Every linearisation is infeasible, the
//! elastic mode settles at a landing 5 cm off the patch's plane and stays there; before the
//! stall test (`elastic_stalled` in the SQP) the solve ran 69 iterations into a line-search
//! failure.

use lgrhp_ocp::{solve_problem, SolveOptions};
use lgrhp_sqp::SqpSettings;

/// The real-time settings without their wall-clock limit: iterations, not the machine's load,
/// end these solves (under a loaded CI machine the second one once ran into the 10 s limit).
fn data_preset() -> SolveOptions {
    SolveOptions {
        settings: SqpSettings::data(),
        ..SolveOptions::default()
    }
}

mod common;
use common::example;

#[test]
fn cs2_lg_rhp_dead_end_is_locally_infeasible() {
    let p = example("lg-rhp-cs2-1034-cycle6.problem.json");
    let s = solve_problem(&p, &data_preset()).expect("a valid problem");
    let r = &s.result;
    assert_eq!(r.status, "locally_infeasible", "{:?}", r.worst_constraint);
    assert!(r.iterations < 60, "{} iterations", r.iterations);
    let worst = r
        .worst_constraint
        .as_ref()
        .expect("the worst row is reported");
    assert!(
        worst.name.starts_with("landing_plane") && worst.violation > 0.01,
        "worst row {} by {:.3e}",
        worst.name,
        worst.violation
    );
}

/// `examples/lg-rhp-cs1-89-cycle13.problem.json` is cycle 13 of LG-RHP on the CS1 test terrain
/// of seed 89 (the shipped oracle, terminal viability, phase limits), with its guided warm
/// start: a dead end (the long horizons n = 1, 2, 3 from the same state, `--preset offline`,
/// are all locally infeasible). Its second QP made Clarabel stop with InsufficientProgress
/// (twice, the retry included), and the solve used to end there as `qp_failure` after one
/// iteration; a failed QP now goes on in the elastic mode, which finds the problem infeasible.
#[test]
fn a_failed_qp_goes_on_in_the_elastic_mode() {
    let p = example("lg-rhp-cs1-89-cycle13.problem.json");
    assert!(
        p.warm_start.is_some(),
        "the example keeps its guided warm start"
    );
    let s = solve_problem(&p, &data_preset()).expect("a valid problem");
    let r = &s.result;
    assert_eq!(r.status, "locally_infeasible", "{:?}", r.worst_constraint);
    assert!(s.sqp.qp_message.is_none(), "{:?}", s.sqp.qp_message);
    assert!(
        s.sqp.log.iter().any(|l| l.elastic),
        "the solve went through the elastic mode"
    );
}
