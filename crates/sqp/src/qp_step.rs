//! The QP step: the screened QP over the linearisation (elastic on request), solved by
//! Clarabel, with the rows the step violates added and the QP solved again.

use crate::active_set::{predicted_step, ActiveSet};
use crate::hessian::HessianModel;
use crate::qp::{Qp, QpCone, QpOutcome, QpSolution};
use crate::structure::Structure;
use crate::{Cone, Evaluation, Nlp, SqpSettings};

/// Largest violation of a screened row (or bound) by a QP step that is accepted without solving
/// the QP again with the row in it; the row joins the working set for the next iteration.
const SCREEN_RESOLVE_TOL: f64 = 1e-4;

/// What every QP of one iteration shares: the problem, its structure, the Hessian model and the
/// Jacobian (by rows) of the current linearisation.
pub(crate) struct QpContext<'a, P: Nlp> {
    pub p: &'a P,
    pub st: &'a Structure,
    pub hm: &'a HessianModel,
    pub jac_rows: &'a [Vec<(usize, f64)>],
    pub settings: &'a SqpSettings,
}

impl<P: Nlp> QpContext<'_, P> {
    /// Row i's linearised value `h_i + J_i d`, with `h` = `rows`.
    pub fn linearised(&self, rows: &[f64], i: usize, d: &[f64]) -> f64 {
        rows[i] + self.jac_rows[i].iter().map(|&(c, v)| v * d[c]).sum::<f64>()
    }
}

/// One QP to solve at the linearisation point `x`.
pub(crate) struct QpRequest<'a> {
    /// The gradient and row values of the QP (the rows shifted for a second-order correction).
    pub ev: &'a Evaluation,
    pub x: &'a [f64],
    /// Clarabel's feasibility and gap tolerance.
    pub tol: f64,
    /// The elastic QP, every relaxation at this ℓ1 price.
    pub elastic_price: Option<f64>,
    /// A zero gradient: the smallest step (in the model's metric) back onto the rows.
    pub feasibility_only: bool,
    /// The componentwise trust region `|Δ_j| ≤ r_j`.
    pub trust: Option<&'a [f64]>,
}

/// Which rows go into the QP.
#[derive(Clone, Debug)]
pub(crate) struct WorkingSet {
    pub include: Vec<bool>,
    pub bound_lo: Vec<bool>,
    pub bound_hi: Vec<bool>,
}

impl WorkingSet {
    pub fn new(m: usize, n: usize) -> Self {
        WorkingSet {
            include: vec![false; m],
            bound_lo: vec![false; n],
            bound_hi: vec![false; n],
        }
    }

    /// Adds the rows within their screen margin at the current point, and the bounds within a
    /// quarter of their range (everything when screening is off).
    pub fn add_near<P: Nlp>(
        &mut self,
        p: &P,
        st: &Structure,
        ev: &Evaluation,
        x: &[f64],
        screening: bool,
    ) {
        let (lo, hi) = p.bounds();
        for i in 0..st.m {
            if st.row_cone[i] == Cone::Nonnegative {
                let keep = match st.row_margin[i] {
                    Some(mg) if screening => ev.rows[i] <= mg,
                    _ => true,
                };
                self.include[i] |= keep;
            }
        }
        for j in 0..st.n {
            let range = hi[j] - lo[j];
            let margin = if range.is_finite() { 0.25 * range } else { 1.0 };
            self.bound_hi[j] |= hi[j].is_finite() && (!screening || hi[j] - x[j] <= margin);
            self.bound_lo[j] |= lo[j].is_finite() && (!screening || x[j] - lo[j] <= margin);
        }
    }

    /// Adds the rows and bounds of an active set.
    pub fn add_active(&mut self, active: &ActiveSet) {
        for (inc, &a) in self.include.iter_mut().zip(&active.rows) {
            *inc |= a;
        }
        for j in 0..self.bound_hi.len() {
            self.bound_hi[j] |= active.hi[j];
            self.bound_lo[j] |= active.lo[j];
        }
    }
}

pub(crate) struct QpStep {
    pub dx: Vec<f64>,
    pub z: Vec<f64>,
    pub zb: Vec<f64>,
    /// ℓ1 relaxation used by the elastic QP (0 for a normal QP).
    pub relaxation: f64,
    pub rows: usize,
    pub vars: usize,
    pub iterations: u32,
    pub rounds: usize,
    pub elastic: bool,
}

