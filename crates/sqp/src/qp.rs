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
    /// An equality QP whose rows are consistent but whose stationarity the direct solve could
    /// not meet (a direction the Hessian model leaves flat and the set leaves free: the set
    /// misses a row that bounds the step). The solution is a usable guess of the step, not a
    /// solution.
    Inexact,
    /// An equality QP whose rows are linearly dependent and consistent only to within
    /// [`EQ_RESIDUAL_DEPENDENT`] (e.g. a corner force's normal bound and both its friction rows
    /// active at once, whose constant terms the curvature of a trial point left slightly apart):
    /// the regularised solve's compromise, stationary, off the rows by at most that. Usable where
    /// the caller checks every row of the result itself (the active-set projections), not as a
    /// QP step.
    Dependent,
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
        tracing::trace!(
            setup_ms,
            solve_ms = t_solve.elapsed().as_secs_f64() * 1e3,
            iterations = solver.solution.iterations,
            nnz_a = a.nnz(),
            "clarabel"
        );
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
                if sol.r_prim < 1e-6
                    && sol.r_dual < 1e-6
                    && sol.x.iter().all(|v| v.abs() <= STALLED_STEP_MAX) =>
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

/// The largest component of a stalled interior point's solution still taken as a step: the
/// variables are scaled to O(1)–O(10^2), and a run that stalls while diverging along a direction
/// of tiny curvature (seen: components of 1e13 with residuals below 1e-6) has to count as failed.
const STALLED_STEP_MAX: f64 = 1e6;

/// How much more fill than with a fresh AMD ordering a reused ordering may cause.
const ORDERING_FILL_LIMIT: f64 = 1.25;
/// The share of nodes new to a cached order above which it is not reused at all.
const ORDERING_NEW_NODES: f64 = 0.05;

/// The elimination order of the last equality QP's KKT matrix, by node label (a variable, or a
/// constraint row named by the caller), reused for the next equality QP: consecutive ones of a
/// solve differ in a few rows, and the AMD ordering is about half the cost of a factorisation
/// at n = 4. Nodes new to the set go last; a reused order that causes more than
/// [`ORDERING_FILL_LIMIT`] times the fill of the last fresh one is replaced by a fresh one.
#[derive(Clone, Debug, Default)]
pub(crate) struct EqualityOrdering {
    /// labels in elimination order
    order: Vec<usize>,
    /// nnz(L) with the last fresh AMD ordering
    fresh_nnz: usize,
}

impl EqualityOrdering {
    /// The cached order restricted to `labels` (node k has label `labels[k]`), the nodes it
    /// does not know appended; `None` without a cached order.
    fn order_for(&self, labels: &[usize]) -> Option<Vec<usize>> {
        if self.order.is_empty() {
            return None;
        }
        let space = labels.iter().chain(&self.order).max().map_or(0, |&l| l + 1);
        let mut node_of = vec![usize::MAX; space];
        for (k, &l) in labels.iter().enumerate() {
            node_of[l] = k;
        }
        let mut placed = vec![false; labels.len()];
        let mut perm = Vec::with_capacity(labels.len());
        for &l in &self.order {
            let k = node_of[l];
            if k != usize::MAX && !placed[k] {
                placed[k] = true;
                perm.push(k);
            }
        }
        // the new nodes go last in their natural order, which is only harmless for a few: a
        // set that grew a lot (measured: 2 500 → 10 000 rows, a reused order whose fill took
        // 100 s to factorise) gets a fresh AMD order instead
        let new_nodes = labels.len() - perm.len();
        if new_nodes as f64 > ORDERING_NEW_NODES * labels.len() as f64 {
            return None;
        }
        perm.extend((0..labels.len()).filter(|&k| !placed[k]));
        Some(perm)
    }
}

