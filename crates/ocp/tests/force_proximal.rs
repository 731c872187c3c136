//! The corner forces' proximal weight (`FORCE_PROXIMAL_WEIGHT`, docs/solver.md "A proximal term
//! on the corner forces"): the same plan, with far fewer interior-point iterations.
//!
//! `examples/lg-rhp-cs1-34-cycle10.problem.json` is cycle 10 of LG-RHP on the CS1 test terrain
//! of seed 34 (the shipped oracle, terminal viability, phase limits) with its guided warm start.
//! With the forces weighted as every other variable, each of its SQP iterations' active-set
//! steps overshoots along a corner-force redistribution the QP's objective leaves flat, and every
//! iteration falls back to the interior point.

use std::time::Instant;

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::cycle::{CycleNlp, FORCE_PROXIMAL_WEIGHT};
use lgrhp_ocp::solve::{guess_from_plan, solve_nlp, WARM_FRICTION_MARGIN};
use lgrhp_ocp::spec::CycleSpec;
use lgrhp_ocp::SolveOptions;

mod common;
use common::example;

#[test]
fn weighting_the_corner_forces_keeps_the_plan_and_saves_interior_point_iterations() {
    let p = example("lg-rhp-cs1-34-cycle10.problem.json");
    let opts = SolveOptions::default();
    let solve = |w: f64| {
        let spec = CycleSpec::from_json(&p).expect("a valid problem");
        let mut nlp = CycleNlp::with_options(
            spec,
            opts.friction,
            opts.exact_hessian,
            Some(WARM_FRICTION_MARGIN),
        );
        nlp.set_force_proximal_weight(w).expect("a positive weight");
        let x0 = guess_from_plan(&nlp, p.warm_start.as_ref().expect("a warm start")).unwrap();
        solve_nlp(&nlp, &x0, true, &opts, Instant::now()).expect("solvable")
    };
    let plain = solve(1.0);
    let weighted = solve(FORCE_PROXIMAL_WEIGHT);
    for s in [&plain, &weighted] {
        assert_eq!(s.result.status, "converged");
        let mut q = p.clone();
        q.warm_start = None;
        let rep = check_plan(&q, &s.result.plan).expect("checkable");
        assert!(rep.passes(1e-6), "worst {:?}", rep.worst());
    }
    let (f1, f5) = (plain.result.objective, weighted.result.objective);
    assert!(
        (f1 - f5).abs() <= 1e-6 * f1.abs(),
        "objectives {f1} and {f5}"
    );
    let (i1, i5) = (plain.sqp.qp_iterations, weighted.sqp.qp_iterations);
    assert!(
        2 * i5 <= i1,
        "interior-point iterations: {i5} with the weight, {i1} without"
    );
}

#[test]
fn a_weight_that_is_not_a_positive_number_is_refused_and_changes_nothing() {
    let p = example("seed0_n1.problem.json");
    let spec = CycleSpec::from_json(&p).expect("a valid problem");
    let mut nlp = CycleNlp::new(spec, SolveOptions::default().friction);
    use lgrhp_sqp::Nlp;
    let before: Vec<f64> = (0..nlp.num_vars())
        .map(|j| nlp.proximal_weight(j))
        .collect();
    assert!(before.contains(&FORCE_PROXIMAL_WEIGHT) && before.contains(&1.0));
    for w in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let e = nlp.set_force_proximal_weight(w).unwrap_err();
        assert!(e.contains("not a finite positive number"), "{e}");
        let after: Vec<f64> = (0..nlp.num_vars())
            .map(|j| nlp.proximal_weight(j))
            .collect();
        assert_eq!(after, before, "weight {w}");
    }
    nlp.set_force_proximal_weight(2.0).unwrap();
    let n2 = (0..nlp.num_vars())
        .filter(|&j| nlp.proximal_weight(j) == 2.0)
        .count();
    let n5 = before
        .iter()
        .filter(|&&w| w == FORCE_PROXIMAL_WEIGHT)
        .count();
    assert_eq!(n2, n5, "every corner force and nothing else");
}
