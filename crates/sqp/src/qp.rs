//! The QP subproblem and its hand-off to Clarabel: the only file that touches Clarabel.

use crate::settings::QpLinearSolver;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

/// Cone of one group of QP rows, in the order the rows are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum QpCone {
    Zero(usize),
    Nonneg(usize),
    Soc(usize),
}

/// `min ½ xᵀPx + qᵀx  s.t.  b − A x ∈ K` (Clarabel's form). `P` is upper triangular.
#[derive(Clone)]
pub(crate) struct Qp {
    pub n: usize,
    pub p_rows: Vec<usize>,
    pub p_cols: Vec<usize>,
    pub p_vals: Vec<f64>,
    pub q: Vec<f64>,
    pub a_rows: Vec<usize>,
    pub a_cols: Vec<usize>,
    pub a_vals: Vec<f64>,
    pub b: Vec<f64>,
    pub cones: Vec<QpCone>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum QpOutcome {
    Solved,
    Infeasible,
    Unbounded,
    Failed,
}

pub(crate) struct QpSolution {
    pub outcome: QpOutcome,
    pub x: Vec<f64>,
    /// Dual of each row (in the dual cone).
    pub z: Vec<f64>,
    pub iterations: u32,
    pub status_text: String,
}

impl Qp {
    pub fn new(n: usize) -> Self {
        Qp {
            n,
            p_rows: Vec::new(),
            p_cols: Vec::new(),
            p_vals: Vec::new(),
            q: vec![0.0; n],
            a_rows: Vec::new(),
            a_cols: Vec::new(),
            a_vals: Vec::new(),
            b: Vec::new(),
            cones: Vec::new(),
        }
    }

    pub fn rows(&self) -> usize {
        self.b.len()
    }

    /// Appends one row `b_i − a_iᵀ x`, returning its index.
    pub fn push_row(&mut self, entries: impl IntoIterator<Item = (usize, f64)>, b: f64) -> usize {
        let r = self.b.len();
        for (c, v) in entries {
            self.a_rows.push(r);
            self.a_cols.push(c);
            self.a_vals.push(v);
        }
        self.b.push(b);
        r
    }

    pub fn push_cone(&mut self, cone: QpCone) {
        // merge consecutive cones of the same elementwise kind
        match (self.cones.last_mut(), cone) {
            (Some(QpCone::Zero(k)), QpCone::Zero(d)) => *k += d,
            (Some(QpCone::Nonneg(k)), QpCone::Nonneg(d)) => *k += d,
            _ => self.cones.push(cone),
        }
    }

    pub fn solve(
        self,
        max_iter: u32,
        tol: f64,
        refinement: u32,
        linear_solver: QpLinearSolver,
    ) -> QpSolution {
        let m = self.b.len();
        let p = CscMatrix::new_from_triplets(self.n, self.n, self.p_rows, self.p_cols, self.p_vals);
        let a = CscMatrix::new_from_triplets(m, self.n, self.a_rows, self.a_cols, self.a_vals);
        let cones: Vec<SupportedConeT<f64>> = self
            .cones
            .iter()
            .filter(|c| !matches!(c, QpCone::Zero(0) | QpCone::Nonneg(0)))
            .map(|c| match *c {
                QpCone::Zero(d) => SupportedConeT::ZeroConeT(d),
                QpCone::Nonneg(d) => SupportedConeT::NonnegativeConeT(d),
                QpCone::Soc(d) => SupportedConeT::SecondOrderConeT(d),
            })
            .collect();
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(max_iter)
            .tol_feas(tol)
            .tol_gap_abs(tol)
            .tol_gap_rel(tol)
            .presolve_enable(false)
            .iterative_refinement_max_iter(refinement)
            .direct_solve_method(linear_solver.clarabel_name().to_string())
            // one thread per QP: parallelism comes from solving episodes side by side
            .max_threads(1)
            .build();
        let settings = match settings {
            Ok(s) => s,
            Err(e) => return failed(self.n, m, format!("QP settings rejected: {e}")),
        };
        let t_setup = std::time::Instant::now();
        let mut solver = match DefaultSolver::new(&p, &self.q, &a, &self.b, &cones, settings) {
            Ok(s) => s,
            Err(e) => return failed(self.n, m, format!("QP setup failed: {e}")),
        };
        let setup_ms = t_setup.elapsed().as_secs_f64() * 1e3;
        let t_solve = std::time::Instant::now();
        solver.solve();
        if std::env::var_os("LGRHP_QP_TIMING").is_some() {
            eprintln!(
                "  clarabel: setup {setup_ms:.2} ms, solve {:.2} ms, {} iterations, nnz(A) {}",
                t_solve.elapsed().as_secs_f64() * 1e3,
                solver.solution.iterations,
                a.nnz()
            );
        }
        let sol = &solver.solution;
        let outcome = match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => QpOutcome::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpOutcome::Infeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                QpOutcome::Unbounded
            }
            // an interior-point run that stalls close to optimality still gives a usable step;
            // the caller checks the step against the linearisation itself
            SolverStatus::MaxIterations | SolverStatus::InsufficientProgress
                if sol.r_prim < 1e-6 && sol.r_dual < 1e-6 =>
            {
                QpOutcome::Solved
            }
            _ => QpOutcome::Failed,
        };
        QpSolution {
            outcome,
            x: sol.x.clone(),
            z: sol.z.clone(),
            iterations: sol.iterations,
            status_text: format!("{:?}", sol.status),
        }
    }
}

fn failed(n: usize, m: usize, text: String) -> QpSolution {
    QpSolution {
        outcome: QpOutcome::Failed,
        x: vec![0.0; n],
        z: vec![0.0; m],
        iterations: 0,
        status_text: text,
    }
}