pub(crate) enum QpResult {
    Step(QpStep),
    Infeasible,
    /// The QP's objective is unbounded below on its rows: a Hessian model or problem defect,
    /// which no relaxation mends.
    Unbounded(String),
    Failed(String),
}

/// A QP built over the working set, with where its rows and variables come from.
struct BuiltQp {
    qp: Qp,
    /// (QP row, NLP row)
    row_of: Vec<(usize, usize)>,
    /// (QP row, variable, upper)
    bound_rows: Vec<(usize, usize, bool)>,
    /// the elastic relaxations' variables
    elastic_vars: Vec<usize>,
}

/// The QP of `req` over the rows of `ws`: variables Δ (n), then the elastic relaxations.
fn build_qp<P: Nlp>(cx: &QpContext<P>, req: &QpRequest, ws: &WorkingSet) -> BuiltQp {
    let (p, st, ev) = (cx.p, cx.st, req.ev);
    let (lo, hi) = p.bounds();
    let n = st.n;
    // the elastic QP relaxes the rows x violates (or every row): with d = 0 and each
    // relaxation at its row's violation it is feasible either way
    let relax_all = !cx.settings.elastic_violated_rows_only;
    let elastic = req.elastic_price.is_some();
    let mut qp = Qp::new(n);
    qp.p_rows.extend_from_slice(&cx.hm.rows);
    qp.p_cols.extend_from_slice(&cx.hm.cols);
    qp.p_vals.extend_from_slice(&cx.hm.vals);
    if req.feasibility_only {
        qp.q.fill(0.0);
    } else {
        qp.q.copy_from_slice(&ev.gradient);
    }
    let mut row_of: Vec<(usize, usize)> = Vec::new();
    let mut elastic_vars: Vec<usize> = Vec::new();
    let new_var = |qp: &mut Qp| {
        qp.q.push(0.0);
        qp.n += 1;
        qp.n - 1
    };
    let negated = |i: usize| {
        cx.jac_rows[i]
            .iter()
            .map(|&(c, v)| (c, -v))
            .collect::<Vec<_>>()
    };
    // equality rows
    let mut zero_rows = 0;
    for i in (0..st.m).filter(|&i| st.row_cone[i] == Cone::Zero) {
        let r = qp.push_row(negated(i), ev.rows[i]);
        if elastic && (relax_all || ev.rows[i] != 0.0) {
            let tp = new_var(&mut qp);
            let tm = new_var(&mut qp);
            qp.a_rows.extend_from_slice(&[r, r]);
            qp.a_cols.extend_from_slice(&[tp, tm]);
            qp.a_vals.extend_from_slice(&[-1.0, 1.0]);
            elastic_vars.extend_from_slice(&[tp, tm]);
        }
        row_of.push((r, i));
        zero_rows += 1;
    }
    qp.push_cone(QpCone::Zero(zero_rows));
    // nonnegative rows
    let mut nn_rows = 0;
    for i in (0..st.m).filter(|&i| st.row_cone[i] == Cone::Nonnegative && ws.include[i]) {
        let r = qp.push_row(negated(i), ev.rows[i]);
        if elastic && (relax_all || ev.rows[i] < 0.0) {
            let t = new_var(&mut qp);
            qp.a_rows.push(r);
            qp.a_cols.push(t);
            qp.a_vals.push(-1.0);
            elastic_vars.push(t);
        }
        row_of.push((r, i));
        nn_rows += 1;
    }
    // bound rows
    let mut bound_rows: Vec<(usize, usize, bool)> = Vec::new();
    for j in 0..n {
        if ws.bound_hi[j] {
            let r = qp.push_row([(j, 1.0)], hi[j] - req.x[j]);
            bound_rows.push((r, j, true));
            nn_rows += 1;
        }
        if ws.bound_lo[j] {
            let r = qp.push_row([(j, -1.0)], req.x[j] - lo[j]);
            bound_rows.push((r, j, false));
            nn_rows += 1;
        }
    }
    // one relaxation per SOC block (its first row), created before the nonnegativity rows of
    // the relaxations below
    let soc_elastic: Vec<usize> = if elastic {
        st.soc_blocks
            .iter()
            .map(|_| {
                let t = new_var(&mut qp);
                elastic_vars.push(t);
                t
            })
            .collect()
    } else {
        Vec::new()
    };
    // componentwise trust region |Δ_j| ≤ r_j (its multipliers belong to no NLP row)
    if let Some(r) = req.trust {
        for j in (0..n).filter(|&j| r[j].is_finite()) {
            qp.push_row([(j, 1.0)], r[j]);
            qp.push_row([(j, -1.0)], r[j]);
            nn_rows += 2;
        }
    }
    for &t in &elastic_vars {
        qp.push_row([(t, -1.0)], 0.0);
        nn_rows += 1;
    }
    qp.push_cone(QpCone::Nonneg(nn_rows));
    // second-order cone blocks
    for (k, &(s, l)) in st.soc_blocks.iter().enumerate() {
        for i in s..s + l {
            let r = qp.push_row(negated(i), ev.rows[i]);
            if i == s && elastic {
                qp.a_rows.push(r);
                qp.a_cols.push(soc_elastic[k]);
                qp.a_vals.push(-1.0);
            }
            row_of.push((r, i));
        }
        qp.push_cone(QpCone::Soc(l));
    }
    if let Some(price) = req.elastic_price {
        for &t in &elastic_vars {
            qp.q[t] = price;
            qp.p_rows.push(t);
            qp.p_cols.push(t);
            qp.p_vals.push(cx.settings.hessian_regularisation.max(1e-9));
        }
    }
    BuiltQp {
        qp,
        row_of,
        bound_rows,
        elastic_vars,
    }
}

