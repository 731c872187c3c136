//! The generic SQP on small NLPs that each exercise one part of the method: bounds with
//! negative curvature, an infeasible linearisation, local infeasibility, a degenerate active
//! set, resume and cancel.

use lgrhp_sqp::{
    resume, solve, solve_cancellable, Cancel, Cone, ConeBlock, Evaluation, HessianElement, Nlp,
    SqpSettings, SqpStatus,
};
use nalgebra::DMatrix;

type Fun = fn(&[f64]) -> f64;
type Vector = fn(&[f64]) -> Vec<f64>;
type Matrix = fn(&[f64], &[f64]) -> Vec<Vec<f64>>;

/// A dense NLP from plain functions: the objective, its gradient, the rows, the Jacobian (row
/// major) and the Lagrangian's Hessian `∇²f − Σ z_i ∇²h_i` (one element over all variables).
struct Dense {
    n: usize,
    blocks: Vec<ConeBlock>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    jac: Vec<(usize, usize)>,
    el: Vec<HessianElement>,
    f: Fun,
    grad: Vector,
    rows: Vector,
    jacobian: fn(&[f64]) -> Vec<Vec<f64>>,
    hessian: Matrix,
}

impl Dense {
    #[allow(clippy::too_many_arguments)]
    fn new(
        bounds: &[(f64, f64)],
        rows: &[(&str, Cone)],
        f: Fun,
        grad: Vector,
        h: Vector,
        jacobian: fn(&[f64]) -> Vec<Vec<f64>>,
        hessian: Matrix,
    ) -> Self {
        let n = bounds.len();
        let blocks = rows
            .iter()
            .enumerate()
            .map(|(i, &(name, cone))| ConeBlock {
                name: name.into(),
                tag: "t".into(),
                cone,
                start: i,
                len: 1,
                screen_margin: None,
            })
            .collect();
        Dense {
            n,
            blocks,
            lo: bounds.iter().map(|b| b.0).collect(),
            hi: bounds.iter().map(|b| b.1).collect(),
            jac: (0..rows.len())
                .flat_map(|r| (0..n).map(move |c| (r, c)))
                .collect(),
            el: vec![HessianElement {
                vars: (0..n).collect(),
                map: None,
                psd: false,
                clip_scale: None,
            }],
            f,
            grad,
            rows: h,
            jacobian,
            hessian,
        }
    }
}

impl Nlp for Dense {
    fn num_vars(&self) -> usize {
        self.n
    }
    fn num_rows(&self) -> usize {
        self.blocks.len()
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
        out.objective = (self.f)(x);
        out.gradient = (self.grad)(x);
        out.rows = (self.rows)(x);
        if jacobian {
            out.jacobian = (self.jacobian)(x).concat();
        }
    }
    fn hessian_blocks(&self, x: &[f64], z: &[f64], out: &mut [DMatrix<f64>]) {
        let h = (self.hessian)(x, z);
        for i in 0..self.n {
            for j in 0..self.n {
                out[0][(i, j)] = h[i][j];
            }
        }
    }
}

const FREE: (f64, f64) = (f64::NEG_INFINITY, f64::INFINITY);

/// Rosenbrock's function with x ≤ 0.5: the minimum (1, 1) is cut off and the solution is on
/// the bound, (0.5, 0.25) with f = 0.25 and the bound's multiplier 1. The Hessian is indefinite
/// along the way from (−1.2, 1) (the model clips it).
fn bounded_rosenbrock() -> Dense {
    Dense::new(
        &[(-2.0, 0.5), (-1.0, 3.0)],
        &[],
        |x| 100.0 * (x[1] - x[0] * x[0]).powi(2) + (1.0 - x[0]).powi(2),
        |x| {
            vec![
                -400.0 * x[0] * (x[1] - x[0] * x[0]) - 2.0 * (1.0 - x[0]),
                200.0 * (x[1] - x[0] * x[0]),
            ]
        },
        |_| vec![],
        |_| vec![],
        |x, _| {
            vec![
                vec![1200.0 * x[0] * x[0] - 400.0 * x[1] + 2.0, -400.0 * x[0]],
                vec![-400.0 * x[0], 200.0],
            ]
        },
    )
}