/// Primal regularisation of the equality QP's KKT matrix (on top of the Hessian model's own).
const EQ_DELTA: f64 = 1e-9;
/// Dual regularisation (the −εI block) of the equality QP's KKT matrix.
const EQ_EPS: f64 = 1e-9;
/// Iterative-refinement steps against the unregularised KKT matrix.
const EQ_REFINEMENT: usize = 3;
/// At most this many, while each halves the residual.
const EQ_REFINEMENT_MAX: usize = 30;
/// Relative residual of the rows (`Ad = b`) of the unregularised KKT system above which they
/// count as inconsistent.
const EQ_RESIDUAL: f64 = 1e-8;
/// Relative residual of the rows up to which a set whose refinement stalls above
/// [`EQ_RESIDUAL`] counts as dependent rather than inconsistent ([`QpOutcome::Dependent`]).
const EQ_RESIDUAL_DEPENDENT: f64 = 1e-6;
/// Relative residual of stationarity (`Hd + q − Aᵀz`) accepted: the interior point's own
/// accuracy (Clarabel's tolerances are 1e-6 relative; 1e-7 with margin). Flat directions of the
/// Hessian model (corner-force redistributions the objective leaves free) keep the direct solve
/// from going much below that; a stricter test sent such steps to the interior point.
const EQ_DUAL_RESIDUAL: f64 = 1e-7;