/// Clarabel on `qp`; an interior-point run that hits its iteration cap (badly scaled elastic
/// QPs near large slopes) gets one more chance: 4× the iterations, more refinement. Returns
/// the solution and the interior-point iterations of both runs.
fn solve_with_retry(qp: Qp, settings: &SqpSettings, tol: f64) -> (QpSolution, u32) {
    let retry = qp.clone();
    let sol = qp.solve(
        settings.qp_max_iterations,
        tol,
        settings.qp_refinement_steps,
        settings.qp_linear_solver,
    );
    if sol.outcome == QpOutcome::Failed
        && (sol.status_text == "MaxIterations" || sol.status_text == "InsufficientProgress")
    {
        let first = sol.iterations;
        let sol = retry.solve(
            settings.qp_max_iterations * 4,
            tol.max(1e-8),
            settings.qp_refinement_steps.max(5),
            settings.qp_linear_solver,
        );
        let its = first + sol.iterations;
        return (sol, its);
    }
    let its = sol.iterations;
    (sol, its)
}

/// Checks every screened row and bound at the linearised point: a violated one joins the working
/// set, and with it every screened row the step brings within its margin (the next QP would
/// likely violate those: one round instead of two). Whether the QP must be solved again (a
/// row violated by more than [`SCREEN_RESOLVE_TOL`]).
fn screen<P: Nlp>(cx: &QpContext<P>, req: &QpRequest, ws: &mut WorkingSet, dx: &[f64]) -> bool {
    let (st, (lo, hi)) = (cx.st, cx.p.bounds());
    let mut near: Vec<usize> = Vec::new();
    let mut worst_added = 0.0f64;
    for i in 0..st.m {
        if st.row_cone[i] == Cone::Nonnegative && !ws.include[i] {
            let lin = cx.linearised(&req.ev.rows, i, dx);
            if lin < 0.0 {
                ws.include[i] = true;
                worst_added = worst_added.min(lin);
            } else if lin <= st.row_margin[i].unwrap_or(0.0) {
                near.push(i);
            }
        }
    }
    for j in 0..st.n {
        let xn = req.x[j] + dx[j];
        if !ws.bound_hi[j] && xn > hi[j] {
            ws.bound_hi[j] = true;
            worst_added = worst_added.min(hi[j] - xn);
        }
        if !ws.bound_lo[j] && xn < lo[j] {
            ws.bound_lo[j] = true;
            worst_added = worst_added.min(xn - lo[j]);
        }
    }
    if worst_added >= -SCREEN_RESOLVE_TOL {
        return false;
    }
    tracing::trace!(worst = worst_added, "screening: a screened row violated");
    for i in near {
        ws.include[i] = true;
    }
    true
}

