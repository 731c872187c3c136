//! The SQP iteration: Hessian model, screened QP, elastic fallback, merit line search.

use std::time::Instant;

use nalgebra::{DMatrix, SymmetricEigen};
use serde::Serialize;

use crate::qp::{EqualityOrdering, Qp, QpCone, QpOutcome};
use crate::{Cone, Evaluation, Nlp, SqpSettings, SqpSettingsError};

/// How a solve ended. Every variant is an outcome, not an error.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SqpStatus {
    /// KKT residuals within the tolerances.
    Converged,
    /// Feasible within `tol_primal`, but the objective stopped improving before the dual
    /// residual reached its tolerance (KNITRO's "near optimal", return code −100, which the
    /// authors' pipeline counts as a success), or a limit (iterations, time, the soft deadline
    /// `deadline_s`) reached after passing through feasible points. The point returned is the
    /// best feasible iterate.
    NearOptimal,
    /// The elastic problem is stationary with a positive violation: no feasible point nearby.
    LocallyInfeasible,
    IterationLimit,
    TimeLimit,
    /// The merit function could not be decreased along the QP step.
    LineSearchFailure,
    /// Clarabel failed on a QP (numerical error, or a QP unbounded even with regularisation).
    QpFailure,
}

impl SqpStatus {
    /// Whether the point returned is a usable plan: converged, or near optimal.
    pub fn is_success(self) -> bool {
        matches!(self, SqpStatus::Converged | SqpStatus::NearOptimal)
    }
    pub fn as_str(self) -> &'static str {
        match self {
            SqpStatus::Converged => "converged",
            SqpStatus::NearOptimal => "near_optimal",
            SqpStatus::LocallyInfeasible => "locally_infeasible",
            SqpStatus::IterationLimit => "iteration_limit",
            SqpStatus::TimeLimit => "time_limit",
            SqpStatus::LineSearchFailure => "line_search_failure",
            SqpStatus::QpFailure => "qp_failure",
        }
    }
}

/// KKT residuals (see the crate docs for their definitions).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct KktResiduals {
    pub primal: f64,
    pub dual: f64,
    pub complementarity: f64,
}

/// The most violated constraint row at the returned point.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct WorstRow {
    /// `family@tag[i]`, or `bound:variable`.
    pub label: String,
    pub violation: f64,
}

/// One line of the iteration history.
#[derive(Clone, Debug, Serialize)]
pub struct IterationLog {
    pub iteration: usize,
    pub objective: f64,
    pub kkt: KktResiduals,
    pub step: f64,
    pub step_norm: f64,
    pub qp_rows: usize,
    /// Variables of the step's QP: the n of the step, and in elastic mode its relaxations.
    pub qp_vars: usize,
    pub qp_iterations: u32,
    pub screen_rounds: usize,
    pub elastic: bool,
    /// The step's QP had the componentwise trust region ([`SqpSettings::trust_region`]).
    pub trust_region: bool,
    pub penalty: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct SqpResult {
    pub status: SqpStatus,
    pub x: Vec<f64>,
    /// Multipliers of the constraint rows (Lagrangian `f − zᵀh`).
    pub z: Vec<f64>,
    /// Multipliers of the bounds, `ν_u − ν_l` per variable.
    pub z_bounds: Vec<f64>,
    pub objective: f64,
    pub iterations: usize,
    pub qp_iterations: u64,
    pub kkt: KktResiduals,
    pub worst_row: Option<WorstRow>,
    /// QP size of the last iteration: variables and rows.
    pub qp_vars: usize,
    pub qp_rows: usize,
    pub solve_time_s: f64,
    /// Clarabel's account of a failed QP (with `QpFailure`).
    pub qp_message: Option<String>,
    /// This call's iterations (numbered from the solve's first, across [`resume`]s).
    pub log: Vec<IterationLog>,
    /// With `IterationLimit` or `TimeLimit` (also when returned as `NearOptimal` after one):
    /// where the solve stopped, for [`resume`].
    #[serde(skip)]
    pub state: Option<Box<SqpState>>,
}

/// A solve stopped at a limit, between two iterations, with everything its next iteration
/// depends on (iterate, multipliers, penalty, proximal term, trust region, working and active
/// sets, merit history, best feasible point, the equality QPs' ordering): [`resume`] goes on
/// from it as the solve would have without the limit. `iterations` and the other counts go on
/// from where it stopped.
#[derive(Clone, Debug)]
pub struct SqpState {
    x: Vec<f64>,
    z: Vec<f64>,
    zb: Vec<f64>,
    penalty: f64,
    prox: f64,
    trust: Option<Vec<f64>>,
    full_steps_in_trust: usize,
    slow_full_steps: usize,
    elastic_run: usize,
    elastic_thetas: Vec<f64>,
    polish_attempts: usize,
    last_active: Option<ActiveSet>,
    history: Vec<(f64, f64)>,
    iterations: usize,
    qp_iterations: u64,
    have_multipliers: bool,
    ws: WorkingSet,
    best: Option<BestPoint>,
    best_history: Vec<f64>,
    dual_history: Vec<f64>,
    ordering: EqualityOrdering,
}

impl SqpState {
    /// The iterate where the solve stopped.
    pub fn x(&self) -> &[f64] {
        &self.x
    }
    /// SQP iterations made so far.
    pub fn iterations(&self) -> usize {
        self.iterations
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SqpError {
    #[error(transparent)]
    Settings(#[from] SqpSettingsError),
    #[error("problem is inconsistent: {0}")]
    Problem(String),
}

/// A feasible iterate kept for a near-optimal return.
#[derive(Clone, Debug)]
struct BestPoint {
    objective: f64,
    x: Vec<f64>,
    z: Vec<f64>,
    zb: Vec<f64>,
    kkt: KktResiduals,
}

struct Structure {
    n: usize,
    m: usize,
    /// per row: its cone kind, screen margin, block index
    row_cone: Vec<Cone>,
    row_margin: Vec<Option<f64>>,
    row_block: Vec<usize>,
    /// per SOC block: (start, len)
    soc_blocks: Vec<(usize, usize)>,
    /// the elimination order of the last equality QP (`equality_qp`), for the next one
    ordering: std::cell::RefCell<EqualityOrdering>,
    /// the solve's wall-clock limit: inner loops (screening rounds, active-set step rounds)
    /// stop at it, so that one iteration cannot run far past `time_limit_s`
    deadline: Option<Instant>,
    /// set when an inner loop stopped at the deadline: the iteration was cut short
    cut: std::cell::Cell<bool>,
}

impl Structure {
    fn past_deadline(&self) -> bool {
        self.deadline.is_some_and(|d| Instant::now() > d)
    }
    /// [`Structure::past_deadline`] for an inner loop, which then cuts its iteration short.
    fn cut_at_deadline(&self) -> bool {
        let past = self.past_deadline();
        if past {
            self.cut.set(true);
        }
        past
    }
}

fn structure<P: Nlp>(p: &P) -> Result<Structure, SqpError> {
    let n = p.num_vars();
    let m = p.num_rows();
    let mut row_cone = Vec::with_capacity(m);
    let mut row_margin = Vec::with_capacity(m);
    let mut row_block = Vec::with_capacity(m);
    let mut soc_blocks = Vec::new();
    let mut next = 0;
    for (bi, b) in p.blocks().iter().enumerate() {
        if b.start != next {
            return Err(SqpError::Problem(format!(
                "block {}@{} starts at row {} but the previous block ends at {}",
                b.name, b.tag, b.start, next
            )));
        }
        if b.cone == Cone::SecondOrder {
            if b.len < 2 {
                return Err(SqpError::Problem(format!(
                    "second-order cone block {}@{} has dimension {}",
                    b.name, b.tag, b.len
                )));
            }
            soc_blocks.push((b.start, b.len));
        }
        for _ in 0..b.len {
            row_cone.push(b.cone);
            row_margin.push(if b.cone == Cone::Nonnegative {
                b.screen_margin
            } else {
                None
            });
            row_block.push(bi);
        }
        next += b.len;
    }
    if next != m {
        return Err(SqpError::Problem(format!(
            "blocks cover {next} rows, problem has {m}"
        )));
    }
    let (lo, hi) = p.bounds();
    if lo.len() != n || hi.len() != n {
        return Err(SqpError::Problem("bounds have the wrong length".into()));
    }
    for j in 0..n {
        if lo[j].is_nan() || hi[j].is_nan() || lo[j] > hi[j] {
            return Err(SqpError::Problem(format!(
                "bounds of {} are inconsistent: [{}, {}]",
                p.variable_label(j),
                lo[j],
                hi[j]
            )));
        }
    }
    for &(r, c) in p.jacobian_structure() {
        if r >= m || c >= n {
            return Err(SqpError::Problem(format!(
                "Jacobian entry ({r}, {c}) out of range"
            )));
        }
    }
    for e in p.hessian_elements() {
        if e.vars.iter().any(|&v| v >= n) {
            return Err(SqpError::Problem(
                "Hessian element variable out of range".into(),
            ));
        }
        if let Some(mp) = &e.map {
            if mp.ncols() != e.vars.len() {
                return Err(SqpError::Problem(
                    "Hessian element map has the wrong width".into(),
                ));
            }
        }
    }
    Ok(Structure {
        n,
        m,
        row_cone,
        row_margin,
        row_block,
        soc_blocks,
        ordering: Default::default(),
        deadline: None,
        cut: std::cell::Cell::new(false),
    })
}

/// Row label `family@tag[i]`.
fn row_label<P: Nlp>(p: &P, st: &Structure, row: usize) -> String {
    let b = &p.blocks()[st.row_block[row]];
    if b.len == 1 {
        format!("{}@{}", b.name, b.tag)
    } else {
        format!("{}@{}[{}]", b.name, b.tag, row - b.start)
    }
}

/// Violation of each row (≥ 0), the SOC blocks' violation stored in their first row.
fn violations(st: &Structure, h: &[f64], out: &mut Vec<f64>) {
    out.clear();
    out.resize(st.m, 0.0);
    for i in 0..st.m {
        out[i] = match st.row_cone[i] {
            Cone::Zero => h[i].abs(),
            Cone::Nonnegative => (-h[i]).max(0.0),
            Cone::SecondOrder => 0.0,
        };
    }
    for &(s, l) in &st.soc_blocks {
        let tail: f64 = h[s + 1..s + l].iter().map(|v| v * v).sum::<f64>().sqrt();
        out[s] = (tail - h[s]).max(0.0);
    }
}

fn bound_violation(lo: &[f64], hi: &[f64], x: &[f64]) -> (f64, f64, usize) {
    let (mut sum, mut worst, mut arg) = (0.0, 0.0, usize::MAX);
    for j in 0..x.len() {
        let v = (lo[j] - x[j]).max(x[j] - hi[j]).max(0.0);
        sum += v;
        if v > worst {
            worst = v;
            arg = j;
        }
    }
    (sum, worst, arg)
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, b| a.max(b.abs()))
}

struct Kkt {
    res: KktResiduals,
    theta1: f64,
}

#[allow(clippy::too_many_arguments)]
fn kkt<P: Nlp>(
    p: &P,
    st: &Structure,
    ev: &Evaluation,
    x: &[f64],
    z: &[f64],
    zb: &[f64],
    viol: &mut Vec<f64>,
    scratch: &mut Vec<f64>,
) -> Kkt {
    let (lo, hi) = p.bounds();
    violations(st, &ev.rows, viol);
    let (bsum, bworst, _) = bound_violation(lo, hi, x);
    let theta1 = viol.iter().sum::<f64>() + bsum;
    let primal = inf_norm(viol).max(bworst);
    // stationarity ∇f − Jᵀz + zb
    scratch.clear();
    scratch.extend_from_slice(&ev.gradient);
    for (k, &(r, c)) in p.jacobian_structure().iter().enumerate() {
        scratch[c] -= ev.jacobian[k] * z[r];
    }
    for j in 0..st.n {
        scratch[j] += zb[j];
    }
    let scale = inf_norm(&ev.gradient).max(1.0);
    let dual = inf_norm(scratch) / scale;
    if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
        let (j, v) =
            scratch.iter().enumerate().fold(
                (0, 0.0),
                |a, (j, v)| if v.abs() > a.1 { (j, v.abs()) } else { a },
            );
        eprintln!(
            "  dual residual {v:.3e} at {} (scale {scale:.3e})",
            p.variable_label(j)
        );
    }
    let mut comp: f64 = 0.0;
    for i in 0..st.m {
        if st.row_cone[i] == Cone::Nonnegative {
            comp = comp.max((z[i] * ev.rows[i]).abs());
        }
    }
    for &(s, l) in &st.soc_blocks {
        let d: f64 = (0..l).map(|k| z[s + k] * ev.rows[s + k]).sum();
        comp = comp.max(d.abs());
    }
    for j in 0..st.n {
        if zb[j] > 0.0 && hi[j].is_finite() {
            comp = comp.max(zb[j] * (hi[j] - x[j]));
        } else if zb[j] < 0.0 && lo[j].is_finite() {
            comp = comp.max(-zb[j] * (x[j] - lo[j]));
        }
    }
    Kkt {
        res: KktResiduals {
            primal,
            dual,
            complementarity: comp / scale,
        },
        theta1,
    }
}

/// Convex Hessian model as upper-triangular triplets.
struct HessianModel {
    blocks: Vec<DMatrix<f64>>,
    /// per variable, its weight in the proximal term ([`Nlp::proximal_weight`])
    prox_weights: Vec<f64>,
    rows: Vec<usize>,
    cols: Vec<usize>,
    vals: Vec<f64>,
}

impl HessianModel {
    fn new<P: Nlp>(p: &P) -> Self {
        let blocks = p
            .hessian_elements()
            .iter()
            .map(|e| DMatrix::zeros(e.local_dim(), e.local_dim()))
            .collect();
        HessianModel {
            blocks,
            prox_weights: (0..p.num_vars())
                .map(|j| {
                    let w = p.proximal_weight(j);
                    if w.is_finite() && w > 0.0 {
                        w
                    } else {
                        1.0
                    }
                })
                .collect(),
            rows: Vec::new(),
            cols: Vec::new(),
            vals: Vec::new(),
        }
    }

