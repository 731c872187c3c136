//! The independent plan checker (`lgrhp_ocp::check`) against the IPOPT reference cycles, mutations of
//! them, and the Python checker `shared/tools/check_plan.py`.

use std::path::{Path, PathBuf};
use std::process::Command;

use lgrhp_ocp::check::{check_plan, format_report, CheckError, CheckReport, FAMILIES};
use lgrhp_ocp::io::{CycleProblemJson, PlanJson};
use lgrhp_terrain::Patch;

/// `shared/reference/cases`: beside the workspace, or from `LGRHP_SHARED` (the shared directory itself or
/// its `reference/cases`).
fn cases_dir() -> PathBuf {
    let mut tried = Vec::new();
    let beside = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference/cases");
    tried.push(beside);
    if let Ok(s) = std::env::var("LGRHP_SHARED") {
        let s = PathBuf::from(s);
        tried.push(s.join("reference/cases"));
        tried.push(s.join("cases"));
        tried.push(s);
    }
    for d in &tried {
        if d.join("seed0_n1.problem.json").is_file() {
            return d.clone();
        }
    }
    panic!(
        "reference cases not found; tried {:?} (set LGRHP_SHARED to the shared directory)",
        tried
    );
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

struct Case {
    problem: CycleProblemJson,
    plan: PlanJson,
    objective: f64,
}

/// The problem and the IPOPT result of `seed0_n{n}`. The result files carry only part of a
/// `CycleResultJson` (no `solve_ms`), so the plan and the objective are read out of the JSON.
fn load(n: usize) -> Case {
    let dir = cases_dir();
    let problem: CycleProblemJson =
        serde_json::from_value(read_json(&dir.join(format!("seed0_n{n}.problem.json"))))
            .expect("problem parses as CycleProblemJson");
    let result = read_json(&dir.join(format!("seed0_n{n}.ipopt.json")));
    let plan: PlanJson =
        serde_json::from_value(result["plan"].clone()).expect("result plan parses as PlanJson");
    let objective = result["objective"]
        .as_f64()
        .expect("result has an objective");
    Case {
        problem,
        plan,
        objective,
    }
}

fn check(c: &Case) -> CheckReport {
    let r = check_plan(&c.problem, &c.plan).expect("well-formed plan");
    println!("{}", format_report(&r));
    r
}

fn v(r: &CheckReport, family: &str) -> f64 {
    *r.violations
        .get(family)
        .unwrap_or_else(|| panic!("no family {family} in the report"))
}

fn rel_err(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

fn assert_reference_passes(n: usize) {
    let c = load(n);
    let r = check(&c);
    assert_eq!(r.violations.len(), FAMILIES.len());
    for f in FAMILIES {
        assert!(r.violations.contains_key(f), "family {f} missing");
        assert!(r.locations.contains_key(f), "location of {f} missing");
    }
    assert!(
        r.passes(1e-6),
        "seed0_n{n}: worst {:?}\n{}",
        r.worst(),
        format_report(&r)
    );
    assert!(r.max_violation <= 1e-6);
    assert!(
        rel_err(r.objective, c.objective) <= 1e-6,
        "seed0_n{n}: objective {} vs file {}",
        r.objective,
        c.objective
    );
    assert!((r.running_cost + r.terminal_cost - r.objective).abs() <= 1e-12 * r.objective.abs());
}

#[test]
fn reference_n1_passes_and_objective_matches() {
    assert_reference_passes(1);
}

#[test]
fn reference_n2_passes_and_objective_matches() {
    assert_reference_passes(2);
}

#[test]
fn reference_n4_violates_only_relative_foot() {
    let c = load(4);
    let r = check(&c);
    let rf = v(&r, "relative_foot");
    assert!(rf > 4e-3 && rf < 5e-3, "relative_foot = {rf}");
    let loc = &r.locations["relative_foot"];
    assert!(
        loc.starts_with("step 3") || loc.starts_with("step 4"),
        "relative_foot at {loc}"
    );
    for (f, &x) in &r.violations {
        if f != "relative_foot" {
            assert!(x < 1e-6, "{f} = {x}");
        }
    }
    assert_eq!(r.worst().map(|w| w.0), Some("relative_foot"));
    assert!(!r.passes(1e-6));
    assert!(rel_err(r.objective, c.objective) <= 1e-6);
}

#[test]
fn halved_forces_break_dynamics() {
    let mut c = load(1);
    let k = 10;
    let forces = &mut c.plan.knots[k].forces;
    for f in forces.left.iter_mut().chain(forces.right.iter_mut()) {
        for x in f.iter_mut() {
            *x *= 0.5;
        }
    }
    let r = check(&c);
    assert!(v(&r, "dynamics") > 1e-2, "dynamics = {}", v(&r, "dynamics"));
    assert!(r.locations["dynamics"].starts_with("k10 "));
    assert!(v(&r, "friction_cone") < 1e-6);
    assert!(!r.passes(1e-6));
}

#[test]
fn landing_off_the_patch_plane() {
    let mut c = load(2);
    let patch = Patch::from_vecs(&c.problem.horizon[1]).expect("valid patch");
    let n = patch.normal();
    for (i, x) in c.plan.landings[1].iter_mut().enumerate() {
        *x += 0.05 * n[i];
    }
    let r = check(&c);
    let l = v(&r, "landing_on_patch");
    assert!((l - 0.05).abs() < 1e-6, "landing_on_patch = {l}");
    assert!(r.locations["landing_on_patch"].starts_with("step 2"));
    assert!(!r.passes(1e-6));
}

#[test]
fn duration_beyond_its_limit() {
    // Long horizon: the swing of step 2 may last at most 1.2 s.
    let mut c = load(2);
    c.plan.durations[4] = 1.3;
    let r = check(&c);
    let d = v(&r, "phase_durations");
    assert!((d - 0.1).abs() < 1e-9, "phase_durations = {d}");
    assert_eq!(r.locations["phase_durations"], "step 2 swing");
    assert!(!r.passes(1e-6));

    // Local objective: each duration within (1 ± 0.15) of its prediction.
    let mut c = load(1);
    let predicted = c
        .problem
        .local_objective
        .as_ref()
        .expect("n1 has a local objective")
        .durations[0];
    c.plan.durations[0] = 1.2 * predicted;
    let r = check(&c);
    let d = v(&r, "phase_durations");
    assert!((d - 0.05 * predicted).abs() < 1e-9, "phase_durations = {d}");
    assert!(r.locations["phase_durations"].starts_with("step 1 pre-swing DS"));
    assert!(!r.passes(1e-6));
}

#[test]
fn force_on_the_swing_foot() {
    // Step 1 swings the left foot: knots 8..16.
    let mut c = load(1);
    assert_eq!(c.problem.swing, "left");
    c.plan.knots[10].forces.left = vec![[0.0, 0.0, 50.0]; 4];
    let r = check(&c);
    let s = v(&r, "swing_foot_force");
    assert!((s - 50.0).abs() < 1e-9, "swing_foot_force = {s}");
    assert_eq!(r.locations["swing_foot_force"], "k10 left");
    // A swing foot's force drives nothing: the dynamics are untouched.
    assert!(v(&r, "dynamics") < 1e-6);
    assert!(!r.passes(1e-6));
}

#[test]
fn malformed_plans_are_errors() {
    let c = load(1);

    let mut p = c.plan.clone();
    p.knots.pop();
    let e = check_plan(&c.problem, &p).expect_err("24 knots for one step");
    assert!(
        matches!(
            e,
            CheckError::KnotCount {
                got: 24,
                expected: 25,
                steps: 1
            }
        ),
        "{e}"
    );
    println!("{e}");

    let mut p = c.plan.clone();
    p.durations.push(0.3);
    assert!(matches!(
        check_plan(&c.problem, &p),
        Err(CheckError::DurationCount { .. })
    ));

    let mut p = c.plan.clone();
    p.landings.clear();
    assert!(matches!(
        check_plan(&c.problem, &p),
        Err(CheckError::LandingCount { .. })
    ));

    let mut p = c.plan.clone();
    p.knots[3].forces.right.pop();
    let e = check_plan(&c.problem, &p).expect_err("3 corner forces");
    assert!(
        matches!(
            e,
            CheckError::CornerCount {
                knot: 3,
                foot: "right",
                got: 3
            }
        ),
        "{e}"
    );

    let mut pr = c.problem.clone();
    pr.swing = "middle".to_string();
    assert!(matches!(
        check_plan(&pr, &c.plan),
        Err(CheckError::UnknownSwing(_))
    ));

    let mut pr = c.problem.clone();
    pr.horizon[0].pop();
    let e = check_plan(&pr, &c.plan).expect_err("3-vertex patch");
    assert!(matches!(e, CheckError::BadPatch { .. }), "{e}");
    println!("{e}");

    let mut p = c.plan.clone();
    p.knots[5].com[2] = f64::NAN;
    assert!(matches!(
        check_plan(&c.problem, &p),
        Err(CheckError::NonFinite { .. })
    ));

    // A local objective on a 2-step horizon.
    let c2 = load(2);
    let mut pr = c2.problem.clone();
    pr.local_objective = c.problem.local_objective.clone();
    assert!(matches!(
        check_plan(&pr, &c2.plan),
        Err(CheckError::LocalObjectiveHorizon { steps: 2 })
    ));

    // Empty force lists mean zero forces (a foot in the air).
    let mut p = c.plan.clone();
    p.knots[10].forces.left.clear();
    assert!(check_plan(&c.problem, &p)
        .expect("empty forces are allowed")
        .passes(1e-6));
}

#[test]
fn goal_defaults_to_30_0() {
    let c = load(2);
    let mut no_goal = load(2);
    no_goal.problem.goal = None;
    let mut goal = load(2);
    goal.problem.goal = Some([30.0, 0.0]);
    let (a, b) = (check(&no_goal), check(&goal));
    assert_eq!(a.terminal_cost, b.terminal_cost);
    let last = &c.plan.knots[c.plan.knots.len() - 1];
    let expected = 10.0 * ((last.com[0] - 30.0).powi(2) + last.com[1].powi(2));
    assert!(rel_err(a.terminal_cost, expected) < 1e-12);
}

/// The Python interpreter, or `None` (with a note) when there is none.
fn python() -> Option<String> {
    let python = std::env::var("PYTHON").unwrap_or_else(|_| "python3".to_string());
    match Command::new(&python).arg("--version").output() {
        Ok(o) if o.status.success() => Some(python),
        _ => {
            println!("note: {python} not found, skipping the comparison with check_plan.py");
            None
        }
    }
}

/// Runs `check_plan.py --json` on the case and asserts it agrees with `r` to 1e-9 (relative above 1).
fn assert_agrees_with_python(python: &str, c: &Case, r: &CheckReport, tag: &str) {
    let script = cases_dir().join("../../tools/check_plan.py");
    assert!(script.is_file(), "{} not found", script.display());
    let tmp = std::env::temp_dir().join(format!("lgrhp_checker_{}_{tag}", std::process::id()));
    std::fs::create_dir_all(&tmp).expect("temp dir");
    let problem_path = tmp.join("problem.json");
    let result_path = tmp.join("result.json");
    std::fs::write(
        &problem_path,
        serde_json::to_string(&c.problem).expect("problem serialises"),
    )
    .expect("write problem");
    std::fs::write(
        &result_path,
        serde_json::to_string(&serde_json::json!({ "plan": c.plan })).expect("plan serialises"),
    )
    .expect("write result");
    let out = Command::new(python)
        .arg(&script)
        .arg(&problem_path)
        .arg(&result_path)
        .arg("--json")
        .arg("--tol")
        .arg("1e-6")
        .output()
        .expect("run check_plan.py");
    let _ = std::fs::remove_dir_all(&tmp);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(if r.passes(1e-6) { 0 } else { 1 }),
        "{tag}: check_plan.py verdict differs; stdout: {stdout}; stderr: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let py: serde_json::Value = serde_json::from_str(stdout.trim())
        .unwrap_or_else(|e| panic!("check_plan.py output is not JSON ({e}): {stdout}"));
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
    let pv = py["violations"].as_object().expect("violations object");
    assert_eq!(pv.len(), r.violations.len(), "{tag}: families {pv:?}");
    for (f, x) in pv {
        let x = x.as_f64().expect("number");
        let ours = v(r, f);
        assert!(close(ours, x), "{tag} {f}: rust {ours} vs python {x}");
    }
    for (key, ours) in [
        ("max_violation", r.max_violation),
        ("running_cost", r.running_cost),
        ("terminal_cost", r.terminal_cost),
        ("objective", r.objective),
    ] {
        let x = py[key].as_f64().expect("number");
        assert!(close(ours, x), "{tag} {key}: rust {ours} vs python {x}");
    }
}

#[test]
fn agrees_with_check_plan_py() {
    let Some(python) = python() else { return };

    // One mutated case touching several families: halved forces at a knot, a landing lifted off its
    // plane, a too-long swing and a force on the swing foot.
    let mut c = load(2);
    for f in c.plan.knots[30].forces.right.iter_mut() {
        for x in f.iter_mut() {
            *x *= 0.5;
        }
    }
    c.plan.landings[1][2] += 0.05;
    c.plan.durations[1] = 1.25;
    c.plan.knots[12].forces.left[2] = [3.0, -2.0, 40.0];
    let r = check(&c);
    assert!(v(&r, "dynamics") > 1e-2);
    assert!(v(&r, "landing_on_patch") > 1e-2);
    assert!((v(&r, "phase_durations") - 0.05).abs() < 1e-9);
    assert!((v(&r, "swing_foot_force") - 40.0).abs() < 1e-9);
    assert_agrees_with_python(&python, &c, &r, "mutated_n2");

    // A mutated local-objective case (duration slack, goal-free terminal cost).
    let mut c = load(1);
    c.plan.durations[2] *= 1.3;
    for f in c.plan.knots[20].forces.left.iter_mut() {
        f[0] += 25.0;
    }
    let r = check(&c);
    assert!(!r.passes(1e-6));
    assert_agrees_with_python(&python, &c, &r, "mutated_n1");
}

#[test]
fn reference_cases_agree_with_check_plan_py() {
    let Some(python) = python() else { return };
    for n in [1, 2, 4] {
        let c = load(n);
        let r = check(&c);
        assert_agrees_with_python(&python, &c, &r, &format!("seed0_n{n}"));
    }
}
