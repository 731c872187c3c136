//! The QP subproblem and its hand-off to Clarabel: the only file that touches Clarabel.

use crate::settings::QpLinearSolver;
use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};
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

/// Primal regularisation of the equality QP's KKT matrix (on top of the Hessian model's own).
const EQ_DELTA: f64 = 1e-9;
/// Dual regularisation (the −εI block) of the equality QP's KKT matrix.
const EQ_EPS: f64 = 1e-9;
/// Iterative-refinement steps against the unregularised KKT matrix.
const EQ_REFINEMENT: usize = 3;
/// Relative residual of the unregularised KKT system above which the rows count as inconsistent.
const EQ_RESIDUAL: f64 = 1e-8;

impl Qp {
    /// Solves a QP whose rows are all equalities (`A x = b`, only zero cones) directly: one
    /// sparse LDLᵀ (QDLDL, AMD ordering) of the quasi-definite KKT matrix
    /// `[P + δI  Aᵀ; A  −εI]`, refined against the unregularised one. The multipliers follow
    /// Clarabel's convention (`P x + q + Aᵀ z = 0`), so the result stands in for
    /// [`Qp::solve`]'s. An inconsistent or (numerically) rank-deficient set of rows leaves a
    /// residual and is reported as infeasible.
    pub fn solve_equality(&self) -> QpSolution {
        let (n, m) = (self.n, self.b.len());
        if self.cones.iter().any(|c| !matches!(c, QpCone::Zero(_))) {
            return failed(n, m, "solve_equality: the QP has inequality rows".into());
        }
        let dim = n + m;
        let t0 = std::time::Instant::now();
        // the upper triangle of the KKT matrix: P (upper), Aᵀ above the diagonal, −εI
        let cap = self.p_vals.len() + self.a_vals.len() + dim;
        let (mut ri, mut ci, mut vi) = (
            Vec::with_capacity(cap),
            Vec::with_capacity(cap),
            Vec::with_capacity(cap),
        );
        ri.extend_from_slice(&self.p_rows);
        ci.extend_from_slice(&self.p_cols);
        vi.extend_from_slice(&self.p_vals);
        for k in 0..self.a_vals.len() {
            ri.push(self.a_cols[k]);
            ci.push(n + self.a_rows[k]);
            vi.push(self.a_vals[k]);
        }
        for j in 0..dim {
            ri.push(j);
            ci.push(j);
            vi.push(if j < n { EQ_DELTA } else { -EQ_EPS });
        }
        let k = CscMatrix::new_from_triplets(dim, dim, ri, ci, vi);
        let mut signs = vec![1i8; dim];
        signs[n..].fill(-1);
        let settings = QDLDLSettingsBuilder::default().Dsigns(signs).build();
        let Ok(settings) = settings else {
            return failed(n, m, "QDLDL settings rejected".into());
        };
        let mut ldl = match QDLDLFactorisation::new(&k, Some(settings)) {
            Ok(f) => f,
            Err(e) => return failed(n, m, format!("LDL factorisation failed: {e:?}")),
        };
        let t_factor = t0.elapsed().as_secs_f64() * 1e3;
        let mut rhs: Vec<f64> = self.q.iter().map(|v| -v).collect();
        rhs.extend_from_slice(&self.b);
        // the unregularised product K₀ v (upper triangle stored; the regularisation removed)
        let k0_mul = |v: &[f64], out: &mut [f64]| {
            out.fill(0.0);
            for col in 0..dim {
                for idx in k.colptr[col]..k.colptr[col + 1] {
                    let row = k.rowval[idx];
                    let mut a = k.nzval[idx];
                    if row == col {
                        a -= if col < n { EQ_DELTA } else { -EQ_EPS };
                        out[row] += a * v[col];
                    } else {
                        out[row] += a * v[col];
                        out[col] += a * v[row];
                    }
                }
            }
        };
        let mut sol = rhs.clone();
        ldl.solve(&mut sol);
        let mut kv = vec![0.0; dim];
        let mut res = vec![0.0; dim];
        for _ in 0..EQ_REFINEMENT {
            k0_mul(&sol, &mut kv);
            for i in 0..dim {
                res[i] = rhs[i] - kv[i];
            }
            ldl.solve(&mut res);
            for i in 0..dim {
                sol[i] += res[i];
            }
        }
        k0_mul(&sol, &mut kv);
        let scale = rhs.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        let worst = (0..dim).fold(0.0f64, |a, i| a.max((rhs[i] - kv[i]).abs()));
        let finite = sol.iter().all(|v| v.is_finite());
        let outcome = if finite && worst <= EQ_RESIDUAL * scale {
            QpOutcome::Solved
        } else {
            QpOutcome::Infeasible
        };
        QpSolution {
            outcome,
            x: sol[..n].to_vec(),
            z: sol[n..].to_vec(),
            iterations: 0,
            status_text: format!(
                "Direct (KKT residual {worst:.1e}, {:.2} ms, {t_factor:.2} ms to factorise, nnz(L) {})",
                t0.elapsed().as_secs_f64() * 1e3,
                ldl.L.nnz()
            ),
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

#[cfg(test)]
mod tests {
    use super::*;

    /// min ½(x0² + 2 x1² + x2²) + x0 − x2  s.t.  x0 + x1 + x2 = 1,  x0 − x2 = 0.5
    fn small() -> Qp {
        let mut qp = Qp::new(3);
        for (j, v) in [(0, 1.0), (1, 2.0), (2, 1.0)] {
            qp.p_rows.push(j);
            qp.p_cols.push(j);
            qp.p_vals.push(v);
        }
        qp.q = vec![1.0, 0.0, -1.0];
        qp.push_row([(0, 1.0), (1, 1.0), (2, 1.0)], 1.0);
        qp.push_row([(0, 1.0), (2, -1.0)], 0.5);
        qp.push_cone(QpCone::Zero(2));
        qp
    }

    #[test]
    fn the_direct_equality_solve_matches_clarabel_and_its_kkt_conditions() {
        let qp = small();
        let direct = qp.solve_equality();
        let ip = qp.clone().solve(100, 1e-10, 5, QpLinearSolver::Qdldl);
        assert_eq!(direct.outcome, QpOutcome::Solved, "{}", direct.status_text);
        assert_eq!(ip.outcome, QpOutcome::Solved);
        for (a, b) in direct.x.iter().zip(&ip.x) {
            assert!((a - b).abs() < 1e-7, "x: {:?} against {:?}", direct.x, ip.x);
        }
        for (a, b) in direct.z.iter().zip(&ip.z) {
            assert!((a - b).abs() < 1e-6, "z: {:?} against {:?}", direct.z, ip.z);
        }
        // stationarity P x + q + Aᵀ z = 0 and A x = b, by hand
        let (x, z) = (&direct.x, &direct.z);
        let grad = [
            x[0] + 1.0 + z[0] + z[1],
            2.0 * x[1] + z[0],
            x[2] - 1.0 + z[0] - z[1],
        ];
        assert!(grad.iter().all(|g| g.abs() < 1e-9), "stationarity {grad:?}");
        assert!((x[0] + x[1] + x[2] - 1.0).abs() < 1e-9);
        assert!((x[0] - x[2] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn inconsistent_or_inequality_rows_are_not_solved_directly() {
        let mut qp = small();
        // x0 − x2 = 0.7 contradicts x0 − x2 = 0.5
        qp.push_row([(0, 1.0), (2, -1.0)], 0.7);
        qp.push_cone(QpCone::Zero(1));
        assert_eq!(qp.solve_equality().outcome, QpOutcome::Infeasible);
        // a consistent duplicate row is solved (the regularisation spreads its multiplier)
        let mut dup = small();
        dup.push_row([(0, 1.0), (2, -1.0)], 0.5);
        dup.push_cone(QpCone::Zero(1));
        let s = dup.solve_equality();
        assert_eq!(s.outcome, QpOutcome::Solved, "{}", s.status_text);
        assert!((s.x[0] - s.x[2] - 0.5).abs() < 1e-8);
        let mut ineq = small();
        ineq.push_row([(1, 1.0)], 2.0);
        ineq.push_cone(QpCone::Nonneg(1));
        assert_eq!(ineq.solve_equality().outcome, QpOutcome::Failed);
    }
}