    fn assemble<P: Nlp>(&mut self, p: &P, x: &[f64], z: &[f64], reg: f64, n: usize) {
        for b in self.blocks.iter_mut() {
            b.fill(0.0);
        }
        p.hessian_blocks(x, z, &mut self.blocks);
        self.rows.clear();
        self.cols.clear();
        self.vals.clear();
        for (e, b) in p.hessian_elements().iter().zip(self.blocks.iter()) {
            let bc = if e.psd {
                b.clone()
            } else if let Some(sc) = &e.clip_scale {
                let sd = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(sc));
                let si = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                    sc.len(),
                    sc.iter().map(|v| 1.0 / v),
                ));
                &si * clip_psd(&(&sd * b * &sd)) * &si
            } else {
                clip_psd(b)
            };
            let h = match &e.map {
                Some(m) => m.transpose() * &bc * m,
                None => bc,
            };
            let v = &e.vars;
            for i in 0..v.len() {
                for j in i..v.len() {
                    let val = h[(i, j)];
                    if val != 0.0 {
                        self.rows.push(v[i].min(v[j]));
                        self.cols.push(v[i].max(v[j]));
                        self.vals.push(val);
                    }
                }
            }
        }
        for j in 0..n {
            self.rows.push(j);
            self.cols.push(j);
            self.vals.push(reg * self.prox_weights[j]);
        }
    }
}

/// The Jacobian values of `ev` regrouped by row, as (column, value) pairs.
fn jacobian_by_rows<P: Nlp>(p: &P, ev: &Evaluation, rows: &mut [Vec<(usize, f64)>]) {
    for r in rows.iter_mut() {
        r.clear();
    }
    for (kk, &(r, c)) in p.jacobian_structure().iter().enumerate() {
        rows[r].push((c, ev.jacobian[kk]));
    }
}

/// The positive part of a symmetric matrix (negative eigenvalues set to zero).
pub(crate) fn clip_psd(b: &DMatrix<f64>) -> DMatrix<f64> {
    let sym = (b + b.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym.clone());
    if eig.eigenvalues.iter().all(|&l| l >= 0.0) {
        return sym;
    }
    let mut out = DMatrix::zeros(b.nrows(), b.ncols());
    for (k, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 0.0 {
            let v = eig.eigenvectors.column(k);
            out += (v * v.transpose()) * l;
        }
    }
    out
}

/// Largest violation of a screened row (or bound) by a QP step that is accepted without solving
/// the QP again with the row in it; the row joins the working set for the next iteration.
const SCREEN_RESOLVE_TOL: f64 = 1e-4;

/// Which rows go into the QP.
#[derive(Clone, Debug)]
struct WorkingSet {
    include: Vec<bool>,
    bound_lo: Vec<bool>,
    bound_hi: Vec<bool>,
}

struct QpStep {
    dx: Vec<f64>,
    z: Vec<f64>,
    zb: Vec<f64>,
    /// ℓ1 relaxation used by the elastic QP (0 for a normal QP).
    relaxation: f64,
    rows: usize,
    vars: usize,
    iterations: u32,
    rounds: usize,
    elastic: bool,
}

enum QpResult {
    Step(QpStep),
    Infeasible,
    /// The QP's objective is unbounded below on its rows: a Hessian model or problem defect,
    /// which no relaxation mends.
    Unbounded(String),
    Failed(String),
}

