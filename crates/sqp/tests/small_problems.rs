//! The SQP on small problems with known solutions.

use lgrhp_sqp::{solve, Cone, ConeBlock, Evaluation, HessianElement, Nlp, SqpSettings, SqpStatus};
use nalgebra::DMatrix;

fn block(name: &str, cone: Cone, start: usize, len: usize) -> ConeBlock {
    ConeBlock {
        name: name.into(),
        tag: "t".into(),
        cone,
        start,
        len,
        screen_margin: None,
    }
}

/// Hock–Schittkowski 71: min x1 x4 (x1+x2+x3) + x3, x1x2x3x4 ≥ 25, Σx² = 40, 1 ≤ x ≤ 5.
struct Hs071 {
    blocks: Vec<ConeBlock>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    jac: Vec<(usize, usize)>,
    el: Vec<HessianElement>,
}

impl Hs071 {
    fn new() -> Self {
        Hs071 {
            blocks: vec![
                block("product", Cone::Nonnegative, 0, 1),
                block("sphere", Cone::Zero, 1, 1),
            ],
            lo: vec![1.0; 4],
            hi: vec![5.0; 4],
            jac: (0..2).flat_map(|r| (0..4).map(move |c| (r, c))).collect(),
            el: vec![HessianElement {
                vars: vec![0, 1, 2, 3],
                map: None,
                psd: false,
                clip_scale: None,
            }],
        }
    }
}

impl Nlp for Hs071 {
    fn num_vars(&self) -> usize {
        4
    }
    fn num_rows(&self) -> usize {
        2
    }
    fn blocks(&self) -> &[ConeBlock] {
        &self.blocks
    }
    fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }
    fn jacobian_structure(&self) -> &[(usize, usize)] {
        &self.jac
    }
    fn hessian_elements(&self) -> &[HessianElement] {
        &self.el
    }
    fn evaluate(&self, x: &[f64], jacobian: bool, out: &mut Evaluation) {
        let (a, b, c, d) = (x[0], x[1], x[2], x[3]);
        out.objective = a * d * (a + b + c) + c;
        out.gradient = vec![d * (2.0 * a + b + c), a * d, a * d + 1.0, a * (a + b + c)];
        out.rows[0] = a * b * c * d - 25.0;
        out.rows[1] = a * a + b * b + c * c + d * d - 40.0;
        if jacobian {
            out.jacobian = vec![
                b * c * d,
                a * c * d,
                a * b * d,
                a * b * c,
                2.0 * a,
                2.0 * b,
                2.0 * c,
                2.0 * d,
            ];
        }
    }
    fn hessian_blocks(&self, x: &[f64], z: &[f64], out: &mut [DMatrix<f64>]) {
        let (a, b, c, d) = (x[0], x[1], x[2], x[3]);
        let mut h = DMatrix::from_row_slice(
            4,
            4,
            &[
                2.0 * d,
                d,
                d,
                2.0 * a + b + c,
                d,
                0.0,
                0.0,
                a,
                d,
                0.0,
                0.0,
                a,
                2.0 * a + b + c,
                a,
                a,
                0.0,
            ],
        );
        let hp = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0,
                c * d,
                b * d,
                b * c,
                c * d,
                0.0,
                a * d,
                a * c,
                b * d,
                a * d,
                0.0,
                a * b,
                b * c,
                a * c,
                a * b,
                0.0,
            ],
        );
        h -= hp * z[0];
        h -= DMatrix::identity(4, 4) * (2.0 * z[1]);
        out[0].copy_from(&h);
    }
}

#[test]
fn hs071_reaches_the_known_optimum() {
    let p = Hs071::new();
    let r = solve(&p, &[1.0, 5.0, 5.0, 1.0], None, &SqpSettings::offline()).unwrap();
    assert_eq!(r.status, SqpStatus::Converged, "{:?}", r.log.last());
    assert!(
        (r.objective - 17.014_017_3).abs() < 1e-5,
        "objective {}",
        r.objective
    );
    let xs = [1.0, 4.742_999_6, 3.821_149_9, 1.379_408_3];
    for (a, b) in r.x.iter().zip(xs) {
        assert!((a - b).abs() < 1e-4, "x = {:?}", r.x);
    }
    assert!(r.kkt.primal < 1e-8);
    // the product constraint is active with a positive multiplier, the lower bound on x1 too
    assert!(r.z[0] > 0.0);
    assert!(r.z_bounds[0] < 0.0);
}

/// min (x−3)² + (y−4)² s.t. (2, x, y) ∈ SOC: projection onto a disc of radius 2.
struct Disc {
    blocks: Vec<ConeBlock>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    jac: Vec<(usize, usize)>,
    el: Vec<HessianElement>,
    infeasible: bool,
}