impl Qp {
    /// Solves a QP whose rows are all equalities (`A x = b`, only zero cones) directly: one
    /// sparse LDLᵀ (QDLDL, AMD ordering) of the quasi-definite KKT matrix
    /// `[P + δI  Aᵀ; A  −εI]`, refined against the unregularised one. The multipliers follow
    /// Clarabel's convention (`P x + q + Aᵀ z = 0`), so the result stands in for
    /// [`Qp::solve`]'s. An inconsistent or (numerically) rank-deficient set of rows leaves a
    /// residual and is reported as infeasible; dependent rows whose residual stays within
    /// [`EQ_RESIDUAL_DEPENDENT`] as [`QpOutcome::Dependent`].
    pub fn solve_equality(
        &self,
        ordering: Option<(&[usize], &mut EqualityOrdering)>,
    ) -> QpSolution {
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
        let k = csc_from_triplets(dim, &ri, &ci, &vi);
        let t_csc = t0.elapsed().as_secs_f64() * 1e3;
        let mut signs = vec![1i8; dim];
        signs[n..].fill(-1);
        let factorise = |perm: Option<Vec<usize>>| {
            let mut b = QDLDLSettingsBuilder::default();
            b.Dsigns(signs.clone());
            if let Some(p) = perm {
                b.perm(p);
            }
            let settings = b
                .build()
                .map_err(|e| format!("QDLDL settings rejected: {e}"))?;
            QDLDLFactorisation::new(&k, Some(settings))
                .map_err(|e| format!("LDL factorisation failed: {e:?}"))
        };
        let mut ldl = match ordering {
            Some((labels, cache)) if labels.len() == dim => {
                let reused = cache.order_for(labels);
                let mut f = match factorise(reused.clone()) {
                    Ok(f) => f,
                    Err(e) => return failed(n, m, e),
                };
                if reused.is_some()
                    && f.L.nnz() as f64 > ORDERING_FILL_LIMIT * cache.fresh_nnz as f64
                {
                    // the set moved too far from the one the order was made for: a fresh AMD
                    f = match factorise(None) {
                        Ok(f) => f,
                        Err(e) => return failed(n, m, e),
                    };
                    cache.fresh_nnz = f.L.nnz();
                } else if reused.is_none() {
                    cache.fresh_nnz = f.L.nnz();
                }
                cache.order = f.perm.iter().map(|&i| labels[i]).collect();
                f
            }
            _ => match factorise(None) {
                Ok(f) => f,
                Err(e) => return failed(n, m, e),
            },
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
        // the residual in two parts: stationarity (the first n rows: Hd + q − Aᵀz, whose
        // accuracy the Hessian model's flat directions limit, as they limit an interior point's)
        // and the rows (Ad = b: an inconsistent set shows here)
        let part =
            |v: &[f64], r: std::ops::Range<usize>| v[r].iter().fold(0.0f64, |a, x| a.max(x.abs()));
        let (scale_d, scale_p) = (part(&rhs, 0..n).max(1.0), part(&rhs, n..dim).max(1.0));
        let meets = |res: &[f64]| {
            part(res, 0..n) <= EQ_DUAL_RESIDUAL * scale_d
                && part(res, n..dim) <= EQ_RESIDUAL * scale_p
        };
        // refinement against the unregularised matrix until the residual meets the test, at
        // least EQ_REFINEMENT steps and at most EQ_REFINEMENT_MAX, stopping when a step no
        // longer halves it (flat or dependent directions: more steps would not help)
        let mut worst = f64::INFINITY;
        let mut steps = 0;
        loop {
            k0_mul(&sol, &mut kv);
            for i in 0..dim {
                res[i] = rhs[i] - kv[i];
            }
            let w = part(&res, 0..dim);
            let stalled = w > 0.5 * worst;
            worst = w;
            if steps >= EQ_REFINEMENT && (meets(&res) || stalled || steps >= EQ_REFINEMENT_MAX) {
                break;
            }
            ldl.solve(&mut res);
            for i in 0..dim {
                sol[i] += res[i];
            }
            steps += 1;
        }
        // (res holds the residual of `sol` here)
        let finite = sol.iter().all(|v| v.is_finite());
        let outcome = if !finite {
            QpOutcome::Infeasible
        } else if meets(&res) {
            QpOutcome::Solved
        } else if part(&res, n..dim) <= EQ_RESIDUAL * scale_p {
            QpOutcome::Inexact
        } else if part(&res, n..dim) <= EQ_RESIDUAL_DEPENDENT * scale_p
            && part(&res, 0..n) <= EQ_DUAL_RESIDUAL * scale_d
        {
            QpOutcome::Dependent
        } else {
            QpOutcome::Infeasible
        };
        QpSolution {
            outcome,
            x: sol[..n].to_vec(),
            z: sol[n..].to_vec(),
            iterations: 0,
            status_text: format!(
                "Direct (KKT residual {worst:.1e} (stationarity {:.1e} of scale {scale_d:.1e}, rows {:.1e} of {scale_p:.1e}) after {steps} refinement steps, {:.2} ms, {t_factor:.2} ms to factorise ({t_csc:.2} of it assembling), nnz(L) {})",
                part(&res, 0..n),
                part(&res, n..dim),
                t0.elapsed().as_secs_f64() * 1e3,
                ldl.L.nnz()
            ),
        }
    }
}

/// A square CSC matrix from triplets, duplicates summed: a counting sort by column, then each
/// (short) column sorted by row. Several times faster than Clarabel's general
/// `new_from_triplets` on the equality QPs' KKT matrices, where assembly was a third of the work.
fn csc_from_triplets(dim: usize, ri: &[usize], ci: &[usize], vi: &[f64]) -> CscMatrix<f64> {
    let mut start = vec![0usize; dim + 1];
    for &c in ci {
        start[c + 1] += 1;
    }
    for c in 0..dim {
        start[c + 1] += start[c];
    }
    let mut next = start.clone();
    let mut entries = vec![(0usize, 0.0f64); vi.len()];
    for k in 0..vi.len() {
        let c = ci[k];
        entries[next[c]] = (ri[k], vi[k]);
        next[c] += 1;
    }
    let mut colptr = Vec::with_capacity(dim + 1);
    let mut rowval = Vec::with_capacity(vi.len());
    let mut nzval = Vec::with_capacity(vi.len());
    colptr.push(0);
    for c in 0..dim {
        let col = &mut entries[start[c]..start[c + 1]];
        col.sort_unstable_by_key(|e| e.0);
        for &(r, v) in col.iter() {
            if rowval.len() > colptr[c] && rowval.last() == Some(&r) {
                *nzval.last_mut().expect("an entry") += v;
            } else {
                rowval.push(r);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(dim, dim, colptr, rowval, nzval)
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
        let direct = qp.solve_equality(None);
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
    fn triplets_become_the_same_csc_matrix_as_clarabels() {
        let ri = [0, 2, 1, 0, 2, 0, 1];
        let ci = [0, 2, 1, 2, 2, 0, 2];
        let vi = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0];
        let ours = csc_from_triplets(3, &ri, &ci, &vi);
        let theirs = CscMatrix::new_from_triplets(3, 3, ri.to_vec(), ci.to_vec(), vi.to_vec());
        assert_eq!(ours.colptr, theirs.colptr);
        assert_eq!(ours.rowval, theirs.rowval);
        assert_eq!(ours.nzval, theirs.nzval);
        assert_eq!(ours.nzval, vec![7.0, 3.0, 4.0, 7.0, 7.0]);
    }

    #[test]
    fn inconsistent_or_inequality_rows_are_not_solved_directly() {
        let mut qp = small();
        // x0 − x2 = 0.7 contradicts x0 − x2 = 0.5
        qp.push_row([(0, 1.0), (2, -1.0)], 0.7);
        qp.push_cone(QpCone::Zero(1));
        assert_eq!(qp.solve_equality(None).outcome, QpOutcome::Infeasible);
        // a consistent duplicate row is solved (the regularisation spreads its multiplier)
        let mut dup = small();
        dup.push_row([(0, 1.0), (2, -1.0)], 0.5);
        dup.push_cone(QpCone::Zero(1));
        let s = dup.solve_equality(None);
        assert_eq!(s.outcome, QpOutcome::Solved, "{}", s.status_text);
        assert!((s.x[0] - s.x[2] - 0.5).abs() < 1e-8);
        let mut ineq = small();
        ineq.push_row([(1, 1.0)], 2.0);
        ineq.push_cone(QpCone::Nonneg(1));
        assert_eq!(ineq.solve_equality(None).outcome, QpOutcome::Failed);
    }

    #[test]
    fn a_dependent_set_apart_by_a_rounding_error_is_dependent_not_infeasible() {
        // x0 − x2 = 0.5 + 3e-7 beside x0 − x2 = 0.5: dependent rows whose constant terms differ
        // by what the curvature of a trial point leaves (the projections' case): the compromise,
        // stationary, within 1e-6 of both rows
        let mut qp = small();
        qp.push_row([(0, 1.0), (2, -1.0)], 0.5 + 3e-7);
        qp.push_cone(QpCone::Zero(1));
        let s = qp.solve_equality(None);
        assert_eq!(s.outcome, QpOutcome::Dependent, "{}", s.status_text);
        let d = s.x[0] - s.x[2];
        assert!(
            (d - 0.5).abs() <= 3e-7 && (d - 0.5 - 3e-7).abs() <= 3e-7,
            "x0 − x2 = {d}"
        );
        assert!((s.x[0] + s.x[1] + s.x[2] - 1.0).abs() < 1e-9);
        // the same rows 1e-4 apart: inconsistent
        let mut far = small();
        far.push_row([(0, 1.0), (2, -1.0)], 0.5 + 1e-4);
        far.push_cone(QpCone::Zero(1));
        assert_eq!(far.solve_equality(None).outcome, QpOutcome::Infeasible);
    }

    #[test]
    fn a_flat_free_direction_is_inexact_not_solved() {
        // min ½x0² + x1 s.t. x0 = 0.5: unbounded along x1 (no curvature, no row), so no
        // stationary point exists; the rows are consistent, so the answer is a guess, not a
        // solution, and not a proof of infeasibility either
        let mut qp = Qp::new(2);
        qp.p_rows.push(0);
        qp.p_cols.push(0);
        qp.p_vals.push(1.0);
        qp.q[1] = 1.0;
        qp.push_row([(0, 1.0)], 0.5);
        qp.push_cone(QpCone::Zero(1));
        let s = qp.solve_equality(None);
        assert_eq!(s.outcome, QpOutcome::Inexact, "{}", s.status_text);
        assert!(
            (s.x[0] - 0.5).abs() < 1e-9,
            "the row holds: x0 = {}",
            s.x[0]
        );
        // with curvature along x1 the same QP is solved: x1 = −1 (½x1² + x1)
        qp.p_rows.push(1);
        qp.p_cols.push(1);
        qp.p_vals.push(1.0);
        let s = qp.solve_equality(None);
        assert_eq!(s.outcome, QpOutcome::Solved, "{}", s.status_text);
        assert!((s.x[1] + 1.0).abs() < 1e-9 && (s.x[0] - 0.5).abs() < 1e-9);
    }

    #[test]
    fn a_cached_order_is_reused_for_a_few_new_nodes_only() {
        let cache = EqualityOrdering {
            order: (0..100).rev().collect(),
            fresh_nnz: 1,
        };
        // the same nodes in another storage order: the cached order, by label
        let labels: Vec<usize> = (0..100).collect();
        let perm = cache.order_for(&labels).expect("an order");
        assert_eq!(perm, (0..100).rev().collect::<Vec<_>>());
        // 4 new nodes (of 104) go last, in their natural order
        let labels: Vec<usize> = (0..104).collect();
        let perm = cache.order_for(&labels).expect("an order");
        assert_eq!(&perm[100..], &[100, 101, 102, 103]);
        assert_eq!(perm[0], 99);
        // a set that grew by half: no reuse (a fresh AMD order)
        let labels: Vec<usize> = (0..150).collect();
        assert!(cache.order_for(&labels).is_none());
        assert!(EqualityOrdering::default().order_for(&labels).is_none());
    }
}