#[allow(clippy::too_many_arguments)]
fn solve_qp<P: Nlp>(
    p: &P,
    st: &Structure,
    ev: &Evaluation,
    x: &[f64],
    hm: &HessianModel,
    ws: &mut WorkingSet,
    settings: &SqpSettings,
    elastic_price: Option<f64>,
    jac_rows: &[Vec<(usize, f64)>],
    qp_tol: f64,
    feasibility_only: bool,
    trust: Option<&[f64]>,
) -> QpResult {
    let (lo, hi) = p.bounds();
    let n = st.n;
    let mut total_iters = 0;
    // the elastic QP relaxes the rows x violates (or every row): with d = 0 and each
    // relaxation at its row's violation it is feasible either way
    let relax_all = !settings.elastic_violated_rows_only;
    for round in 0..=settings.max_screen_rounds {
        // variables: Δ (n), then elastic relaxations
        let mut qp = Qp::new(n);
        qp.p_rows.extend_from_slice(&hm.rows);
        qp.p_cols.extend_from_slice(&hm.cols);
        qp.p_vals.extend_from_slice(&hm.vals);
        if feasibility_only {
            qp.q.fill(0.0); // the smallest step (in the model's metric) back onto the rows
        } else {
            qp.q.copy_from_slice(&ev.gradient);
        }
        let mut row_of: Vec<(usize, usize)> = Vec::new(); // (qp row, nlp row)
        let mut elastic_vars: Vec<usize> = Vec::new();
        let mut extra = n;
        let new_var = |qp: &mut Qp, extra: &mut usize| {
            let j = *extra;
            *extra += 1;
            qp.q.push(0.0);
            qp.n += 1;
            j
        };
        // equality rows
        let mut zero_rows = 0;
        for i in 0..st.m {
            if st.row_cone[i] != Cone::Zero {
                continue;
            }
            let entries: Vec<(usize, f64)> = jac_rows[i].iter().map(|&(c, v)| (c, -v)).collect();
            let r = qp.push_row(entries, ev.rows[i]);
            if elastic_price.is_some() && (relax_all || ev.rows[i] != 0.0) {
                let tp = new_var(&mut qp, &mut extra);
                let tm = new_var(&mut qp, &mut extra);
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
        for i in 0..st.m {
            if st.row_cone[i] != Cone::Nonnegative || !ws.include[i] {
                continue;
            }
            let entries: Vec<(usize, f64)> = jac_rows[i].iter().map(|&(c, v)| (c, -v)).collect();
            let r = qp.push_row(entries, ev.rows[i]);
            if elastic_price.is_some() && (relax_all || ev.rows[i] < 0.0) {
                let t = new_var(&mut qp, &mut extra);
                qp.a_rows.push(r);
                qp.a_cols.push(t);
                qp.a_vals.push(-1.0);
                elastic_vars.push(t);
            }
            row_of.push((r, i));
            nn_rows += 1;
        }
        // bound rows
        let mut bound_rows: Vec<(usize, usize, bool)> = Vec::new(); // (qp row, var, upper)
        for j in 0..n {
            if ws.bound_hi[j] {
                let r = qp.push_row([(j, 1.0)], hi[j] - x[j]);
                bound_rows.push((r, j, true));
                nn_rows += 1;
            }
            if ws.bound_lo[j] {
                let r = qp.push_row([(j, -1.0)], x[j] - lo[j]);
                bound_rows.push((r, j, false));
                nn_rows += 1;
            }
        }
        // elastic variables are nonnegative (SOC relaxations are added below, before this
        // loop runs, so collect those first)
        let mut soc_specs: Vec<(usize, usize)> = Vec::new();
        for &(s, l) in &st.soc_blocks {
            soc_specs.push((s, l));
        }
        let mut soc_elastic = Vec::new();
        if elastic_price.is_some() {
            for _ in &soc_specs {
                let t = new_var(&mut qp, &mut extra);
                soc_elastic.push(t);
                elastic_vars.push(t);
            }
        }
        // componentwise trust region |Δ_j| ≤ r_j (its multipliers belong to no NLP row)
        if let Some(r) = trust {
            for j in 0..n {
                if r[j].is_finite() {
                    qp.push_row([(j, 1.0)], r[j]);
                    qp.push_row([(j, -1.0)], r[j]);
                    nn_rows += 2;
                }
            }
        }
        for &t in &elastic_vars {
            qp.push_row([(t, -1.0)], 0.0);
            nn_rows += 1;
        }
        qp.push_cone(QpCone::Nonneg(nn_rows));
        // second-order cone blocks
        for (k, &(s, l)) in soc_specs.iter().enumerate() {
            for i in s..s + l {
                let entries: Vec<(usize, f64)> =
                    jac_rows[i].iter().map(|&(c, v)| (c, -v)).collect();
                let r = qp.push_row(entries, ev.rows[i]);
                if i == s && elastic_price.is_some() {
                    qp.a_rows.push(r);
                    qp.a_cols.push(soc_elastic[k]);
                    qp.a_vals.push(-1.0);
                }
                row_of.push((r, i));
            }
            qp.push_cone(QpCone::Soc(l));
        }
        if let Some(price) = elastic_price {
            for &t in &elastic_vars {
                qp.q[t] = price;
                qp.p_rows.push(t);
                qp.p_cols.push(t);
                qp.p_vals.push(settings.hessian_regularisation.max(1e-9));
            }
        }
        let rows = qp.rows();
        let vars = qp.n;
        if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
            let mut counts: std::collections::BTreeMap<String, usize> = Default::default();
            for &(_, i) in &row_of {
                *counts
                    .entry(p.blocks()[st.row_block[i]].name.clone())
                    .or_default() += 1;
            }
            counts.insert("bounds".into(), bound_rows.len());
            eprintln!("  qp rows: {counts:?}");
        }
        // an interior-point run that hits its iteration cap (badly scaled elastic QPs near
        // large slopes) gets one more chance: 4× the iterations, more refinement
        let retry = qp.clone();
        let mut sol = qp.solve(
            settings.qp_max_iterations,
            qp_tol,
            settings.qp_refinement_steps,
            settings.qp_linear_solver,
        );
        if sol.outcome == QpOutcome::Failed
            && (sol.status_text == "MaxIterations" || sol.status_text == "InsufficientProgress")
        {
            total_iters += sol.iterations;
            sol = retry.solve(
                settings.qp_max_iterations * 4,
                qp_tol.max(1e-8),
                settings.qp_refinement_steps.max(5),
                settings.qp_linear_solver,
            );
        }
        total_iters += sol.iterations;
        if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
            eprintln!(
                "  qp: {} interior-point iterations, {} ({} vars, {} rows, tol {:.0e}{})",
                sol.iterations,
                sol.status_text,
                vars,
                rows,
                qp_tol,
                if feasibility_only {
                    ", feasibility"
                } else {
                    ""
                }
            );
        }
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
        // check every screened row and bound at the linearised point: a violated one goes in,
        // and with it every screened row the step brings within its margin (the next QP would
        // likely violate those: one round instead of two)
        let mut added = false;
        let mut near: Vec<usize> = Vec::new();
        let mut worst_added = 0.0f64;
        for i in 0..st.m {
            if st.row_cone[i] == Cone::Nonnegative && !ws.include[i] {
                let lin = ev.rows[i] + jac_rows[i].iter().map(|&(c, v)| v * dx[c]).sum::<f64>();
                if lin < 0.0 {
                    ws.include[i] = true;
                    added = true;
                    worst_added = worst_added.min(lin);
                } else if lin <= st.row_margin[i].unwrap_or(0.0) {
                    near.push(i);
                }
            }
        }
        for j in 0..n {
            let xn = x[j] + dx[j];
            if !ws.bound_hi[j] && xn > hi[j] {
                ws.bound_hi[j] = true;
                added = true;
                worst_added = worst_added.min(hi[j] - xn);
            }
            if !ws.bound_lo[j] && xn < lo[j] {
                ws.bound_lo[j] = true;
                added = true;
                worst_added = worst_added.min(xn - lo[j]);
            }
        }
        if worst_added >= -SCREEN_RESOLVE_TOL {
            added = false;
        }
        if added && std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
            eprintln!("  screening: worst violated screened row {worst_added:.2e}");
        }
        if added {
            for i in near {
                ws.include[i] = true;
            }
        }
        let mut z = vec![0.0; st.m];
        for &(r, i) in &row_of {
            z[i] = sol.z[r];
        }
        let mut zb = vec![0.0; n];
        for &(r, j, upper) in &bound_rows {
            if upper {
                zb[j] += sol.z[r];
            } else {
                zb[j] -= sol.z[r];
            }
        }
        let relaxation = elastic_vars.iter().map(|&t| sol.x[t].max(0.0)).sum();
        let step = QpStep {
            dx,
            z,
            zb,
            relaxation,
            rows,
            vars,
            iterations: total_iters,
            rounds: round,
            elastic: elastic_price.is_some(),
        };
        // past the time limit the step goes as it is (the line search judges it on every
        // row; the main loop then stops with the time-limit status)
        if added && round < settings.max_screen_rounds && !st.cut_at_deadline() {
            // before solving the larger QP again: its solution is likely this one's active set
            // and the rows this step violates, as equalities (a linear solve, checked against
            // every row; see predicted_step)
            if settings.active_set_steps
                && elastic_price.is_none()
                && !feasibility_only
                && trust.is_none()
            {
                let mut active = ActiveSet::of_step(p, st, ev, x, jac_rows, &step);
                for i in 0..st.m {
                    if st.row_cone[i] == Cone::Nonnegative && !active.rows[i] {
                        let lin = ev.rows[i]
                            + jac_rows[i]
                                .iter()
                                .map(|&(c, v)| v * step.dx[c])
                                .sum::<f64>();
                        active.rows[i] = lin < 0.0;
                    }
                }
                for j in 0..n {
                    let xn = x[j] + step.dx[j];
                    active.hi[j] |= xn > hi[j];
                    active.lo[j] |= !active.hi[j] && xn < lo[j];
                }
                let mut its = 0u64;
                let predicted =
                    predicted_step(p, st, ev, x, hm, &mut active, jac_rows, settings, &mut its);
                total_iters += its as u32;
                if let Some(mut s) = predicted {
                    for i in 0..st.m {
                        ws.include[i] |= active.rows[i];
                    }
                    s.iterations = total_iters;
                    s.rounds = round + 1;
                    return QpResult::Step(s);
                }
            }
            continue;
        }
        return QpResult::Step(step);
    }
    QpResult::Failed("screening did not settle".into())
}

/// The constraints a QP step held active: inequality rows and bounds whose multiplier exceeds
/// their linearised slack at the step (an interior-point solution's own classification).
#[derive(Clone, Debug)]
struct ActiveSet {
    rows: Vec<bool>,
    lo: Vec<bool>,
    hi: Vec<bool>,
}

impl ActiveSet {
    fn of_step<P: Nlp>(
        p: &P,
        st: &Structure,
        ev: &Evaluation,
        x: &[f64],
        jac_rows: &[Vec<(usize, f64)>],
        step: &QpStep,
    ) -> Self {
        let (lo, hi) = p.bounds();
        let n = st.n;
        let rows = (0..st.m)
            .map(|i| {
                st.row_cone[i] == Cone::Nonnegative && {
                    let lin = ev.rows[i]
                        + jac_rows[i]
                            .iter()
                            .map(|&(c, v)| v * step.dx[c])
                            .sum::<f64>();
                    step.z[i] > lin.max(0.0)
                }
            })
            .collect();
        let xn = |j: usize| x[j] + step.dx[j];
        let hi_active = (0..n)
            .map(|j| hi[j].is_finite() && step.zb[j] > (hi[j] - xn(j)).max(0.0))
            .collect();
        let lo_active = (0..n)
            .map(|j| lo[j].is_finite() && -step.zb[j] > (xn(j) - lo[j]).max(0.0))
            .collect();
        ActiveSet {
            rows,
            lo: lo_active,
            hi: hi_active,
        }
    }