#[test]
fn bounded_rosenbrock_ends_on_its_bound_with_the_right_multiplier() {
    let p = bounded_rosenbrock();
    let r = solve(&p, &[-1.2, 1.0], None, &SqpSettings::offline()).unwrap();
    assert_eq!(r.status, SqpStatus::Converged, "{:?}", r.log.last());
    assert!((r.x[0] - 0.5).abs() < 1e-7, "{:?}", r.x);
    assert!((r.x[1] - 0.25).abs() < 1e-6, "{:?}", r.x);
    assert!((r.objective - 0.25).abs() < 1e-9, "{}", r.objective);
    // ∇f + (ν_u − ν_l) = 0: ∂f/∂x = −1 at the solution, so the upper bound's multiplier is 1
    assert!((r.z_bounds[0] - 1.0).abs() < 1e-5, "{:?}", r.z_bounds);
    assert!(r.z_bounds[1].abs() < 1e-6, "{:?}", r.z_bounds);
    assert!(
        r.iterations > 3,
        "a real solve from (−1.2, 1): {}",
        r.iterations
    );
}

/// min (x − 2)² + y² s.t. x² − 1 = 0 from x = 0, where the row's gradient vanishes: the QP's
/// linearisation −1 + 0·d = 0 has no solution, and only the elastic QP can move. The solution
/// is x = 1 (the root nearer 2).
fn vanishing_gradient_row() -> Dense {
    Dense::new(
        &[FREE, FREE],
        &[("circle", Cone::Zero)],
        |x| (x[0] - 2.0).powi(2) + x[1] * x[1],
        |x| vec![2.0 * (x[0] - 2.0), 2.0 * x[1]],
        |x| vec![x[0] * x[0] - 1.0],
        |x| vec![vec![2.0 * x[0], 0.0]],
        |_, z| vec![vec![2.0 - 2.0 * z[0], 0.0], vec![0.0, 2.0]],
    )
}

#[test]
fn an_infeasible_linearisation_is_escaped_by_the_elastic_mode() {
    let p = vanishing_gradient_row();
    let r = solve(&p, &[0.0, 0.5], None, &SqpSettings::offline()).unwrap();
    assert_eq!(r.status, SqpStatus::Converged, "{:?}", r.log);
    assert!(
        r.log[0].elastic,
        "the first QP is the elastic one: {:?}",
        r.log[0]
    );
    assert!(r.log.iter().skip(1).any(|l| !l.elastic), "{:?}", r.log);
    assert!(
        (r.x[0] - 1.0).abs() < 1e-7 && r.x[1].abs() < 1e-7,
        "{:?}",
        r.x
    );
    // stationarity: 2(x − 2) − z·2x = 0 at x = 1, so z = −1
    assert!((r.z[0] + 1.0).abs() < 1e-5, "{:?}", r.z);
}

/// x − 2 ≥ 0 and 1 − x² − y² ≥ 0 have no common point; the ℓ1 violation
/// max(0, 2 − x) + max(0, x² + y² − 1) is smallest (1) at (1, 0). Their linearisations away
/// from y = 0 are consistent, with ever longer steps.
fn disjoint_rows() -> Dense {
    Dense::new(
        &[FREE, FREE],
        &[("right", Cone::Nonnegative), ("disc", Cone::Nonnegative)],
        |x| 0.1 * (x[0] * x[0] + x[1] * x[1]),
        |x| vec![0.2 * x[0], 0.2 * x[1]],
        |x| vec![x[0] - 2.0, 1.0 - x[0] * x[0] - x[1] * x[1]],
        |x| vec![vec![1.0, 0.0], vec![-2.0 * x[0], -2.0 * x[1]]],
        |_, z| vec![vec![0.2 + 2.0 * z[1], 0.0], vec![0.0, 0.2 + 2.0 * z[1]]],
    )
}

#[test]
fn a_locally_infeasible_problem_stops_at_the_least_violation() {
    let p = disjoint_rows();
    let r = solve(&p, &[0.0, 0.3], None, &SqpSettings::offline()).unwrap();
    assert_eq!(r.status, SqpStatus::LocallyInfeasible, "{:?}", r.log.last());
    assert!(!r.status.is_success());
    assert!(
        (r.x[0] - 1.0).abs() < 1e-2 && r.x[1].abs() < 1e-2,
        "{:?}",
        r.x
    );
    let w = r.worst_row.expect("a violated row");
    assert!(w.violation > 0.4, "{w:?}");
    // the first linearisations are consistent, their steps long and rejected by the line search
    // at last; the elastic mode takes over from there
    assert!(!r.log[0].elastic, "{:?}", r.log[0]);
    assert!(r.log.last().unwrap().elastic, "{:?}", r.log.last());
}

