//! Every analytic derivative of the cycle TO against central finite differences: the Jacobian
//! of every constraint family, the objective gradient, and the Hessian model (unclipped element
//! blocks summed) against differences of the Lagrangian gradient.

use std::collections::BTreeMap;

use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{CycleNlp, CycleSpec, FrictionModel};
use lgrhp_sqp::{Evaluation, Nlp};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn case(name: &str) -> CycleProblemJson {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples");
    let text = std::fs::read_to_string(dir.join(name)).expect("example problem");
    serde_json::from_str(&text).expect("valid problem")
}

/// A random point near a plausible plan: the cold guess, perturbed.
fn point(nlp: &CycleNlp, rng: &mut ChaCha8Rng) -> Vec<f64> {
    let x0 = lgrhp_ocp::solve::cold_guess(nlp);
    x0.iter()
        .map(|v| v + rng.gen_range(-0.05..0.05) * (1.0 + v.abs()))
        .collect()
}

fn eval(nlp: &CycleNlp, x: &[f64]) -> Evaluation {
    let mut ev = Evaluation::new(
        nlp.num_vars(),
        nlp.num_rows(),
        nlp.jacobian_structure().len(),
    );
    nlp.evaluate(x, true, &mut ev);
    ev
}

fn check(problem: &str, friction: FrictionModel) {
    check_with(problem, friction, |_| {})
}

fn check_with(problem: &str, friction: FrictionModel, edit: impl Fn(&mut CycleProblemJson)) {
    let mut json = case(problem);
    edit(&mut json);
    let spec = CycleSpec::from_json(&json).unwrap();
    let nlp = CycleNlp::with_hessian_model(spec, friction, true);
    let n = nlp.num_vars();
    let m = nlp.num_rows();
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let x = point(&nlp, &mut rng);
    let ev = eval(&nlp, &x);
    let mut jac = vec![BTreeMap::<usize, f64>::new(); m];
    for (k, &(r, c)) in nlp.jacobian_structure().iter().enumerate() {
        *jac[r].entry(c).or_insert(0.0) += ev.jacobian[k];
    }
    // row → family name
    let mut family = vec![String::new(); m];
    for b in nlp.blocks() {
        for r in b.start..b.start + b.len {
            family[r] = b.name.clone();
        }
    }
    let mut worst: BTreeMap<String, f64> = BTreeMap::new();
    let mut grad_err: f64 = 0.0;
    let eps = 1e-6;
    let mut xp = x.clone();
    let mut ep = Evaluation::new(n, m, nlp.jacobian_structure().len());
    let mut em = Evaluation::new(n, m, nlp.jacobian_structure().len());
    for j in 0..n {
        xp[j] = x[j] + eps;
        nlp.evaluate(&xp, false, &mut ep);
        xp[j] = x[j] - eps;
        nlp.evaluate(&xp, false, &mut em);
        xp[j] = x[j];
        let g = (ep.objective - em.objective) / (2.0 * eps);
        grad_err = grad_err.max((g - ev.gradient[j]).abs() / (1.0 + g.abs()));
        for r in 0..m {
            let fd = (ep.rows[r] - em.rows[r]) / (2.0 * eps);
            let an = jac[r].get(&j).copied().unwrap_or(0.0);
            let e = (fd - an).abs() / (1.0 + fd.abs());
            let w = worst.entry(family[r].clone()).or_insert(0.0);
            *w = w.max(e);
        }
    }
    assert!(
        grad_err < 1e-6,
        "{problem}: objective gradient error {grad_err:.3e}"
    );
    // every family was exercised and is right
    assert!(worst.len() >= 12, "families: {:?}", worst.keys());
    if json
        .local_objective
        .as_ref()
        .is_some_and(|lo| lo.terminal_viability.is_some())
    {
        for f in ["terminal_kinematics_left", "terminal_height_right"] {
            assert!(worst.contains_key(f), "no {f} rows: {:?}", worst.keys());
        }
    }
    for (f, e) in &worst {
        assert!(
            *e < 1e-6,
            "{problem} {friction:?}: Jacobian of {f} off by {e:.3e}"
        );
    }

    // Hessian of the Lagrangian f − zᵀh with random multipliers
    let z: Vec<f64> = (0..m).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let lag_grad = |x: &[f64]| -> Vec<f64> {
        let e = eval(&nlp, x);
        let mut g = e.gradient.clone();
        for (k, &(r, c)) in nlp.jacobian_structure().iter().enumerate() {
            g[c] -= e.jacobian[k] * z[r];
        }
        g
    };
    let els = nlp.hessian_elements();
    let mut blocks: Vec<DMatrix<f64>> = els
        .iter()
        .map(|e| DMatrix::zeros(e.local_dim(), e.local_dim()))
        .collect();
    nlp.hessian_blocks(&x, &z, &mut blocks);
    let mut h = DMatrix::<f64>::zeros(n, n);
    for (e, b) in els.iter().zip(&blocks) {
        let he = match &e.map {
            Some(mp) => mp.transpose() * b * mp,
            None => b.clone(),
        };
        for (a, &va) in e.vars.iter().enumerate() {
            for (c, &vc) in e.vars.iter().enumerate() {
                h[(va, vc)] += he[(a, c)];
            }
        }
    }
    let mut herr: f64 = 0.0;
    let mut where_ = String::new();
    let eps = 1e-5;
    for j in 0..n {
        xp[j] = x[j] + eps;
        let gp = lag_grad(&xp);
        xp[j] = x[j] - eps;
        let gm = lag_grad(&xp);
        xp[j] = x[j];
        for i in 0..n {
            let fd = (gp[i] - gm[i]) / (2.0 * eps);
            let e = (fd - h[(i, j)]).abs() / (1.0 + fd.abs());
            if e > herr {
                herr = e;
                where_ = format!("({}, {})", nlp.variable_label(i), nlp.variable_label(j));
            }
        }
    }
    assert!(
        herr < 1e-5,
        "{problem}: Hessian model off by {herr:.3e} at {where_}"
    );
}

#[test]
fn derivatives_one_step_with_local_objective() {
    check("seed0_n1.problem.json", FrictionModel::Pyramid);
}

/// LG-RHP's terminal viability rows (on c_N + τ ċ_N) as well.
#[test]
fn derivatives_one_step_with_terminal_viability() {
    check_with("seed0_n1.problem.json", FrictionModel::Pyramid, |p| {
        p.local_objective.as_mut().unwrap().terminal_viability = Some(0.1);
    });
}

#[test]
fn derivatives_two_steps_exact_cone() {
    check("seed0_n2.problem.json", FrictionModel::Cone);
}

#[test]
fn derivatives_four_steps() {
    check("seed0_n4.problem.json", FrictionModel::Pyramid);
}