    /// Adds the inequality rows with a positive violation; whether any was added.
    fn add_violated(&mut self, st: &Structure, viol: &[f64]) -> bool {
        let mut added = false;
        for i in 0..st.m {
            if st.row_cone[i] == Cone::Nonnegative && !self.rows[i] && viol[i] > 0.0 {
                self.rows[i] = true;
                added = true;
            }
        }
        added
    }
}

/// The smallest step (in the Hessian model's metric) from `x`, where the rows take the values
/// `rows`, onto the linearised equality rows and the active inequality rows and bounds, all as
/// equalities: `min ½ dᵀHd` s.t. `rows_i + J_i d = 0` (J from the last linearisation). With no
/// inequality in it, Clarabel solves it with one factorisation instead of an interior-point run.
/// Used for the second-order correction (from the trial point) and the feasibility polish
/// (from the current point); the caller checks every row of the result (merit or KKT test)
/// and falls back to the full QP. `None` when the problem has second-order-cone rows (not
/// handled here) or Clarabel does not solve it.
#[allow(clippy::too_many_arguments)]
fn solve_active_qp<P: Nlp>(
    p: &P,
    st: &Structure,
    rows_at_x: &[f64],
    x: &[f64],
    hm: &HessianModel,
    active: &ActiveSet,
    jac_rows: &[Vec<(usize, f64)>],
) -> Option<(Vec<f64>, u32)> {
    equality_qp(p, st, rows_at_x, x, hm, active, jac_rows, None).map(|s| (s.dx, s.iterations))
}

/// The solution of an equality-constrained QP over an active set, with the multipliers of its
/// rows (indexed by NLP row; 0 off the active set) and bounds (as in [`QpStep::zb`]).
struct EqualityQpSolution {
    dx: Vec<f64>,
    z: Vec<f64>,
    zb: Vec<f64>,
    rows: usize,
    iterations: u32,
    /// Stationarity met (not [`QpOutcome::Inexact`]): only such a solution is a QP step.
    exact: bool,
}

/// `min ½ dᵀHd + gᵀd` (g = `gradient`, or 0) s.t. `rows_i + J_i d = 0` on the equality rows
/// and the active rows, and the active bounds held where they are. The multipliers follow the
/// sign convention of [`solve_qp`]'s: a row's or an upper bound's multiplier is ≥ 0 at a
/// solution of the inequality QP, a lower bound's ≤ 0 (in `zb`).
#[allow(clippy::too_many_arguments)]
fn equality_qp<P: Nlp>(
    p: &P,
    st: &Structure,
    rows_at_x: &[f64],
    x: &[f64],
    hm: &HessianModel,
    active: &ActiveSet,
    jac_rows: &[Vec<(usize, f64)>],
    gradient: Option<&[f64]>,
) -> Option<EqualityQpSolution> {
    if !st.soc_blocks.is_empty() {
        return None;
    }
    let (lo, hi) = p.bounds();
    let n = st.n;
    let set_rows = (0..st.m)
        .filter(|&i| st.row_cone[i] == Cone::Zero || active.rows[i])
        .count()
        + (0..n).filter(|&j| active.hi[j] || active.lo[j]).count();
    if set_rows > n {
        // more equalities than unknowns are dependent or inconsistent (no LICQ): not a set the
        // LDLᵀ can solve, and typically one read off a step that went far off (a stalled
        // interior point's)
        return None;
    }
    let mut qp = Qp::new(n);
    qp.p_rows.extend_from_slice(&hm.rows);
    qp.p_cols.extend_from_slice(&hm.cols);
    qp.p_vals.extend_from_slice(&hm.vals);
    if let Some(g) = gradient {
        qp.q.copy_from_slice(g);
    }
    let mut row_of: Vec<(usize, usize)> = Vec::new(); // (qp row, nlp row)
    for i in 0..st.m {
        if st.row_cone[i] == Cone::Zero || active.rows[i] {
            let entries: Vec<(usize, f64)> = jac_rows[i].iter().map(|&(c, v)| (c, -v)).collect();
            let r = qp.push_row(entries, rows_at_x[i]);
            row_of.push((r, i));
        }
    }
    let mut bound_of: Vec<(usize, usize)> = Vec::new(); // (qp row, variable)
    for j in 0..n {
        // an active bound is kept where it is (d_j = bound − x_j)
        if active.hi[j] {
            bound_of.push((qp.push_row([(j, 1.0)], hi[j] - x[j]), j));
        } else if active.lo[j] {
            bound_of.push((qp.push_row([(j, 1.0)], lo[j] - x[j]), j));
        }
    }
    let rows = row_of.len() + bound_of.len();
    qp.push_cone(QpCone::Zero(rows));
    // node labels for the ordering cache: variable j is j, NLP row i is n + i, bound j n + m + j
    let labels: Vec<usize> = (0..n)
        .chain(row_of.iter().map(|&(_, i)| n + i))
        .chain(bound_of.iter().map(|&(_, j)| n + st.m + j))
        .collect();
    let sol = qp.solve_equality(Some((&labels, &mut st.ordering.borrow_mut())));
    if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
        eprintln!(
            "  qp: {} interior-point iterations, {:?}: {} ({} vars, {} equality rows, active-set {})",
            sol.iterations,
            sol.outcome,
            sol.status_text,
            n,
            rows,
            if gradient.is_some() {
                "step"
            } else {
                "projection"
            }
        );
    }
    // an inexact solution only where the caller can use it as a guess (a predicted step's
    // intermediate rounds); a projection must be stationary, but takes a dependent set's
    // compromise (its caller checks every row of the corrected point against the merit or the
    // tolerances)
    let exact = sol.outcome == QpOutcome::Solved;
    let usable = match sol.outcome {
        QpOutcome::Solved => true,
        QpOutcome::Inexact => gradient.is_some(),
        QpOutcome::Dependent => gradient.is_none(),
        _ => false,
    };
    if !usable {
        return None;
    }
    let mut z = vec![0.0; st.m];
    for &(r, i) in &row_of {
        z[i] = sol.z[r];
    }
    let mut zb = vec![0.0; n];
    for &(r, j) in &bound_of {
        zb[j] = sol.z[r];
    }
    Some(EqualityQpSolution {
        dx: sol.x[..n].to_vec(),
        z,
        zb,
        rows,
        iterations: sol.iterations,
        exact,
    })
}

/// The QP step solved on a predicted active set (the last step's): the equality QP over it,
/// accepted as the QP's solution only if it is one, i.e. every inequality row and bound off
/// the set holds at the step (to `tol`) and every multiplier on it has the sign of an
/// inequality's (to `tol` relative to the largest); a convex QP's KKT conditions are then met.
/// A few rounds add the violated rows and drop the wrong-signed ones; `None` sends the
/// iteration to the interior-point QP. The set is updated to the one of the accepted step.
#[allow(clippy::too_many_arguments)]
fn predicted_step<P: Nlp>(
    p: &P,
    st: &Structure,
    ev: &Evaluation,
    x: &[f64],
    hm: &HessianModel,
    active: &mut ActiveSet,
    jac_rows: &[Vec<(usize, f64)>],
    settings: &SqpSettings,
    qp_iterations: &mut u64,
) -> Option<QpStep> {
    let (lo, hi) = p.bounds();
    let n = st.n;
    let tol = ACTIVE_SET_STEP_TOL.min(10.0 * settings.qp_tol);
    for round in 0..ACTIVE_SET_STEP_ROUNDS {
        if st.cut_at_deadline() {
            return None;
        }
        let sol = equality_qp(p, st, &ev.rows, x, hm, active, jac_rows, Some(&ev.gradient))?;
        *qp_iterations += u64::from(sol.iterations);
        let zmax = inf_norm(&sol.z).max(inf_norm(&sol.zb)).max(1.0);
        let mut changed = false;
        let (mut added_rows, mut dropped_rows) = (0usize, 0usize);
        let mut worst_lin = 0.0f64;
        for i in 0..st.m {
            if st.row_cone[i] != Cone::Nonnegative {
                continue;
            }
            if active.rows[i] {
                if sol.z[i] < -tol * zmax {
                    active.rows[i] = false;
                    changed = true;
                    dropped_rows += 1;
                }
            } else {
                let lin = ev.rows[i] + jac_rows[i].iter().map(|&(c, v)| v * sol.dx[c]).sum::<f64>();
                if lin < -tol {
                    active.rows[i] = true;
                    changed = true;
                    added_rows += 1;
                    worst_lin = worst_lin.min(lin);
                }
            }
        }
        let mut bounds_changed = 0usize;
        for j in 0..n {
            let xn = x[j] + sol.dx[j];
            if active.hi[j] {
                if sol.zb[j] < -tol * zmax {
                    active.hi[j] = false;
                    changed = true;
                    bounds_changed += 1;
                }
            } else if active.lo[j] {
                if sol.zb[j] > tol * zmax {
                    active.lo[j] = false;
                    changed = true;
                    bounds_changed += 1;
                }
            } else if xn > hi[j] + tol {
                active.hi[j] = true;
                changed = true;
                bounds_changed += 1;
            } else if xn < lo[j] - tol {
                active.lo[j] = true;
                changed = true;
                bounds_changed += 1;
            }
        }
        if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
            eprintln!(
                "  active-set step round {round}: {added_rows} rows added (worst {worst_lin:.1e}), {dropped_rows} dropped, {bounds_changed} bounds changed"
            );
        }
        if added_rows + dropped_rows + bounds_changed > ACTIVE_SET_STEP_MAX_CHANGES {
            // far from the QP's set (typically the corner forces, which the objective leaves
            // almost free, redistributed across the friction pyramids): the interior point
            return None;
        }
        if !changed {
            if !sol.exact {
                // a set no row of which the step violates, but with a flat free direction:
                // not the QP's solution
                return None;
            }
            return Some(QpStep {
                dx: sol.dx,
                z: sol.z,
                zb: sol.zb,
                relaxation: 0.0,
                rows: sol.rows,
                vars: n,
                iterations: 0, // counted above, round by round
                rounds: round,
                elastic: false,
            });
        }
    }
    None
}

