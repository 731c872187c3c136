//! LG-RHP's terminal viability rows (beyond the authors): with τ set, the plan's last CoM moved
//! on by τ at its velocity satisfies the CoM-height and CoM-in-polytope limits of both feet; the
//! checker reports a plan that does not, and the problem validation rejects a bad τ.

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::robot::{COM_HEIGHT_MAX, COM_HEIGHT_MIN};
use lgrhp_ocp::{solve_problem, CycleSpec, SolveOptions};
use lgrhp_terrain::{Patch, Vector3};

fn example() -> CycleProblemJson {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples/seed0_n1.problem.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The example with a local objective asking for a CoM rising at 0.4 m/s at the end of the
/// step, at the top of its height range: the plain TO ends moving out of the height limits.
fn with_tau(tau: Option<f64>) -> CycleProblemJson {
    let mut p = example();
    let lo = p.local_objective.as_mut().unwrap();
    lo.com_vel[2] += 0.4;
    lo.com[2] += 0.05;
    lo.terminal_viability = tau;
    p
}

/// Heights of c_N + τ ċ_N above each foot after the step (the landed swing foot and the
/// stance foot), along each patch normal.
fn heights_ahead(p: &CycleProblemJson, plan: &lgrhp_ocp::io::PlanJson, tau: f64) -> Vec<f64> {
    let last = plan.knots.last().unwrap();
    let v = |a: &[f64; 3]| Vector3::new(a[0], a[1], a[2]);
    let ahead = v(&last.com) + v(&last.com_vel) * tau;
    let landing_patch = Patch::from_vecs(&p.horizon[0]).unwrap();
    let (stance, stance_patch) = match p.swing.as_str() {
        "left" => (v(&p.feet.right), Patch::from_vecs(&p.right_patch).unwrap()),
        _ => (v(&p.feet.left), Patch::from_vecs(&p.left_patch).unwrap()),
    };
    let landed = v(&plan.landings[0]);
    vec![
        landing_patch.normal().dot(&(ahead - landed)),
        stance_patch.normal().dot(&(ahead - stance)),
    ]
}

#[test]
fn viable_plans_keep_the_com_ahead_inside_and_the_checker_sees_it() {
    let tau = 0.1;
    let opts = SolveOptions::default();
    // the authors' formulation: nothing holds the CoM ahead
    let plain = solve_problem(&with_tau(None), &opts).unwrap();
    assert_eq!(plain.result.status, "converged");
    let judged = check_plan(&with_tau(Some(tau)), &plain.result.plan).unwrap();
    let before = judged.violations["terminal_viability"];
    // with the rows
    let p = with_tau(Some(tau));
    let viable = solve_problem(&p, &opts).unwrap();
    assert_eq!(viable.result.status, "converged");
    let rep = check_plan(&p, &viable.result.plan).unwrap();
    assert!(rep.passes(1e-6), "violations: {:?}", rep.violations);
    assert!(rep.violations["terminal_viability"] <= 1e-6);
    for h in heights_ahead(&p, &viable.result.plan, tau) {
        assert!(
            (COM_HEIGHT_MIN - 1e-6..=COM_HEIGHT_MAX + 1e-6).contains(&h),
            "CoM {tau} s ahead is {h:.4} m above a foot"
        );
    }
    eprintln!("terminal_viability of the plain plan at tau {tau}: {before:.3e}");
    assert!(
        before > 1e-3,
        "the plain plan should leave the sets {tau} s ahead (violation {before:.3e})"
    );
    // the rows cost something in the objective, never less than without them
    assert!(viable.result.objective >= plain.result.objective * (1.0 - 1e-6));
}

#[test]
fn a_bad_tau_is_an_error_naming_the_field() {
    for bad in [0.0, -0.1, f64::NAN, 2.0] {
        let e = CycleSpec::from_json(&with_tau(Some(bad))).unwrap_err();
        assert_eq!(e.field, "local_objective.terminal_viability", "tau {bad}");
    }
    assert!(CycleSpec::from_json(&with_tau(Some(0.1))).is_ok());
}