/// min (x − 1)² + (y − 1)² s.t. 1 − x − y ≥ 0, the same row doubled (2 − 2x − 2y ≥ 0), and
/// x − y ≥ 0, active at the solution (0.5, 0.5) with a zero multiplier: no LICQ, no strict
/// complementarity. Only the combination z₀ + 2 z₁ = 1 of the doubled rows' multipliers is
/// determined.
fn degenerate_rows() -> Dense {
    Dense::new(
        &[FREE, FREE],
        &[
            ("half", Cone::Nonnegative),
            ("half_doubled", Cone::Nonnegative),
            ("diagonal", Cone::Nonnegative),
        ],
        |x| (x[0] - 1.0).powi(2) + (x[1] - 1.0).powi(2),
        |x| vec![2.0 * (x[0] - 1.0), 2.0 * (x[1] - 1.0)],
        |x| {
            vec![
                1.0 - x[0] - x[1],
                2.0 - 2.0 * x[0] - 2.0 * x[1],
                x[0] - x[1],
            ]
        },
        |_| vec![vec![-1.0, -1.0], vec![-2.0, -2.0], vec![1.0, -1.0]],
        |_, _| vec![vec![2.0, 0.0], vec![0.0, 2.0]],
    )
}

#[test]
fn a_degenerate_active_set_converges_to_the_solution() {
    let p = degenerate_rows();
    let s = SqpSettings::offline();
    let r = solve(&p, &[2.0, -1.0], None, &s).unwrap();
    assert_eq!(r.status, SqpStatus::Converged, "{:?}", r.log.last());
    assert!(
        (r.x[0] - 0.5).abs() < 1e-7 && (r.x[1] - 0.5).abs() < 1e-7,
        "{:?}",
        r.x
    );
    assert!((r.objective - 0.5).abs() < 1e-9);
    assert!(r.z.iter().all(|&z| z >= -s.tol_dual), "{:?}", r.z);
    assert!((r.z[0] + 2.0 * r.z[1] - 1.0).abs() < 1e-5, "{:?}", r.z);
    assert!(r.z[2].abs() < 1e-5, "{:?}", r.z);
}

#[test]
fn resume_after_an_iteration_limit_takes_the_uninterrupted_iterates() {
    let p = bounded_rosenbrock();
    let settings = SqpSettings {
        near_optimal_window: 0,
        ..SqpSettings::offline()
    };
    let x0 = [-1.2, 1.0];
    let full = solve(&p, &x0, None, &settings).unwrap();
    assert_eq!(full.status, SqpStatus::Converged);
    assert!(full.iterations >= 6, "{}", full.iterations);
    let cut_at = full.iterations / 2;
    let cut = SqpSettings {
        max_iterations: cut_at,
        ..settings.clone()
    };
    let first = solve(&p, &x0, None, &cut).unwrap();
    assert_eq!(first.status, SqpStatus::IterationLimit);
    assert_eq!(first.iterations, cut_at);
    let state = first
        .state
        .as_ref()
        .expect("a stopped solve keeps its state");
    assert_eq!(state.iterations(), cut_at);
    let rest = resume(&p, state, &settings).unwrap();
    assert_eq!(rest.status, SqpStatus::Converged);
    assert_eq!(rest.iterations, full.iterations);
    // the same iterates, bit for bit
    assert_eq!(rest.x, full.x);
    let objectives = |logs: &[&[lgrhp_sqp::IterationLog]]| -> Vec<(usize, u64)> {
        logs.iter()
            .flat_map(|l| l.iter())
            .map(|l| (l.iteration, l.objective.to_bits()))
            .collect()
    };
    assert_eq!(
        objectives(&[&first.log, &rest.log]),
        objectives(&[&full.log])
    );
}

#[test]
fn a_set_cancel_flag_stops_the_solve_before_its_first_iteration() {
    let p = bounded_rosenbrock();
    let cancel = Cancel::new();
    cancel.clone().set();
    assert!(cancel.is_set());
    let r = solve_cancellable(
        &p,
        &[-1.2, 1.0],
        None,
        &SqpSettings::offline(),
        Some(&cancel),
    )
    .unwrap();
    assert_eq!(r.status, SqpStatus::Cancelled);
    assert!(!r.status.is_success());
    assert_eq!(r.iterations, 0);
    assert_eq!(r.status.as_str(), "cancelled");
    // an unset flag changes nothing
    let free = Cancel::new();
    let a =
        solve_cancellable(&p, &[-1.2, 1.0], None, &SqpSettings::offline(), Some(&free)).unwrap();
    let b = solve(&p, &[-1.2, 1.0], None, &SqpSettings::offline()).unwrap();
    assert_eq!(a.status, SqpStatus::Converged);
    assert_eq!(a.x, b.x);
}
