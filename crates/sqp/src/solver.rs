//! The SQP loop: the solver's state, one iteration ([`Solver::iterate`]), and the result.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use crate::active_set::{predicted_step, ActiveSet};
use crate::convergence::{elastic_stalled, kkt, objective_stalled, optimal, Kkt};
use crate::hessian::HessianModel;
use crate::line_search::LineSearch;
use crate::qp::EqualityOrdering;
use crate::qp_step::{solve_qp, QpContext, QpRequest, QpResult, QpStep, WorkingSet};
use crate::structure::{
    bound_violation, inf_norm, jacobian_by_rows, row_label, structure, violations, Structure,
};
use crate::trust_region::{AcceptedStep, TrustRegion};
use crate::{
    Evaluation, IterationLog, KktResiduals, Nlp, SqpError, SqpResult, SqpSettings, SqpStatus,
    WorstRow,
};

/// A solve stopped at a limit, between two iterations, with everything its next iteration
/// depends on (iterate, multipliers, penalty, proximal term, trust region, working and active
/// sets, merit history, best feasible point, the equality QPs' ordering): [`resume`] goes on
/// from it as the solve would have without the limit. `iterations` and the other counts go on
/// from where it stopped. It is the solver's loop state, cloned.
#[derive(Clone, Debug)]
pub struct SqpState {
    pub(crate) x: Vec<f64>,
    pub(crate) z: Vec<f64>,
    pub(crate) zb: Vec<f64>,
    pub(crate) penalty: f64,
    /// the adaptive proximal term: grows when the line search has to cut the step (the model
    /// underestimates the curvature), shrinks back after full steps
    pub(crate) prox: f64,
    /// the last accepted full step (the crawl test of the line search)
    pub(crate) last_full_step: Vec<f64>,
    pub(crate) trust: TrustRegion,
    /// consecutive elastic iterations, and the ℓ1 violation at each
    pub(crate) elastic_run: usize,
    pub(crate) elastic_thetas: Vec<f64>,
    /// after a normal step the line search rejected at an infeasible point: the elastic QP
    /// until an iterate is feasible
    pub(crate) elastic_mode: bool,
    pub(crate) polish_attempts: usize,
    /// the active set of the last normal QP step
    pub(crate) last_active: Option<ActiveSet>,
    /// (objective, violation) of the last accepted points, for the nonmonotone merit
    pub(crate) history: Vec<(f64, f64)>,
    pub(crate) iterations: usize,
    pub(crate) qp_iterations: u64,
    pub(crate) have_multipliers: bool,
    pub(crate) ws: WorkingSet,
    /// the best feasible iterate (lowest objective with primal ≤ tol_primal), and its
    /// objective after every iteration, with the dual residual (the near-optimal stop)
    pub(crate) best: Option<BestPoint>,
    pub(crate) best_history: Vec<f64>,
    pub(crate) dual_history: Vec<f64>,
    pub(crate) ordering: EqualityOrdering,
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

    fn fresh(x: Vec<f64>, z: Vec<f64>, have_multipliers: bool, settings: &SqpSettings) -> Self {
        let (n, m) = (x.len(), z.len());
        SqpState {
            x,
            z,
            zb: vec![0.0; n],
            penalty: 0.0,
            prox: settings.hessian_regularisation,
            last_full_step: Vec::new(),
            trust: TrustRegion::default(),
            elastic_run: 0,
            elastic_thetas: Vec::new(),
            elastic_mode: false,
            polish_attempts: 0,
            last_active: None,
            history: Vec::new(),
            iterations: 0,
            qp_iterations: 0,
            have_multipliers,
            ws: WorkingSet::new(m, n),
            best: None,
            best_history: Vec::new(),
            dual_history: Vec::new(),
            ordering: EqualityOrdering::default(),
        }
    }
}

/// A feasible iterate kept for a near-optimal return.
#[derive(Clone, Debug)]
pub(crate) struct BestPoint {
    objective: f64,
    x: Vec<f64>,
    z: Vec<f64>,
    zb: Vec<f64>,
    kkt: KktResiduals,
}

