//! The three friction models on the same problems: the authors' outer pyramid (|f_t,i| ≤ μ f_n
//! per tangent axis, so up to μ√2 along a diagonal), the pyramid inscribed in the cone
//! (|f_t,i| ≤ μ/√2 f_n) and the exact cone. Every corner force of an inscribed plan lies inside
//! the exact cone; the checker checks each plan against its own model, and an outer-pyramid
//! plan that uses more than μ/√2 on an axis fails the inscribed check.

use std::path::Path;

use lgrhp_ocp::check::{check_plan, check_plan_with, check_plan_with_mu};
use lgrhp_ocp::io::{CycleProblemJson, PlanJson};
use lgrhp_ocp::robot::MU;
use lgrhp_ocp::{solve_problem, FrictionModel, SolveOptions};
use lgrhp_sqp::SqpSettings;

fn problem(name: &str) -> CycleProblemJson {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn solve(p: &CycleProblemJson, friction: FrictionModel) -> lgrhp_ocp::CycleSolution {
    let opts = SolveOptions {
        friction,
        settings: SqpSettings::data(),
        ..SolveOptions::default()
    };
    let s = solve_problem(p, &opts).expect("a valid problem");
    assert_eq!(
        s.result.status,
        "converged",
        "{}: {:?}",
        friction.name(),
        s.result.worst_constraint
    );
    assert_eq!(
        s.result.solver.as_ref().map(|v| v.friction.as_str()),
        Some(friction.name()),
        "the result names its friction model"
    );
    s
}

/// Whether `plan` passes the checker with `friction` at 1e-6, and its largest violation.
fn passes(p: &CycleProblemJson, plan: &PlanJson, friction: FrictionModel) -> (bool, f64) {
    let rep = check_plan_with(p, plan, friction).expect("a plan of the problem's shape");
    (rep.passes(1e-6), rep.max_violation)
}

#[test]
fn the_names_parse_and_the_pyramids_bound_their_axes() {
    for m in [
        FrictionModel::Pyramid,
        FrictionModel::Inscribed,
        FrictionModel::Cone,
    ] {
        assert_eq!(m.name().parse::<FrictionModel>(), Ok(m));
    }
    let err = "outer".parse::<FrictionModel>().unwrap_err();
    assert!(err.contains("inscribed") && err.contains("cone"), "{err}");
    assert_eq!(FrictionModel::Pyramid.pyramid_mu(MU), Some(MU));
    let mi = FrictionModel::Inscribed.pyramid_mu(MU).unwrap();
    assert!((mi * std::f64::consts::SQRT_2 - MU).abs() < 1e-15);
    assert_eq!(FrictionModel::Cone.pyramid_mu(MU), None);
}

#[test]
fn inscribed_plans_lie_inside_the_cone_and_cost_more_than_the_outer_pyramid() {
    for name in ["seed0_n1.problem.json", "seed0_n2.problem.json"] {
        let p = problem(name);
        let outer = solve(&p, FrictionModel::Pyramid);
        let cone = solve(&p, FrictionModel::Cone);
        let inscribed = solve(&p, FrictionModel::Inscribed);
        // each plan passes its own model, and the inscribed one every model (it is inside all)
        assert!(
            passes(&p, &outer.result.plan, FrictionModel::Pyramid).0,
            "{name}"
        );
        assert!(
            passes(&p, &cone.result.plan, FrictionModel::Cone).0,
            "{name}"
        );
        for m in [
            FrictionModel::Inscribed,
            FrictionModel::Cone,
            FrictionModel::Pyramid,
        ] {
            let (ok, v) = passes(&p, &inscribed.result.plan, m);
            assert!(
                ok,
                "{name}: the inscribed plan violates {} by {v:.3e}",
                m.name()
            );
        }
        assert!(check_plan(&p, &inscribed.result.plan).unwrap().passes(1e-6));
        // a tighter feasible set: the objective cannot be lower (up to the solver's accuracy)
        let (oo, oc, oi) = (
            outer.result.objective,
            cone.result.objective,
            inscribed.result.objective,
        );
        println!("{name}: objective outer {oo:.9}, cone {oc:.9}, inscribed {oi:.9}");
        assert!(oc >= oo - 1e-6 * oo, "{name}: cone {oc} below outer {oo}");
        assert!(
            oi >= oc - 1e-6 * oc,
            "{name}: inscribed {oi} below cone {oc}"
        );
    }
}

#[test]
fn the_checker_tells_the_models_apart() {
    // the outer pyramid's plan of a long horizon uses its corners' diagonal friction somewhere
    // beyond μ/√2 per axis: the inscribed check fails it, the outer check passes it
    let p = problem("seed0_n2.problem.json");
    let outer = solve(&p, FrictionModel::Pyramid);
    let (ok_outer, _) = passes(&p, &outer.result.plan, FrictionModel::Pyramid);
    let (ok_inscribed, v) = passes(&p, &outer.result.plan, FrictionModel::Inscribed);
    assert!(ok_outer);
    assert!(
        !ok_inscribed && v > 1.0,
        "the outer plan should exceed the inscribed pyramid (violation {v:.3e} N)"
    );
}

/// The largest tangential-to-normal ratio of any loaded corner force of a plan, in its patch's
/// frame as the checker computes it (via the cone check at a given μ: the smallest μ it passes).
fn smallest_passing_mu(p: &CycleProblemJson, plan: &PlanJson) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        let rep = check_plan_with_mu(p, plan, FrictionModel::Cone, mid).unwrap();
        if rep.passes(1e-6) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    hi
}

#[test]
fn a_planning_mu_below_the_terrains_keeps_every_corner_within_it() {
    let p = problem("seed0_n2.problem.json");
    let full = solve(&p, FrictionModel::Cone);
    let opts = SolveOptions {
        friction: FrictionModel::Cone,
        settings: SqpSettings::data(),
        mu: Some(0.9 * MU),
        ..SolveOptions::default()
    };
    let safe = solve_problem(&p, &opts).expect("a valid problem");
    assert_eq!(safe.result.status, "converged");
    assert_eq!(safe.result.solver.as_ref().unwrap().mu, Some(0.9 * MU));
    // the default plan uses the cone to its limit somewhere; the margin's stays within 0.9 μ
    let used_full = smallest_passing_mu(&p, &full.result.plan);
    let used_safe = smallest_passing_mu(&p, &safe.result.plan);
    assert!(used_full > 0.95 * MU, "default plan uses {used_full:.4}");
    assert!(
        used_safe <= 0.9 * MU + 1e-6,
        "the plan with mu = 0.27 uses {used_safe:.4}"
    );
    // so the default plan fails a check at 0.27 and passes at 0.3; the margin's passes both
    assert!(
        !check_plan_with_mu(&p, &full.result.plan, FrictionModel::Cone, 0.9 * MU)
            .unwrap()
            .passes(1e-6)
    );
    assert!(check_plan_with(&p, &safe.result.plan, FrictionModel::Cone)
        .unwrap()
        .passes(1e-6));
    assert!(full.result.objective <= safe.result.objective + 1e-6);
    // a coefficient that is not one is refused as bad input
    for bad in [0.0, -0.1, 1.5, f64::NAN] {
        let opts = SolveOptions {
            mu: Some(bad),
            ..SolveOptions::default()
        };
        let e = solve_problem(&p, &opts).unwrap_err();
        assert_eq!(e.field, "mu", "{bad}");
    }
}