/// Solves the QP of `req`, screening rows as described in the crate docs.
pub(crate) fn solve_qp<P: Nlp>(
    cx: &QpContext<P>,
    req: &QpRequest,
    ws: &mut WorkingSet,
) -> QpResult {
    let (st, settings) = (cx.st, cx.settings);
    let n = st.n;
    let mut total_iters = 0;
    for round in 0..=settings.max_screen_rounds {
        let built = build_qp(cx, req, ws);
        let (rows, vars) = (built.qp.rows(), built.qp.n);
        let _span = tracing::trace_span!(
            "qp",
            round,
            rows,
            vars,
            elastic = req.elastic_price.is_some()
        )
        .entered();
        let (sol, its) = solve_with_retry(built.qp, settings, req.tol);
        total_iters += its;
        tracing::trace!(
            iterations = sol.iterations,
            status = %sol.status_text,
            tol = req.tol,
            feasibility = req.feasibility_only,
            "qp solved"
        );
        match sol.outcome {
            QpOutcome::Solved => {}
            QpOutcome::Infeasible => return QpResult::Infeasible,
            QpOutcome::Unbounded => {
                return QpResult::Unbounded(format!("QP unbounded ({})", sol.status_text))
            }
            QpOutcome::Failed | QpOutcome::Inexact | QpOutcome::Dependent => {
                return QpResult::Failed(sol.status_text)
            }
        }
        let dx: Vec<f64> = sol.x[..n].to_vec();
        let added = screen(cx, req, ws, &dx);
        let mut z = vec![0.0; st.m];
        for &(r, i) in &built.row_of {
            z[i] = sol.z[r];
        }
        let mut zb = vec![0.0; n];
        for &(r, j, upper) in &built.bound_rows {
            zb[j] += if upper { sol.z[r] } else { -sol.z[r] };
        }
        let relaxation = built.elastic_vars.iter().map(|&t| sol.x[t].max(0.0)).sum();
        let step = QpStep {
            dx,
            z,
            zb,
            relaxation,
            rows,
            vars,
            iterations: total_iters,
            rounds: round,
            elastic: req.elastic_price.is_some(),
        };
        // past the time limit the step goes as it is (the line search judges it on every
        // row; the main loop then stops with the time-limit status)
        if added && round < settings.max_screen_rounds && !st.cut_at_deadline() {
            // before solving the larger QP again: its solution is likely this one's active set
            // and the rows this step violates, as equalities (a linear solve, checked against
            // every row; see predicted_step)
            if settings.active_set_steps
                && req.elastic_price.is_none()
                && !req.feasibility_only
                && req.trust.is_none()
            {
                let mut its = 0u64;
                if let Some(mut s) = predict_after_screening(cx, req, ws, &step, &mut its) {
                    total_iters += its as u32;
                    s.iterations = total_iters;
                    s.rounds = round + 1;
                    return QpResult::Step(s);
                }
                total_iters += its as u32;
            }
            continue;
        }
        return QpResult::Step(step);
    }
    QpResult::Failed("screening did not settle".into())
}

/// The step of the larger QP predicted from `step`: its active set and the rows it violates,
/// as equalities ([`predicted_step`]); the set's rows join the working set.
fn predict_after_screening<P: Nlp>(
    cx: &QpContext<P>,
    req: &QpRequest,
    ws: &mut WorkingSet,
    step: &QpStep,
    its: &mut u64,
) -> Option<QpStep> {
    let (st, (lo, hi)) = (cx.st, cx.p.bounds());
    let mut active = ActiveSet::of_step(cx, req.ev, req.x, step);
    for i in 0..st.m {
        if st.row_cone[i] == Cone::Nonnegative && !active.rows[i] {
            active.rows[i] = cx.linearised(&req.ev.rows, i, &step.dx) < 0.0;
        }
    }
    for j in 0..st.n {
        let xn = req.x[j] + step.dx[j];
        active.hi[j] |= xn > hi[j];
        active.lo[j] |= !active.hi[j] && xn < lo[j];
    }
    let s = predicted_step(cx, req.ev, req.x, &mut active, its)?;
    for i in 0..st.m {
        ws.include[i] |= active.rows[i];
    }
    Some(s)
}