impl Nlp for Disc {
    fn num_vars(&self) -> usize {
        2
    }
    fn num_rows(&self) -> usize {
        self.blocks.iter().map(|b| b.len).sum()
    }
    fn blocks(&self) -> &[ConeBlock] {
        &self.blocks
    }
    fn bounds(&self) -> (&[f64], &[f64]) {
        (&self.lo, &self.hi)
    }
    fn jacobian_structure(&self) -> &[(usize, usize)] {
        &self.jac
    }
    fn hessian_elements(&self) -> &[HessianElement] {
        &self.el
    }
    fn evaluate(&self, x: &[f64], jacobian: bool, out: &mut Evaluation) {
        out.objective = (x[0] - 3.0).powi(2) + (x[1] - 4.0).powi(2);
        out.gradient = vec![2.0 * (x[0] - 3.0), 2.0 * (x[1] - 4.0)];
        out.rows[0] = 2.0;
        out.rows[1] = x[0];
        out.rows[2] = x[1];
        if self.infeasible {
            out.rows[3] = x[0] * x[0] + 1.0; // = 0 has no real solution
        }
        if jacobian {
            out.jacobian[0] = 1.0;
            out.jacobian[1] = 1.0;
            if self.infeasible {
                out.jacobian[2] = 2.0 * x[0];
            }
        }
    }
    fn hessian_blocks(&self, _x: &[f64], z: &[f64], out: &mut [DMatrix<f64>]) {
        out[0].fill_with_identity();
        out[0] *= 2.0;
        if self.infeasible {
            out[0][(0, 0)] -= 2.0 * z[3];
        }
    }
}

fn disc(infeasible: bool) -> Disc {
    let mut blocks = vec![block("disc", Cone::SecondOrder, 0, 3)];
    let mut jac = vec![(1, 0), (2, 1)];
    if infeasible {
        blocks.push(block("impossible", Cone::Zero, 3, 1));
        jac.push((3, 0));
    }
    Disc {
        blocks,
        lo: vec![f64::NEG_INFINITY; 2],
        hi: vec![f64::INFINITY; 2],
        jac,
        el: vec![HessianElement {
            vars: vec![0, 1],
            map: None,
            psd: false,
            clip_scale: None,
        }],
        infeasible,
    }
}

#[test]
fn second_order_cone_projection() {
    let r = solve(&disc(false), &[0.0, 0.0], None, &SqpSettings::offline()).unwrap();
    assert_eq!(r.status, SqpStatus::Converged);
    assert!(
        (r.x[0] - 1.2).abs() < 1e-6 && (r.x[1] - 1.6).abs() < 1e-6,
        "{:?}",
        r.x
    );
    assert!((r.objective - 9.0).abs() < 1e-5);
}

#[test]
fn infeasible_problem_is_a_status_not_an_error() {
    let r = solve(&disc(true), &[0.5, 0.0], None, &SqpSettings::offline()).unwrap();
    // x² + 1 = 0 has no real root: the elastic problem is stationary at x = 0 with θ = 1
    assert_eq!(r.status, SqpStatus::LocallyInfeasible);
    assert!(r.x[0].abs() < 1e-3, "{:?}", r.x);
    let w = r.worst_row.expect("a violated row");
    assert!(w.label.starts_with("impossible@t"), "{}", w.label);
    assert!(w.violation >= 1.0 - 1e-9);
}

#[test]
fn bad_inputs_are_errors() {
    let p = Hs071::new();
    assert!(solve(&p, &[1.0, 2.0], None, &SqpSettings::realtime()).is_err());
    assert!(solve(
        &p,
        &[f64::NAN, 2.0, 2.0, 2.0],
        None,
        &SqpSettings::realtime()
    )
    .is_err());
    let bad = SqpSettings {
        tol_primal: -1.0,
        ..SqpSettings::realtime()
    };
    assert!(solve(&p, &[1.0, 5.0, 5.0, 1.0], None, &bad).is_err());
}

#[test]
fn warm_start_at_the_solution_converges_at_once() {
    let p = Hs071::new();
    let cold = solve(&p, &[1.0, 5.0, 5.0, 1.0], None, &SqpSettings::offline()).unwrap();
    let warm = solve(&p, &cold.x, Some(&cold.z), &SqpSettings::offline()).unwrap();
    assert_eq!(warm.status, SqpStatus::Converged);
    assert!(warm.iterations <= 1, "{} iterations", warm.iterations);
}

#[test]
fn a_limit_after_feasible_iterates_returns_the_best_of_them_as_near_optimal() {
    let p = Hs071::new();
    let full = solve(&p, &[1.0, 5.0, 5.0, 1.0], None, &SqpSettings::offline()).unwrap();
    assert_eq!(full.status, SqpStatus::Converged);
    // stop well before convergence, at a point of the run where the iterates are feasible
    let feasible_at = full
        .log
        .iter()
        .position(|l| l.kkt.primal <= SqpSettings::offline().tol_primal)
        .expect("the run passes through feasible iterates");
    let cut = SqpSettings {
        max_iterations: feasible_at + 2,
        tol_dual: 1e-14,
        tol_comp: 1e-14,
        ..SqpSettings::offline()
    };
    let r = solve(&p, &[1.0, 5.0, 5.0, 1.0], None, &cut).unwrap();
    assert_eq!(r.status, SqpStatus::NearOptimal, "{:?}", r.log.last());
    assert!(r.status.is_success());
    // feasible, and no worse than any feasible iterate the run saw
    let mut ev = Evaluation::new(4, 2, 8);
    p.evaluate(&r.x, false, &mut ev);
    assert!(ev.rows[0] >= -cut.tol_primal, "product row {}", ev.rows[0]);
    assert!(
        ev.rows[1].abs() <= cut.tol_primal,
        "sphere row {}",
        ev.rows[1]
    );
    assert!((r.objective - ev.objective).abs() < 1e-12);
    assert!(r.objective < 17.1, "objective {}", r.objective);
    // with the near-optimal rules off, the same run is an iteration limit
    let off = SqpSettings {
        near_optimal_window: 0,
        ..cut
    };
    let r = solve(&p, &[1.0, 5.0, 5.0, 1.0], None, &off).unwrap();
    assert_eq!(r.status, SqpStatus::IterationLimit);
    assert!(!r.status.is_success());
}