/// Consecutive elastic iterations over which a stalled violation means local infeasibility.
const ELASTIC_STALL_WINDOW: usize = 8;

/// Whether the elastic mode has stalled: the price of relaxation at its cap (more than 10
/// consecutive elastic iterations) and the ℓ1 violation, above the tolerance, decreased by less
/// than 1 % over the last [`ELASTIC_STALL_WINDOW`] of them. Such a solve sits at a stationary
/// point of the violation (the CS2 cycles that used to end in a line-search failure or the time
/// limit after tens of identical elastic iterations, docs/solver.md).
fn elastic_stalled(thetas: &[f64], elastic_run: usize, tol_primal: f64) -> bool {
    let h = thetas.len();
    if elastic_run <= 10 || h <= ELASTIC_STALL_WINDOW {
        return false;
    }
    let then = thetas[h - 1 - ELASTIC_STALL_WINDOW];
    let now = thetas[h - ELASTIC_STALL_WINDOW..]
        .iter()
        .fold(f64::INFINITY, |a, &v| a.min(v));
    now > tol_primal && now >= 0.99 * then
}

/// Largest row violation below which an active-set correction need only not increase the
/// violation (above it, it must cut it tenfold; see the line search).
const ACTIVE_SET_NEAR_FEASIBLE: f64 = 1e-3;

/// Projections onto a growing active set tried per correction or polish, and equality QPs
/// tried per predicted step.
const ACTIVE_SET_ROUNDS: usize = 3;

/// Equality QPs tried per predicted step ([`predicted_step`]).
const ACTIVE_SET_STEP_ROUNDS: usize = 6;

/// Changes of the set in one round beyond which a predicted step is abandoned.
const ACTIVE_SET_STEP_MAX_CHANGES: usize = 150;

/// Feasibility and multiplier-sign tolerance of a predicted step ([`predicted_step`]).
const ACTIVE_SET_STEP_TOL: f64 = 1e-7;

/// Violation (in units of `tol_primal`) below which slow full steps do not count as zig-zag
/// (the trust region's trigger in the main loop).
const ZIGZAG_PRIMAL: f64 = 10.0;

/// Feasibility polishes tried per solve (see the main loop).
const MAX_POLISH_ATTEMPTS: usize = 3;

/// Solves the NLP from `x0` (clamped into the bounds), with optional initial multipliers.
pub fn solve<P: Nlp>(
    p: &P,
    x0: &[f64],
    z0: Option<&[f64]>,
    settings: &SqpSettings,
) -> Result<SqpResult, SqpError> {
    run(p, x0, z0, None, settings)
}

/// Goes on with a solve of `p` that stopped at a limit ([`SqpResult::state`]), under
/// `settings` (whose limits count this call: its time from now, its iterations in all). With
/// the same settings and no limit in between, it takes the iterations and reaches the point the
/// solve would have reached without stopping.
pub fn resume<P: Nlp>(
    p: &P,
    state: &SqpState,
    settings: &SqpSettings,
) -> Result<SqpResult, SqpError> {
    let m = p.num_rows();
    if state.z.len() != m || state.zb.len() != state.x.len() {
        return Err(SqpError::Problem(format!(
            "the stopped solve has {} multipliers, the problem {} rows",
            state.z.len(),
            m
        )));
    }
    run(p, &state.x, Some(&state.z), Some(state), settings)
}