/// Feasibility polishes tried per solve (see [`Solver::polish`]).
pub(crate) const MAX_POLISH_ATTEMPTS: usize = 3;

/// A flag that stops a solve from another thread: [`solve_cancellable`] and
/// [`resume_cancellable`] check it between iterations and in the inner loops (where they check
/// the time limit) and end with [`SqpStatus::Cancelled`]. Clones share the flag.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn new() -> Self {
        Cancel::default()
    }
    /// Asks every solve holding this flag (or a clone) to stop.
    pub fn set(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    pub fn is_set(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Two flags are equal when they are the same flag.
impl PartialEq for Cancel {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// Solves the NLP from `x0` (clamped into the bounds), with optional initial multipliers.
pub fn solve<P: Nlp>(
    p: &P,
    x0: &[f64],
    z0: Option<&[f64]>,
    settings: &SqpSettings,
) -> Result<SqpResult, SqpError> {
    solve_cancellable(p, x0, z0, settings, None)
}

/// [`solve`], ending with [`SqpStatus::Cancelled`] soon after `cancel` is set.
pub fn solve_cancellable<P: Nlp>(
    p: &P,
    x0: &[f64],
    z0: Option<&[f64]>,
    settings: &SqpSettings,
    cancel: Option<&Cancel>,
) -> Result<SqpResult, SqpError> {
    Ok(Solver::new(p, x0, z0, None, settings, cancel)?.run())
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
    resume_cancellable(p, state, settings, None)
}

/// [`resume`], ending with [`SqpStatus::Cancelled`] soon after `cancel` is set.
pub fn resume_cancellable<P: Nlp>(
    p: &P,
    state: &SqpState,
    settings: &SqpSettings,
    cancel: Option<&Cancel>,
) -> Result<SqpResult, SqpError> {
    let m = p.num_rows();
    if state.z.len() != m || state.zb.len() != state.x.len() {
        return Err(SqpError::Problem(format!(
            "the stopped solve has {} multipliers, the problem {} rows",
            state.z.len(),
            m
        )));
    }
    Ok(Solver::new(p, &state.x, Some(&state.z), Some(state), settings, cancel)?.run())
}

/// One solve: the loop state ([`SqpState`]) and this call's workspace.
pub(crate) struct Solver<'a, P: Nlp> {
    pub p: &'a P,
    pub settings: &'a SqpSettings,
    pub st: Structure,
    pub s: SqpState,
    /// the problem at the current point; trial points; the second-order correction's rows
    pub ev: Evaluation,
    pub trial: Evaluation,
    pub soc_ev: Evaluation,
    pub trial_rows: Vec<f64>,
    pub hm: HessianModel,
    pub viol: Vec<f64>,
    pub scratch: Vec<f64>,
    pub jac_rows: Vec<Vec<(usize, f64)>>,
    /// the KKT residuals and ℓ1 violation at the current point
    pub kres: KktResiduals,
    pub theta1: f64,
    pub log: Vec<IterationLog>,
    last_rows: usize,
    last_vars: usize,
    qp_message: Option<String>,
    pub soc_tries: usize,
    pub soc_accepted: usize,
    t0: Instant,
    /// the start of the iteration that just ended (the soft deadline's test)
    iteration_start: Instant,
    /// with a pause: the state before the current iteration, and the one a cut iteration undid
    snapshot: Option<Box<SqpState>>,
    undone: Option<Box<SqpState>>,
}

impl<'a, P: Nlp> Solver<'a, P> {
    fn new(
        p: &'a P,
        x0: &[f64],
        z0: Option<&[f64]>,
        from: Option<&SqpState>,
        settings: &'a SqpSettings,
        cancel: Option<&Cancel>,
    ) -> Result<Self, SqpError> {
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
        st.cancel = cancel.cloned();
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
        let x: Vec<f64> = (0..n).map(|j| x0[j].clamp(lo[j], hi[j])).collect();
        let z = match z0 {
            Some(z) if z.len() == m && z.iter().all(|v| v.is_finite()) => z.to_vec(),
            _ => vec![0.0; m],
        };
        let s = match from {
            Some(from) => {
                *st.ordering.borrow_mut() = from.ordering.clone();
                SqpState {
                    x,
                    z,
                    ..from.clone()
                }
            }
            None => SqpState::fresh(x, z, z0.is_some(), settings),
        };
        let nnz = p.jacobian_structure().len();
        let mut ev = Evaluation::new(n, m, nnz);
        p.evaluate(&s.x, true, &mut ev);
        if !ev.objective.is_finite() || ev.rows.iter().any(|v| !v.is_finite()) {
            return Err(SqpError::Problem(
                "problem functions are not finite at the initial point".into(),
            ));
        }
        Ok(Solver {
            p,
            settings,
            st,
            s,
            ev,
            trial: Evaluation::new(n, m, nnz),
            soc_ev: Evaluation::new(n, m, nnz),
            trial_rows: vec![0.0; m],
            hm: HessianModel::new(p),
            viol: Vec::new(),
            scratch: Vec::new(),
            jac_rows: vec![Vec::new(); m],
            kres: KktResiduals::default(),
            theta1: 0.0,
            log: Vec::new(),
            last_rows: 0,
            last_vars: 0,
            qp_message: None,
            soc_tries: 0,
            soc_accepted: 0,
            t0,
            iteration_start: t0,
            snapshot: None,
            undone: None,
        })
    }

    fn run(mut self) -> SqpResult {
        let span = tracing::debug_span!("solve", vars = self.st.n, rows = self.st.m);
        let _enter = span.enter();
        let status = loop {
            if let Some(status) = self.iterate() {
                break status;
            }
        };
        tracing::debug!(
            status = status.as_str(),
            iterations = self.s.iterations,
            corrections_accepted = self.soc_accepted,
            corrections_tried = self.soc_tries,
            qp_message = self.qp_message.as_deref(),
            "solve done"
        );
        self.finish(status)
    }

    /// The KKT residuals at the current point with the multipliers `z`, `zb`.
    fn kkt_at_x(&mut self, z: &[f64], zb: &[f64]) -> Kkt {
        kkt(
            self.p,
            &self.st,
            &self.ev,
            &self.s.x,
            z,
            zb,
            &mut self.viol,
            &mut self.scratch,
        )
    }

    /// One iteration: the stopping tests at the current point, then a step. `Some` when the
    /// solve ends.
    pub(crate) fn iterate(&mut self) -> Option<SqpStatus> {
        if let Some(status) = self.stop_test() {
            return Some(status);
        }
        let _span = tracing::debug_span!("iteration", k = self.s.iterations + 1).entered();
        self.step()
    }

    /// The tests at the top of an iteration: KKT residuals (recorded, with the best feasible
    /// point), the near-optimal stall, convergence, and the limits.
    fn stop_test(&mut self) -> Option<SqpStatus> {
        let settings = self.settings;
        let (z, zb) = (
            std::mem::take(&mut self.s.z),
            std::mem::take(&mut self.s.zb),
        );
        let k = self.kkt_at_x(&z, &zb);
        (self.s.z, self.s.zb) = (z, zb);
        self.kres = k.res;
        self.theta1 = k.theta1;
        let s = &mut self.s;
        if s.have_multipliers
            && self.kres.primal <= settings.tol_primal
            && s.best
                .as_ref()
                .is_none_or(|b| self.ev.objective < b.objective)
        {
            s.best = Some(BestPoint {
                objective: self.ev.objective,
                x: s.x.clone(),
                z: s.z.clone(),
                zb: s.zb.clone(),
                kkt: self.kres,
            });
        }
        s.best_history
            .push(s.best.as_ref().map_or(f64::INFINITY, |b| b.objective));
        s.dual_history.push(self.kres.dual);
        if self.kres.primal <= settings.tol_primal {
            s.elastic_mode = false;
        }
        if objective_stalled(&s.best_history, &s.dual_history, settings) {
            return Some(SqpStatus::NearOptimal);
        }
        if s.have_multipliers
            && self.kres.primal <= settings.tol_primal
            && optimal(&self.kres, settings)
        {
            return Some(SqpStatus::Converged);
        }
        if s.iterations >= settings.max_iterations {
            return Some(SqpStatus::IterationLimit);
        }
        if self.st.cancelled() {
            return Some(SqpStatus::Cancelled);
        }
        if self.st.past_deadline() {
            self.undo_cut_iteration();
            return Some(SqpStatus::TimeLimit);
        }
        if let (Some(d), Some(_)) = (settings.deadline_s, &self.s.best) {
            // another iteration as long as the last would end past the soft deadline: stop
            // with the best feasible point (returned as near-optimal)
            let now = Instant::now();
            let next_end = (now - self.t0) + (now - self.iteration_start);
            if next_end.as_secs_f64() > d {
                return Some(SqpStatus::NearOptimal);
            }
        }
        if settings.pause_s.is_some() {
            self.snapshot = Some(self.paused_state());
            self.st.cut.set(false);
        }
        self.iteration_start = Instant::now();
        None
    }

    /// The state as a resume needs it, between two iterations: the last entries of the
    /// histories are this point's, which the resumed loop pushes again at its top.
    fn paused_state(&self) -> Box<SqpState> {
        let drop_last = |h: &[f64]| h[..h.len().saturating_sub(1)].to_vec();
        Box::new(SqpState {
            best_history: drop_last(&self.s.best_history),
            dual_history: drop_last(&self.s.dual_history),
            ordering: self.st.ordering.borrow().clone(),
            ..self.s.clone()
        })
    }

    /// Pausing, an iteration the deadline cut short is undone: the solve stops where it
    /// began, so that a resume takes it again in full.
    fn undo_cut_iteration(&mut self) {
        let Some(s) = self.snapshot.take().filter(|_| self.st.cut.get()) else {
            return;
        };
        self.s.x.clone_from(&s.x);
        self.s.z.clone_from(&s.z);
        self.s.zb.clone_from(&s.zb);
        self.s.iterations = s.iterations;
        self.s.qp_iterations = s.qp_iterations;
        self.s.best.clone_from(&s.best);
        self.log.pop();
        self.p.evaluate(&self.s.x, true, &mut self.ev);
        let (z, zb) = (s.z.clone(), s.zb.clone());
        self.kres = self.kkt_at_x(&z, &zb).res;
        self.undone = Some(s);
    }

    /// Linearises at the current point: the Jacobian by rows, the working set, the Hessian
    /// model.
    pub(crate) fn linearise(&mut self) {
        jacobian_by_rows(self.p, &self.ev, &mut self.jac_rows);
        self.s.ws.add_near(
            self.p,
            &self.st,
            &self.ev,
            &self.s.x,
            self.settings.screening,
        );
        self.hm
            .assemble(self.p, &self.s.x, &self.s.z, self.s.prox, self.st.n);
    }

    /// The step of one iteration, from the linearisation to the next point. `Some` when the
    /// solve ends.
    fn step(&mut self) -> Option<SqpStatus> {
        let settings = self.settings;
        let theta = self.theta1;
        self.linearise();
        if let Some(status) = self.polish() {
            return Some(status);
        }
        // inexact QPs far from a solution: the QP tolerance follows the KKT residuals
        let qp_tol = if settings.qp_tol_adaptive {
            (0.01 * self.kres.primal.max(self.kres.dual)).clamp(settings.qp_tol, 1e-6)
        } else {
            settings.qp_tol
        };
        // (for the log: the trust region may change before this iteration's step is taken)
        let step_in_trust = self.s.trust.radii.is_some();
        let (step, prediction) = match self.qp_step(qp_tol) {
            Ok(s) => s,
            Err(stop) => return stop,
        };
        self.after_qp(&step, prediction);
        // the current point with the QP's fresh multipliers: a KKT point already?
        if !step.elastic && self.kres.primal <= settings.tol_primal {
            let kq = self.kkt_at_x(&step.z, &step.zb);
            if optimal(&kq.res, settings) {
                self.s.z = step.z;
                self.s.zb = step.zb;
                self.kres = kq.res;
                return Some(SqpStatus::Converged);
            }
        }
        let zmax = inf_norm(&step.z).max(inf_norm(&step.zb));
        // the penalty follows the multipliers (a stale, huge penalty makes the merit reject
        // good steps); the nonmonotone reference keeps the method globally safe
        self.s.penalty = if step.elastic {
            self.s.penalty.max(settings.penalty_factor * zmax)
        } else {
            (settings.penalty_factor * zmax)
                .max(1e-3 * self.s.penalty)
                .max(1e-8)
        };
        let step_norm = inf_norm(&step.dx);
        self.trace_step(&step);
        let ls = self.line_search(&step, theta, qp_tol);
        self.s.iterations += 1;
        self.update_safeguards(&step, &ls);
        self.record(&step, step_norm, ls.alpha, ls.accepted, step_in_trust);
        if !ls.accepted {
            if !step.elastic && self.kres.primal > settings.tol_primal && !self.s.elastic_mode {
                // a linearisation that is feasible but far from the nonlinear rows (a long
                // step the merit cannot accept, typically with huge multipliers): the elastic
                // QP's steps, which also weigh the violation, from here
                tracing::debug!("line search failed at an infeasible point: elastic mode");
                self.s.elastic_mode = true;
                return None;
            }
            return Some(self.verdict_without_step(step, step_norm));
        }
        if step.elastic && step.relaxation > 0.0 && step_norm < 1e-10 {
            return Some(SqpStatus::LocallyInfeasible);
        }
        if elastic_stalled(
            &self.s.elastic_thetas,
            self.s.elastic_run,
            settings.tol_primal,
        ) {
            return Some(SqpStatus::LocallyInfeasible);
        }
        let (s, alpha) = (&mut self.s, ls.alpha);
        s.x.copy_from_slice(&ls.xt);
        for (zi, si) in s.z.iter_mut().zip(&step.z) {
            *zi += alpha * (si - *zi);
        }
        for (zi, si) in s.zb.iter_mut().zip(&step.zb) {
            *zi += alpha * (si - *zi);
        }
        s.have_multipliers = true;
        self.p.evaluate(&self.s.x, true, &mut self.ev);
        None
    }

    /// This iteration's QP step: the one predicted on the last step's active set if it is the
    /// QP's solution, else the QP, else its elastic form. `Err(None)`: the iteration starts
    /// again (the trust region cut off every feasible step and was dropped); `Err(Some)`: the
    /// solve ends.
    #[allow(clippy::type_complexity)]
    fn qp_step(&mut self, qp_tol: f64) -> Result<(QpStep, Option<ActiveSet>), Option<SqpStatus>> {
        let settings = self.settings;
        let Solver {
            p,
            st,
            s,
            ev,
            hm,
            jac_rows,
            ..
        } = self;
        let cx = QpContext {
            p: *p,
            st: &*st,
            hm: &*hm,
            jac_rows: jac_rows.as_slice(),
            settings,
        };
        let mut predicted = None;
        if settings.active_set_steps
            && s.trust.radii.is_none()
            && s.elastic_run == 0
            && !s.elastic_mode
        {
            if let Some(mut active) = s.last_active.clone() {
                if let Some(step) = predicted_step(&cx, ev, &s.x, &mut active, &mut s.qp_iterations)
                {
                    predicted = Some((step, active));
                }
            }
        }
        if let Some((step, active)) = predicted {
            return Ok((step, Some(active)));
        }
        if !s.elastic_mode {
            let req = QpRequest {
                ev,
                x: &s.x,
                tol: qp_tol,
                elastic_price: None,
                feasibility_only: false,
                trust: s.trust.radii.as_deref(),
            };
            match solve_qp(&cx, &req, &mut s.ws) {
                QpResult::Step(step) => return Ok((step, None)),
                QpResult::Infeasible if s.trust.radii.is_some() => {
                    // the box cuts off every feasible step: the next QP without it
                    s.trust.radii = None;
                    return Err(None);
                }
                QpResult::Infeasible => {}
                // an interior point that makes no progress on the QP (Clarabel's
                // InsufficientProgress, or its iteration cap, each after a retry) is typically
                // one of a nearly infeasible linearisation: its elastic form, feasible by
                // construction, is the way out; only a failure of that too ends the solve
                QpResult::Failed(msg) if s.elastic_run == 0 => {
                    tracing::debug!(message = %msg, "QP failed: its elastic form instead");
                }
                QpResult::Failed(msg) | QpResult::Unbounded(msg) => {
                    self.qp_message = Some(msg);
                    return Err(Some(SqpStatus::QpFailure));
                }
            }
        }
        // the price of relaxation scales with the gradient, doubling per consecutive elastic
        // iteration (up to 2^10): tied to the penalty it compounded (×10 per iteration) until
        // Clarabel failed on the QP's scaling
        let price = settings.elastic_price
            * inf_norm(&ev.gradient).max(1.0)
            * 2f64.powi(s.elastic_run.min(10) as i32);
        s.elastic_run += 1;
        let req = QpRequest {
            ev,
            x: &s.x,
            tol: qp_tol,
            elastic_price: Some(price),
            feasibility_only: false,
            trust: None,
        };
        match solve_qp(&cx, &req, &mut s.ws) {
            QpResult::Step(step) => {
                s.penalty = s.penalty.max(price);
                Ok((step, None))
            }
            QpResult::Failed(msg) | QpResult::Unbounded(msg) => {
                self.qp_message = Some(msg);
                Err(Some(SqpStatus::QpFailure))
            }
            QpResult::Infeasible => {
                self.qp_message = Some("elastic QP reported infeasible".into());
                Err(Some(SqpStatus::QpFailure))
            }
        }
    }

    /// Book-keeping after the QP: the active set for the next prediction and corrections, the
    /// elastic run, the counts.
    fn after_qp(&mut self, step: &QpStep, prediction: Option<ActiveSet>) {
        let settings = self.settings;
        let s = &mut self.s;
        s.last_active = if let Some(active) = prediction {
            // the rows the prediction found active join the working set of the next QPs
            s.ws.add_active(&active);
            Some(active)
        } else {
            // (only where it is used: it costs a pass over every row)
            let used = settings.active_set_steps
                || (settings.active_set_corrections && s.iterations < settings.safeguards_from);
            (!step.elastic && used).then(|| {
                let cx = QpContext {
                    p: self.p,
                    st: &self.st,
                    hm: &self.hm,
                    jac_rows: &self.jac_rows,
                    settings,
                };
                ActiveSet::of_step(&cx, &self.ev, &s.x, step)
            })
        };
        if step.elastic {
            s.elastic_thetas.push(self.theta1);
        } else {
            s.elastic_run = 0;
            s.elastic_thetas.clear();
        }
        s.qp_iterations += u64::from(step.iterations);
        self.last_rows = step.rows;
        self.last_vars = step.vars;
    }

    /// The adaptive proximal term and the trust region after the line search.
    fn update_safeguards(&mut self, step: &QpStep, ls: &LineSearch) {
        let settings = self.settings;
        let (xt, alpha, accepted) = (&ls.xt, ls.alpha, ls.accepted);
        if accepted && alpha >= 1.0 {
            self.s.last_full_step.clone_from(&step.dx);
        } else {
            self.s.last_full_step.clear();
        }
        if settings.adaptive_proximal {
            let (prox, reg) = (self.s.prox, settings.hessian_regularisation);
            // a full step the merit rose on, accepted by the nonmonotone reference only, counts
            // as a cut one: left alone, such steps can cycle with the proximal term at its floor
            let merit_up = ls.merit_up && settings.nonmonotone_damping;
            self.s.prox = if accepted && alpha >= 1.0 && merit_up {
                (prox * 3.0).min(reg * 1e2)
            } else if accepted && alpha >= 1.0 {
                (prox * 0.5).max(reg)
            } else if accepted && alpha >= 0.5 {
                (prox * 3.0).min(reg * 1e2)
            } else {
                (prox * 10.0).min(reg * 1e2)
            };
        }
        if settings.trust_region && accepted && self.s.iterations >= settings.safeguards_from {
            let accepted_step = AcceptedStep {
                alpha,
                dx: &step.dx,
                x: &self.s.x,
                primal: self.kres.primal,
                tol_primal: settings.tol_primal,
            };
            let next = self.s.trust.wants_next_violation(&accepted_step).then(|| {
                self.p.objective_and_rows(xt, &mut self.trial);
                violations(&self.st, &self.trial.rows, &mut self.viol);
                let (lo, hi) = self.p.bounds();
                let (_, bworst, _) = bound_violation(lo, hi, xt);
                self.viol.iter().fold(bworst, |a, &v| a.max(v))
            });
            self.s.trust.update(&accepted_step, next);
        }
    }

    /// The iteration's line of the log (and of `verbose`).
    fn record(&mut self, step: &QpStep, step_norm: f64, alpha: f64, accepted: bool, trust: bool) {
        let alpha = if accepted { alpha } else { 0.0 };
        let line = IterationLog {
            iteration: self.s.iterations,
            objective: self.ev.objective,
            kkt: self.kres,
            step: alpha,
            step_norm,
            qp_rows: step.rows,
            qp_vars: step.vars,
            qp_iterations: step.iterations,
            screen_rounds: step.rounds,
            elastic: step.elastic,
            trust_region: trust,
            penalty: self.s.penalty,
        };
        tracing::debug!(
            objective = line.objective,
            primal = line.kkt.primal,
            dual = line.kkt.dual,
            complementarity = line.kkt.complementarity,
            step_norm,
            alpha,
            qp_rows = line.qp_rows,
            qp_iterations = line.qp_iterations,
            elastic = line.elastic,
            penalty = line.penalty,
            "iteration done"
        );
        if self.settings.verbose {
            eprintln!(
                "sqp {:3} f {:+.6e} pr {:.1e} du {:.1e} co {:.1e} |dx| {:.1e} a {:.1e} rows {} qpit {} rnd {}{} nu {:.1e}",
                line.iteration, line.objective, line.kkt.primal, line.kkt.dual,
                line.kkt.complementarity, step_norm, alpha, step.rows, step.iterations,
                step.rounds, if step.elastic { " elastic" } else { "" }, line.penalty
            );
        }
        self.log.push(line);
    }

    /// The status when the line search found no acceptable point: a vanishing step at a
    /// feasible point is a KKT point up to the QP's accuracy; a stalled elastic mode is local
    /// infeasibility.
    fn verdict_without_step(&mut self, step: QpStep, step_norm: f64) -> SqpStatus {
        let settings = self.settings;
        self.s.z = step.z;
        self.s.zb = step.zb;
        let (z, zb) = (
            std::mem::take(&mut self.s.z),
            std::mem::take(&mut self.s.zb),
        );
        let k2 = self.kkt_at_x(&z, &zb);
        (self.s.z, self.s.zb) = (z, zb);
        self.kres = k2.res;
        let stalled = elastic_stalled(
            &self.s.elastic_thetas,
            self.s.elastic_run,
            settings.tol_primal,
        );
        if step.elastic && k2.theta1 > settings.tol_primal && (step_norm < 1e-9 || stalled) {
            SqpStatus::LocallyInfeasible
        } else if self.kres.primal <= settings.tol_primal && optimal(&self.kres, settings) {
            SqpStatus::Converged
        } else {
            SqpStatus::LineSearchFailure
        }
    }

    /// Diagnostics at trace level: the largest steps, per variable family, and the rows the
    /// linearisation misses most along the step.
    fn trace_step(&mut self, step: &QpStep) {
        if !tracing::enabled!(tracing::Level::TRACE) {
            return;
        }
        let (p, n, m) = (self.p, self.st.n, self.st.m);
        let mut idx: Vec<usize> = (0..n).collect();
        idx.sort_by(|a, b| step.dx[*b].abs().total_cmp(&step.dx[*a].abs()));
        let top: Vec<String> = idx
            .iter()
            .take(4)
            .map(|&j| format!("{}={:.2e}", p.variable_label(j), step.dx[j]))
            .collect();
        let mut fam: std::collections::BTreeMap<String, f64> = Default::default();
        for j in 0..n {
            let l = p.variable_label(j);
            let e = fam
                .entry(l.split('@').next().unwrap_or("").to_string())
                .or_insert(0.0);
            *e = e.max(step.dx[j].abs());
        }
        let (lo, hi) = p.bounds();
        let xt: Vec<f64> = (0..n)
            .map(|j| (self.s.x[j] + step.dx[j]).clamp(lo[j], hi[j]))
            .collect();
        p.objective_and_rows(&xt, &mut self.trial);
        let mut nl: Vec<(f64, usize)> = (0..m)
            .map(|i| {
                let jd: f64 = self.jac_rows[i].iter().map(|&(c, v)| v * step.dx[c]).sum();
                ((self.trial.rows[i] - self.ev.rows[i] - jd).abs(), i)
            })
            .collect();
        nl.sort_by(|a, b| b.0.total_cmp(&a.0));
        let worst: Vec<String> = nl
            .iter()
            .take(3)
            .map(|&(v, i)| format!("{}={:.2e}", row_label(p, &self.st, i), v))
            .collect();
        tracing::trace!(
            largest = %top.join(", "),
            per_family = %fam.iter().map(|(k, v)| format!("{k}={v:.1e}")).collect::<Vec<_>>().join(" "),
            objective_change = self.trial.objective - self.ev.objective,
            worst_nonlinear_rows = %worst.join(", "),
            "step"
        );
    }

    /// The result: a solve stopped at a limit after feasible points returns the best of them
    /// (near-optimal), with the most violated row at the returned point.
    fn finish(mut self, mut status: SqpStatus) -> SqpResult {
        let settings = self.settings;
        // stopped at a limit, between two iterations (the checks at the loop's top)
        let state = self.undone.take().or_else(|| {
            matches!(status, SqpStatus::IterationLimit | SqpStatus::TimeLimit)
                .then(|| self.paused_state())
        });
        let limit = matches!(
            status,
            SqpStatus::IterationLimit | SqpStatus::TimeLimit | SqpStatus::LineSearchFailure
        ) && settings.near_optimal_window > 0;
        let mut s = self.s;
        if limit || status == SqpStatus::NearOptimal {
            if let Some(b) = s.best.take() {
                status = SqpStatus::NearOptimal;
                s.x = b.x;
                s.z = b.z;
                s.zb = b.zb;
                self.kres = b.kkt;
                self.p.evaluate(&s.x, true, &mut self.ev);
            }
        }
        let (p, st) = (self.p, &self.st);
        violations(st, &self.ev.rows, &mut self.viol);
        let mut worst: Option<WorstRow> = None;
        for (i, &v) in self.viol.iter().enumerate() {
            if v > 0.0 && worst.as_ref().is_none_or(|w| v > w.violation) {
                worst = Some(WorstRow {
                    label: row_label(p, st, i),
                    violation: v,
                });
            }
        }
        let (lo, hi) = p.bounds();
        let (_, bworst, barg) = bound_violation(lo, hi, &s.x);
        if bworst > 0.0 && worst.as_ref().is_none_or(|w| bworst > w.violation) {
            worst = Some(WorstRow {
                label: format!("bound:{}", p.variable_label(barg)),
                violation: bworst,
            });
        }
        SqpResult {
            status,
            objective: self.ev.objective,
            x: s.x,
            z: s.z,
            z_bounds: s.zb,
            iterations: s.iterations,
            qp_iterations: s.qp_iterations,
            kkt: self.kres,
            worst_row: worst,
            qp_vars: self.last_vars,
            qp_rows: self.last_rows,
            solve_time_s: self.t0.elapsed().as_secs_f64(),
            qp_message: self.qp_message,
            log: self.log,
            state,
        }
    }
}