fn run<P: Nlp>(
    p: &P,
    x0: &[f64],
    z0: Option<&[f64]>,
    from: Option<&SqpState>,
    settings: &SqpSettings,
) -> Result<SqpResult, SqpError> {
    settings.validate()?;
    let t0 = Instant::now();
    let mut st = structure(p)?;
    // the pause, if sooner, is the deadline of the inner loops too
    let limit = settings
        .pause_s
        .map_or(settings.time_limit_s, |p| p.min(settings.time_limit_s));
    st.deadline = std::time::Duration::try_from_secs_f64(limit)
        .ok()
        .and_then(|d| t0.checked_add(d));
    let st = st;
    let (n, m) = (st.n, st.m);
    if x0.len() != n {
        return Err(SqpError::Problem(format!(
            "initial point has {} values, the problem {} variables",
            x0.len(),
            n
        )));
    }
    if x0.iter().any(|v| !v.is_finite()) {
        return Err(SqpError::Problem("initial point is not finite".into()));
    }
    let (lo, hi) = p.bounds();
    let mut x: Vec<f64> = (0..n).map(|j| x0[j].clamp(lo[j], hi[j])).collect();
    let mut z = match z0 {
        Some(z) if z.len() == m && z.iter().all(|v| v.is_finite()) => z.to_vec(),
        _ => vec![0.0; m],
    };
    let mut zb = vec![0.0; n];
    let nnz = p.jacobian_structure().len();
    let mut ev = Evaluation::new(n, m, nnz);
    let mut trial = Evaluation::new(n, m, nnz);
    let mut soc_ev = Evaluation::new(n, m, nnz);
    let mut trial_rows = vec![0.0; m];
    let (mut soc_tries, mut soc_accepted) = (0usize, 0usize);
    p.evaluate(&x, true, &mut ev);
    if !ev.objective.is_finite() || ev.rows.iter().any(|v| !v.is_finite()) {
        return Err(SqpError::Problem(
            "problem functions are not finite at the initial point".into(),
        ));
    }
    let mut hm = HessianModel::new(p);
    let mut viol = Vec::new();
    let mut scratch = Vec::new();
    let mut penalty: f64 = 0.0;
    // adaptive proximal term: grows when the line search has to cut the step (the model
    // underestimates the curvature), shrinks back after full steps
    let mut prox = settings.hessian_regularisation;
    // componentwise trust region, switched on after a step the line search cut hard
    let mut trust: Option<Vec<f64>> = None;
    let mut full_steps_in_trust = 0;
    let mut slow_full_steps = 0;
    let mut elastic_run = 0usize;
    // the ℓ1 violation at each of the consecutive elastic iterations so far
    let mut elastic_thetas: Vec<f64> = Vec::new();
    let mut polish_attempts = 0;
    // the active set of the last normal QP step (for the polish)
    let mut last_active: Option<ActiveSet> = None;
    let mut history: Vec<(f64, f64)> = Vec::new();
    let mut log = Vec::new();
    let mut qp_iterations: u64 = 0;
    let mut last_rows = 0;
    let mut last_vars = 0;
    let mut have_multipliers = z0.is_some();
    let mut ws = WorkingSet {
        include: vec![false; m],
        bound_lo: vec![false; n],
        bound_hi: vec![false; n],
    };
    let mut jac_rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); m];
    let mut qp_message: Option<String> = None;
    let mut status;
    let mut iterations = 0;
    let mut kres;
    // the best feasible iterate (lowest objective with primal ≤ tol_primal), and its objective
    // after every iteration (for the near-optimal stop)
    let mut best: Option<BestPoint> = None;
    let mut best_history: Vec<f64> = Vec::new();
    let mut dual_history: Vec<f64> = Vec::new();
    if let Some(s) = from {
        zb.copy_from_slice(&s.zb);
        penalty = s.penalty;
        prox = s.prox;
        trust = s.trust.clone();
        full_steps_in_trust = s.full_steps_in_trust;
        slow_full_steps = s.slow_full_steps;
        elastic_run = s.elastic_run;
        elastic_thetas = s.elastic_thetas.clone();
        polish_attempts = s.polish_attempts;
        last_active = s.last_active.clone();
        history = s.history.clone();
        iterations = s.iterations;
        qp_iterations = s.qp_iterations;
        have_multipliers = s.have_multipliers;
        ws = s.ws.clone();
        best = s.best.clone();
        // (the last entries are this point's, pushed again at the loop's top)
        best_history = s.best_history.clone();
        dual_history = s.dual_history.clone();
        *st.ordering.borrow_mut() = s.ordering.clone();
    }
    // the soft deadline's test: the start of the iteration that just ended
    let mut iteration_start = t0;
    // between two iterations, at the loop's top (after this point's entries of the histories,
    // which a resumed loop pushes again): everything the next iteration depends on
    macro_rules! capture {
        () => {{
            let drop_last = |h: &[f64]| h[..h.len().saturating_sub(1)].to_vec();
            Box::new(SqpState {
                x: x.clone(),
                z: z.clone(),
                zb: zb.clone(),
                penalty,
                prox,
                trust: trust.clone(),
                full_steps_in_trust,
                slow_full_steps,
                elastic_run,
                elastic_thetas: elastic_thetas.clone(),
                polish_attempts,
                last_active: last_active.clone(),
                history: history.clone(),
                iterations,
                qp_iterations,
                have_multipliers,
                ws: ws.clone(),
                best: best.clone(),
                best_history: drop_last(&best_history),
                dual_history: drop_last(&dual_history),
                ordering: st.ordering.borrow().clone(),
            })
        }};
    }
    // with a pause: the state before the current iteration, and the one a cut iteration undid
    let mut snapshot: Option<Box<SqpState>> = None;
    let mut undone: Option<Box<SqpState>> = None;
    loop {
        let k = kkt(p, &st, &ev, &x, &z, &zb, &mut viol, &mut scratch);
        kres = k.res;
        if have_multipliers
            && kres.primal <= settings.tol_primal
            && best.as_ref().is_none_or(|b| ev.objective < b.objective)
        {
            best = Some(BestPoint {
                objective: ev.objective,
                x: x.clone(),
                z: z.clone(),
                zb: zb.clone(),
                kkt: kres,
            });
        }
        best_history.push(best.as_ref().map_or(f64::INFINITY, |b| b.objective));
        dual_history.push(kres.dual);
        let w = settings.near_optimal_window;
        if w > 0 && best_history.len() > 2 * w {
            let h = best_history.len();
            let f_then = best_history[h - 1 - w];
            let f_now = best_history[h - 1];
            let gain = f_then - f_now;
            // and the dual residual did not improve tenfold over the window either (a solve
            // converging normally gets there through a few iterations of flat objective)
            let min_dual = |r: &[f64]| r.iter().fold(f64::INFINITY, |a, &v| a.min(v));
            let dual_stalled =
                min_dual(&dual_history[h - w..]) >= 0.1 * min_dual(&dual_history[..h - w]);
            if f_then.is_finite()
                && gain <= settings.near_optimal_decrease * f_now.abs().max(1.0)
                && dual_stalled
            {
                status = SqpStatus::NearOptimal;
                break;
            }
        }
        let optimal = |r: &KktResiduals| {
            r.dual <= settings.tol_dual && r.complementarity <= settings.tol_comp
        };
        if have_multipliers && kres.primal <= settings.tol_primal && optimal(&kres) {
            status = SqpStatus::Converged;
            break;
        }
        if iterations >= settings.max_iterations {
            status = SqpStatus::IterationLimit;
            break;
        }
        if st.past_deadline() {
            status = SqpStatus::TimeLimit;
            // pausing, an iteration the deadline cut short is undone: the solve stops where
            // it began, so that a resume takes it again in full
            if let Some(s) = snapshot.take().filter(|_| st.cut.get()) {
                x.clone_from(&s.x);
                z.clone_from(&s.z);
                zb.clone_from(&s.zb);
                iterations = s.iterations;
                qp_iterations = s.qp_iterations;
                best.clone_from(&s.best);
                log.pop();
                p.evaluate(&x, true, &mut ev);
                kres = kkt(p, &st, &ev, &x, &z, &zb, &mut viol, &mut scratch).res;
                undone = Some(s);
            }
            break;
        }
        if let (Some(d), Some(_)) = (settings.deadline_s, &best) {
            // another iteration as long as the last would end past the soft deadline: stop
            // with the best feasible point (returned as near-optimal below)
            let now = Instant::now();
            let next_end = (now - t0) + (now - iteration_start);
            if next_end.as_secs_f64() > d {
                status = SqpStatus::NearOptimal;
                break;
            }
        }
        if settings.pause_s.is_some() {
            snapshot = Some(capture!());
            st.cut.set(false);
        }
        iteration_start = Instant::now();

        jacobian_by_rows(p, &ev, &mut jac_rows);
        // working set: rows within their margin, and every row already in it
        for i in 0..m {
            if st.row_cone[i] == Cone::Nonnegative {
                let keep = match st.row_margin[i] {
                    Some(mg) if settings.screening => ev.rows[i] <= mg,
                    _ => true,
                };
                ws.include[i] |= keep;
            }
        }
        for j in 0..n {
            let range = hi[j] - lo[j];
            let margin = if range.is_finite() { 0.25 * range } else { 1.0 };
            let screen = settings.screening;
            ws.bound_hi[j] |= hi[j].is_finite() && (!screen || hi[j] - x[j] <= margin);
            ws.bound_lo[j] |= lo[j].is_finite() && (!screen || x[j] - lo[j] <= margin);
        }
        hm.assemble(p, &x, &z, prox, n);
        // stationary, and feasible to within the QPs' accuracy: one feasibility step (the QP
        // with a zero gradient at the current linearisation) and accept the polished point if it
        // meets every tolerance with the current multipliers (tried a few times at most: in a
        // stalled tail it would double the QP work)
        if have_multipliers
            && optimal(&kres)
            && kres.primal <= 1e3 * settings.tol_primal
            && polish_attempts < MAX_POLISH_ATTEMPTS
        {
            polish_attempts += 1;
            let tight = settings.qp_tol;
            // first the projection onto the last step's active set (a linear solve), then,
            // if that does not pass, the full feasibility QP
            let mut polished = None;
            if let Some(active) = last_active.as_mut().filter(|_| {
                settings.active_set_corrections && iterations < settings.safeguards_from
            }) {
                for _round in 0..ACTIVE_SET_ROUNDS {
                    let Some((dx, it)) =
                        solve_active_qp(p, &st, &ev.rows, &x, &hm, active, &jac_rows)
                    else {
                        break;
                    };
                    qp_iterations += u64::from(it);
                    let xc: Vec<f64> = (0..n).map(|j| (x[j] + dx[j]).clamp(lo[j], hi[j])).collect();
                    p.evaluate(&xc, true, &mut trial);
                    let kc = kkt(p, &st, &trial, &xc, &z, &zb, &mut viol, &mut scratch);
                    if kc.res.primal <= settings.tol_primal && optimal(&kc.res) {
                        polished = Some((xc, kc.res));
                        break;
                    }
                    violations(&st, &trial.rows, &mut viol);
                    if !active.add_violated(&st, &viol) {
                        break;
                    }
                }
            }
            if let Some((xc, res)) = polished {
                if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
                    eprintln!(
                        "  polish (active set): primal {:.2e} dual {:.2e}",
                        res.primal, res.dual
                    );
                }
                x = xc;
                std::mem::swap(&mut ev, &mut trial);
                kres = res;
                status = SqpStatus::Converged;
                break;
            }
            if let QpResult::Step(s) = solve_qp(
                p, &st, &ev, &x, &hm, &mut ws, settings, None, &jac_rows, tight, true, None,
            ) {
                qp_iterations += u64::from(s.iterations);
                let xc: Vec<f64> = (0..n)
                    .map(|j| (x[j] + s.dx[j]).clamp(lo[j], hi[j]))
                    .collect();
                p.evaluate(&xc, true, &mut trial);
                let kc = kkt(p, &st, &trial, &xc, &z, &zb, &mut viol, &mut scratch);
                if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
                    eprintln!(
                        "  polish: primal {:.2e} dual {:.2e}",
                        kc.res.primal, kc.res.dual
                    );
                }
                if kc.res.primal <= settings.tol_primal && optimal(&kc.res) {
                    x = xc;
                    std::mem::swap(&mut ev, &mut trial);
                    kres = kc.res;
                    status = SqpStatus::Converged;
                    break;
                }
                // feasible but the old multipliers no longer fit (the polish moved along
                // directions the multipliers were not estimated at): continue from the
                // polished point if it lowers the merit; the QP below estimates fresh
                // multipliers there and the test after it may stop
                let phi_x = ev.objective + penalty * k.theta1;
                let phi_c = trial.objective + penalty * kc.theta1;
                if kc.res.primal <= settings.tol_primal && phi_c < phi_x {
                    polish_attempts -= 1;
                    x = xc;
                    std::mem::swap(&mut ev, &mut trial);
                    kres = kc.res;
                    jacobian_by_rows(p, &ev, &mut jac_rows);
                    hm.assemble(p, &x, &z, prox, n);
                }
            }
        }
        // inexact QPs far from a solution: the QP tolerance follows the KKT residuals
        let qp_tol = if settings.qp_tol_adaptive {
            (0.01 * kres.primal.max(kres.dual)).clamp(settings.qp_tol, 1e-6)
        } else {
            settings.qp_tol
        };
        // (for the log: the trust region may change before this iteration's step is taken)
        let step_in_trust = trust.is_some();
        // the QP step solved on the last step's active set, if it is the QP's solution
        let mut predicted_set = None;
        if settings.active_set_steps && trust.is_none() && elastic_run == 0 {
            if let Some(mut active) = last_active.clone() {
                if let Some(s) = predicted_step(
                    p,
                    &st,
                    &ev,
                    &x,
                    &hm,
                    &mut active,
                    &jac_rows,
                    settings,
                    &mut qp_iterations,
                ) {
                    predicted_set = Some((s, active));
                }
            }
        }
        let prediction = predicted_set.as_ref().map(|(_, a)| a.clone());
        let mut step = match predicted_set
            .map(|(s, _)| s)
            .map(QpResult::Step)
            .unwrap_or_else(|| {
                solve_qp(
                    p,
                    &st,
                    &ev,
                    &x,
                    &hm,
                    &mut ws,
                    settings,
                    None,
                    &jac_rows,
                    qp_tol,
                    false,
                    trust.as_deref(),
                )
            }) {
            QpResult::Infeasible if trust.is_some() => {
                // the box cuts off every feasible step: the next QP without it
                trust = None;
                continue;
            }
            QpResult::Step(s) => Some(s),
            QpResult::Infeasible => None,
            // an interior point that makes no progress on the QP (Clarabel's
            // InsufficientProgress, or its iteration cap, each after a retry) is typically
            // one of a nearly infeasible linearisation: its elastic form, feasible by
            // construction, is the way out; only a failure of that too ends the solve
            QpResult::Failed(msg) if elastic_run == 0 => {
                if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
                    eprintln!("  QP failed ({msg}): its elastic form instead");
                }
                None
            }
            QpResult::Failed(msg) | QpResult::Unbounded(msg) => {
                qp_message = Some(msg);
                status = SqpStatus::QpFailure;
                break;
            }
        };
        if step.is_none() {
            // the price of relaxation scales with the gradient, doubling per consecutive
            // elastic iteration (up to 2^10): tied to the penalty it compounded (×10 per
            // iteration) until Clarabel failed on the QP's scaling
            let price = settings.elastic_price
                * inf_norm(&ev.gradient).max(1.0)
                * 2f64.powi(elastic_run.min(10) as i32);
            elastic_run += 1;
            match solve_qp(
                p,
                &st,
                &ev,
                &x,
                &hm,
                &mut ws,
                settings,
                Some(price),
                &jac_rows,
                qp_tol,
                false,
                None,
            ) {
                QpResult::Step(s) => {
                    penalty = penalty.max(price);
                    step = Some(s)
                }
                QpResult::Failed(msg) | QpResult::Unbounded(msg) => {
                    qp_message = Some(msg);
                    status = SqpStatus::QpFailure;
                    break;
                }
                QpResult::Infeasible => {
                    qp_message = Some("elastic QP reported infeasible".into());
                    status = SqpStatus::QpFailure;
                    break;
                }
            }
        }
        let Some(step) = step else {
            status = SqpStatus::QpFailure;
            break;
        };
        // (only where the active-set corrections may use it: it costs a pass over every row)
        last_active = if let Some(active) = prediction {
            // the rows the prediction found active join the working set of the next QPs
            for i in 0..m {
                ws.include[i] |= active.rows[i];
            }
            for j in 0..n {
                ws.bound_hi[j] |= active.hi[j];
                ws.bound_lo[j] |= active.lo[j];
            }
            Some(active)
        } else {
            (!step.elastic
                && (settings.active_set_steps
                    || (settings.active_set_corrections && iterations < settings.safeguards_from)))
                .then(|| ActiveSet::of_step(p, &st, &ev, &x, &jac_rows, &step))
        };
        if step.elastic {
            elastic_thetas.push(k.theta1);
        } else {
            elastic_run = 0;
            elastic_thetas.clear();
        }
        qp_iterations += u64::from(step.iterations);
        last_rows = step.rows;
        last_vars = step.vars;
        // the current point with the QP's fresh multipliers: a KKT point already?
        if !step.elastic && kres.primal <= settings.tol_primal {
            let kq = kkt(p, &st, &ev, &x, &step.z, &step.zb, &mut viol, &mut scratch);
            if optimal(&kq.res) {
                z = step.z;
                zb = step.zb;
                kres = kq.res;
                status = SqpStatus::Converged;
                break;
            }
        }
        let zmax = inf_norm(&step.z).max(inf_norm(&step.zb));
        // the penalty follows the multipliers (a stale, huge penalty makes the merit reject
        // good steps); the nonmonotone reference below keeps the method globally safe
        penalty = if step.elastic {
            penalty.max(settings.penalty_factor * zmax)
        } else {
            (settings.penalty_factor * zmax)
                .max(1e-3 * penalty)
                .max(1e-8)
        };
        let step_norm = inf_norm(&step.dx);
        if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
            let mut idx: Vec<usize> = (0..n).collect();
            idx.sort_by(|a, b| step.dx[*b].abs().total_cmp(&step.dx[*a].abs()));
            let top: Vec<String> = idx[..4]
                .iter()
                .map(|&j| format!("{}={:.2e}", p.variable_label(j), step.dx[j]))
                .collect();
            eprintln!("  largest steps: {}", top.join(", "));
            let mut fam: std::collections::BTreeMap<String, f64> = Default::default();
            for j in 0..n {
                let l = p.variable_label(j);
                let key = l.split('@').next().unwrap_or("").to_string();
                let e = fam.entry(key).or_insert(0.0);
                *e = e.max(step.dx[j].abs());
            }
            eprintln!(
                "  per family: {}",
                fam.iter()
                    .map(|(k, v)| format!("{k}={v:.1e}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
        if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
            // nonlinearity along the step: h(x + d) − h(x) − J d, the worst rows
            let xt: Vec<f64> = (0..n)
                .map(|j| (x[j] + step.dx[j]).clamp(lo[j], hi[j]))
                .collect();
            p.objective_and_rows(&xt, &mut trial);
            let mut nl: Vec<(f64, usize)> = (0..m)
                .map(|i| {
                    let jd: f64 = jac_rows[i].iter().map(|&(c, v)| v * step.dx[c]).sum();
                    ((trial.rows[i] - ev.rows[i] - jd).abs(), i)
                })
                .collect();
            nl.sort_by(|a, b| b.0.total_cmp(&a.0));
            let gd: f64 = ev.gradient.iter().zip(&step.dx).map(|(g, d)| g * d).sum();
            eprintln!(
                "  df {:.3e} (lin {:.3e}); worst nonlinear rows: {}",
                trial.objective - ev.objective,
                gd,
                nl[..3]
                    .iter()
                    .map(|&(v, i)| format!("{}={:.2e}", row_label(p, &st, i), v))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        // merit line search
        let theta = k.theta1;
        let phi_now = ev.objective + penalty * theta;
        // nonmonotone reference: the worst merit of the last few accepted points
        history.push((ev.objective, theta));
        if history.len() > settings.nonmonotone_window.max(1) {
            history.remove(0);
        }
        let phi0 = history
            .iter()
            .map(|(f, t)| f + penalty * t)
            .fold(phi_now, f64::max);
        let gd: f64 = ev.gradient.iter().zip(&step.dx).map(|(g, d)| g * d).sum();
        let deriv = gd - penalty * (theta - step.relaxation).max(0.0);
        let mut alpha = 1.0;
        let mut xt = vec![0.0; n];
        let mut xc = vec![0.0; n];
        let accepted = 'search: loop {
            for j in 0..n {
                xt[j] = (x[j] + alpha * step.dx[j]).clamp(lo[j], hi[j]);
            }
            // merit, and the largest violation of a non-equality row or bound
            let merit = |pt: &[f64], ev: &mut Evaluation, viol: &mut Vec<f64>| {
                p.objective_and_rows(pt, ev);
                violations(&st, &ev.rows, viol);
                let (bsum, bworst, _) = bound_violation(lo, hi, pt);
                let ineq = (0..st.m)
                    .filter(|&i| st.row_cone[i] != Cone::Zero)
                    .fold(bworst, |a, i| a.max(viol[i]));
                (
                    ev.objective + penalty * (viol.iter().sum::<f64>() + bsum),
                    ineq,
                )
            };
            let (phi, ineq_t) = merit(&xt, &mut trial, &mut viol);
            let slack = 1e-12 * phi0.abs().max(1.0);
            let armijo_ok = |phi: f64| {
                phi.is_finite() && phi <= phi0 + settings.armijo * alpha * deriv.min(0.0) + slack
            };
            // near feasibility, an f-type step (a filter method's switching condition): accept a
            // sufficient decrease of f itself while the violation stays tiny, against the
            // Maratos effect that makes the ℓ1 merit reject good steps at a feasible point
            let ftype = settings.ftype_steps
                && theta <= 1e-2 * settings.tol_primal * (st.m as f64)
                && gd < 0.0
                && {
                    let theta_t = phi - trial.objective;
                    let theta_t = if penalty > 0.0 {
                        theta_t / penalty
                    } else {
                        0.0
                    };
                    theta_t <= (st.m as f64) * settings.tol_primal * 1e-2
                        && trial.objective <= ev.objective + settings.armijo * alpha * gd
                };
            if armijo_ok(phi) || ftype {
                break true;
            }
            // a rejected full step that lands on a KKT point (with the QP's multipliers) is
            // taken: the merit's verdict does not matter at a solution
            if alpha == 1.0 && kres.primal <= 1e3 * settings.tol_primal {
                p.evaluate(&xt, true, &mut trial);
                let kt = kkt(
                    p,
                    &st,
                    &trial,
                    &xt,
                    &step.z,
                    &step.zb,
                    &mut viol,
                    &mut scratch,
                );
                if kt.res.primal <= settings.tol_primal
                    && kt.res.dual <= settings.tol_dual
                    && kt.res.complementarity <= settings.tol_comp
                {
                    break true;
                }
            }
            // a rejected full step gets one second chance: the problem's own correction of
            // the trial point (e.g. re-integrating the dynamics), if it then passes the test
            // without worsening the inequality rows
            if settings.corrections && alpha == 1.0 {
                xc.copy_from_slice(&xt);
                if p.correct(&mut xc) {
                    for j in 0..n {
                        xc[j] = xc[j].clamp(lo[j], hi[j]);
                    }
                    let (phic, ineq_c) = merit(&xc, &mut trial, &mut viol);
                    if armijo_ok(phic) && ineq_c <= ineq_t.max(0.1 * settings.tol_primal) {
                        xt.copy_from_slice(&xc);
                        break true;
                    }
                }
            }
            // second-order correction: the QP again, its rows' constant term replaced by
            // h(x + d) − J d, so that the corrected step also cancels the rows' curvature
            // along d; taken if it passes the same Armijo test as the full step
            if settings.second_order_correction
                && iterations >= settings.second_order_correction_from
                && alpha == 1.0
                && !step.elastic
            {
                p.objective_and_rows(&xt, &mut trial);
                soc_ev.gradient.copy_from_slice(&ev.gradient);
                soc_ev.objective = ev.objective;
                for i in 0..m {
                    let jd: f64 = jac_rows[i].iter().map(|&(c, v)| v * step.dx[c]).sum();
                    soc_ev.rows[i] = trial.rows[i] - jd;
                }
                // first the cheap correction: the smallest step (in the model's metric) from
                // x + d back onto the linearised equality and active rows (a linear solve on
                // the step's active set); the full QP if that point does not pass the test
                if let Some(active) = last_active.as_ref().filter(|_| {
                    settings.active_set_corrections && iterations < settings.safeguards_from
                }) {
                    // rows violated by a correction join its active set (a few rounds)
                    trial_rows.copy_from_slice(&trial.rows);
                    let mut active = active.clone();
                    for _round in 0..ACTIVE_SET_ROUNDS {
                        let Some((c, it)) =
                            solve_active_qp(p, &st, &trial_rows, &xt, &hm, &active, &jac_rows)
                        else {
                            break;
                        };
                        qp_iterations += u64::from(it);
                        soc_tries += 1;
                        for j in 0..n {
                            xc[j] = (xt[j] + c[j]).clamp(lo[j], hi[j]);
                        }
                        let (phis, ineq_s) = merit(&xc, &mut trial, &mut viol);
                        // ℓ1 violation of the corrected point: far from a solution a
                        // projection (it ignores the objective and the inactive rows) can
                        // pass the merit test with a point the QP's correction would beat,
                        // so there it is taken only if it cuts the violation of x tenfold;
                        // at a nearly feasible x (every row within 1e-3) it must only not
                        // increase it
                        let theta_c = viol.iter().sum::<f64>() + bound_violation(lo, hi, &xc).0;
                        if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
                            eprintln!(
                                "  active-set correction: merit {phis:.6e} against {phi0:.6e} (full step {phi:.6e}), worst inequality {ineq_s:.2e}, violation {theta_c:.2e} against {:.2e}",
                                k.theta1
                            );
                        }
                        let enough = if kres.primal <= ACTIVE_SET_NEAR_FEASIBLE {
                            theta_c <= k.theta1
                        } else {
                            theta_c <= 0.1 * k.theta1
                        };
                        if armijo_ok(phis) && (enough || theta_c <= settings.tol_primal) {
                            soc_accepted += 1;
                            xt.copy_from_slice(&xc);
                            // the rows the correction pinned are active at the new point
                            last_active = Some(active);
                            break 'search true;
                        }
                        if !active.add_violated(&st, &viol) {
                            break;
                        }
                    }
                }
                if let QpResult::Step(s2) = solve_qp(
                    p,
                    &st,
                    &soc_ev,
                    &x,
                    &hm,
                    &mut ws,
                    settings,
                    None,
                    &jac_rows,
                    qp_tol,
                    false,
                    trust.as_deref(),
                ) {
                    qp_iterations += u64::from(s2.iterations);
                    soc_tries += 1;
                    for j in 0..n {
                        xc[j] = (x[j] + s2.dx[j]).clamp(lo[j], hi[j]);
                    }
                    let (phis, _) = merit(&xc, &mut trial, &mut viol);
                    if armijo_ok(phis) {
                        soc_accepted += 1;
                        xt.copy_from_slice(&xc);
                        break true;
                    }
                }
            }
            alpha *= settings.backtrack;
            if alpha < settings.min_step {
                break false;
            }
        };
        iterations += 1;
        if settings.adaptive_proximal {
            prox = if accepted && alpha >= 1.0 {
                (prox * 0.5).max(settings.hessian_regularisation)
            } else if accepted && alpha >= 0.5 {
                (prox * 3.0).min(settings.hessian_regularisation * 1e2)
            } else {
                (prox * 10.0).min(settings.hessian_regularisation * 1e2)
            };
        }
        if settings.trust_region && accepted && iterations >= settings.safeguards_from {
            // full steps that cut the violation by less than half, three times running: the
            // steps zig-zag across the constraints' curvature; a box of half the step stops it.
            // Not within ZIGZAG_PRIMAL × the tolerance: there the violation is converging and
            // what remains is the dual residual, which the box's interior-point QPs (2n more
            // rows, no active-set steps) only slow down
            if alpha >= 1.0 && trust.is_none() && kres.primal > ZIGZAG_PRIMAL * settings.tol_primal
            {
                p.objective_and_rows(&xt, &mut trial);
                violations(&st, &trial.rows, &mut viol);
                let (_, bworst, _) = bound_violation(lo, hi, &xt);
                let primal_next = viol.iter().fold(bworst, |a, &v| a.max(v));
                slow_full_steps = if primal_next > 0.5 * kres.primal {
                    slow_full_steps + 1
                } else {
                    0
                };
            } else {
                slow_full_steps = 0;
            }
            if slow_full_steps >= 3 {
                slow_full_steps = 0;
                let r: Vec<f64> = (0..n)
                    .map(|j| (0.5 * step.dx[j].abs()).max(1e-8 * (1.0 + x[j].abs())))
                    .collect();
                trust = Some(r);
                full_steps_in_trust = 0;
            } else if alpha < 0.1 {
                // the linearisation held only over α·|Δ|: trust twice that, per component
                let r: Vec<f64> = (0..n)
                    .map(|j| (2.0 * alpha * step.dx[j].abs()).max(1e-8 * (1.0 + x[j].abs())))
                    .collect();
                trust = Some(r);
                full_steps_in_trust = 0;
            } else if let Some(r) = trust.as_mut() {
                // a box that no longer binds is dropped after three such steps
                let binding = (0..n).any(|j| step.dx[j].abs() >= 0.9 * r[j]);
                full_steps_in_trust = if binding { 0 } else { full_steps_in_trust + 1 };
                if alpha >= 1.0 {
                    for v in r.iter_mut() {
                        *v *= 2.0;
                    }
                }
                if full_steps_in_trust >= 3 {
                    trust = None;
                }
            }
        }
        if settings.verbose {
            eprintln!(
                "sqp {:3} f {:+.6e} pr {:.1e} du {:.1e} co {:.1e} |dx| {:.1e} a {:.1e} rows {} qpit {} rnd {}{} nu {:.1e}",
                iterations, ev.objective, kres.primal, kres.dual, kres.complementarity,
                step_norm, if accepted { alpha } else { 0.0 }, step.rows, step.iterations,
                step.rounds, if step.elastic { " elastic" } else { "" }, penalty
            );
        }
        log.push(IterationLog {
            iteration: iterations,
            objective: ev.objective,
            kkt: kres,
            step: if accepted { alpha } else { 0.0 },
            step_norm,
            qp_rows: step.rows,
            qp_vars: step.vars,
            qp_iterations: step.iterations,
            screen_rounds: step.rounds,
            elastic: step.elastic,
            trust_region: step_in_trust,
            penalty,
        });
        if !accepted {
            // a vanishing step at a feasible point is a KKT point up to the QP's accuracy
            z = step.z;
            zb = step.zb;
            let k2 = kkt(p, &st, &ev, &x, &z, &zb, &mut viol, &mut scratch);
            kres = k2.res;
            let stalled = elastic_stalled(&elastic_thetas, elastic_run, settings.tol_primal);
            status =
                if step.elastic && k2.theta1 > settings.tol_primal && (step_norm < 1e-9 || stalled)
                {
                    SqpStatus::LocallyInfeasible
                } else if kres.primal <= settings.tol_primal
                    && kres.dual <= settings.tol_dual
                    && kres.complementarity <= settings.tol_comp
                {
                    SqpStatus::Converged
                } else {
                    SqpStatus::LineSearchFailure
                };
            break;
        }
        if step.elastic && step.relaxation > 0.0 && step_norm < 1e-10 {
            status = SqpStatus::LocallyInfeasible;
            break;
        }
        if elastic_stalled(&elastic_thetas, elastic_run, settings.tol_primal) {
            status = SqpStatus::LocallyInfeasible;
            break;
        }
        x.copy_from_slice(&xt);
        for i in 0..m {
            z[i] += alpha * (step.z[i] - z[i]);
        }
        for j in 0..n {
            zb[j] += alpha * (step.zb[j] - zb[j]);
        }
        have_multipliers = true;
        p.evaluate(&x, true, &mut ev);
    }
    if std::env::var_os("LGRHP_SQP_DEBUG").is_some() {
        eprintln!("  second-order corrections: {soc_accepted} accepted of {soc_tries}");
        if let Some(m) = &qp_message {
            eprintln!("  QP failure: {m}");
        }
    }
    // stopped at a limit, between two iterations (the checks at the loop's top)
    let state = undone.or_else(|| {
        matches!(status, SqpStatus::IterationLimit | SqpStatus::TimeLimit).then(|| capture!())
    });
    // a solve that ran out of iterations, time or line search after passing through feasible
    // points returns the best of them; a near-optimal stop always returns that point (the
    // current iterate may be infeasible)
    let limit = matches!(
        status,
        SqpStatus::IterationLimit | SqpStatus::TimeLimit | SqpStatus::LineSearchFailure
    ) && settings.near_optimal_window > 0;
    if limit || status == SqpStatus::NearOptimal {
        if let Some(b) = best.take() {
            status = SqpStatus::NearOptimal;
            x = b.x;
            z = b.z;
            zb = b.zb;
            kres = b.kkt;
            p.evaluate(&x, true, &mut ev);
        }
    }
    // the most violated row at the returned point
    violations(&st, &ev.rows, &mut viol);
    let mut worst: Option<WorstRow> = None;
    for (i, &v) in viol.iter().enumerate() {
        if v > 0.0 && worst.as_ref().is_none_or(|w| v > w.violation) {
            worst = Some(WorstRow {
                label: row_label(p, &st, i),
                violation: v,
            });
        }
    }
    let (_, bworst, barg) = bound_violation(lo, hi, &x);
    if bworst > 0.0 && worst.as_ref().is_none_or(|w| bworst > w.violation) {
        worst = Some(WorstRow {
            label: format!("bound:{}", p.variable_label(barg)),
            violation: bworst,
        });
    }
    Ok(SqpResult {
        status,
        objective: ev.objective,
        x,
        z,
        z_bounds: zb,
        iterations,
        qp_iterations,
        kkt: kres,
        worst_row: worst,
        qp_vars: last_vars,
        qp_rows: last_rows,
        solve_time_s: t0.elapsed().as_secs_f64(),
        qp_message,
        log,
        state,
    })
}
