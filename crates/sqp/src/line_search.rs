//! Globalisation: a backtracking line search on the ℓ1 exact-penalty merit, with the corrections
//! a rejected full step gets (the problem's own, an active-set projection, the second-order
//! correction QP) and the acceptance tests near a solution (f-type steps, a full step onto a KKT
//! point).

use crate::active_set::{solve_active_qp, ACTIVE_SET_NEAR_FEASIBLE, ACTIVE_SET_ROUNDS};
use crate::convergence::kkt;
use crate::qp_step::{solve_qp, QpContext, QpRequest, QpResult, QpStep};
use crate::solver::Solver;
use crate::structure::{bound_violation, inf_norm, violations, Structure};
use crate::{Cone, Evaluation, Nlp};

/// Where the line search ended.
pub(crate) struct LineSearch {
    pub accepted: bool,
    pub alpha: f64,
    /// The accepted point (or the last trial).
    pub xt: Vec<f64>,
    /// Accepted with a merit above the current point's (only the nonmonotone reference allows
    /// that).
    pub merit_up: bool,
}

/// The merit `f + ν θ` at `pt` (its rows evaluated into `ev`, their violations into `viol`),
/// and the largest violation of a non-equality row or bound.
fn merit<P: Nlp>(
    p: &P,
    st: &Structure,
    penalty: f64,
    pt: &[f64],
    ev: &mut Evaluation,
    viol: &mut Vec<f64>,
) -> (f64, f64) {
    let (lo, hi) = p.bounds();
    p.objective_and_rows(pt, ev);
    violations(st, &ev.rows, viol);
    let (bsum, bworst, _) = bound_violation(lo, hi, pt);
    let ineq = (0..st.m)
        .filter(|&i| st.row_cone[i] != Cone::Zero)
        .fold(bworst, |a, i| a.max(viol[i]));
    (
        ev.objective + penalty * (viol.iter().sum::<f64>() + bsum),
        ineq,
    )
}

/// The Armijo test of one trial step length against the nonmonotone reference `phi0`.
struct Armijo {
    phi0: f64,
    /// the merit's directional derivative along the step
    deriv: f64,
    armijo: f64,
    alpha: f64,
}

impl Armijo {
    fn accepts(&self, phi: f64) -> bool {
        let slack = 1e-12 * self.phi0.abs().max(1.0);
        phi.is_finite() && phi <= self.phi0 + self.armijo * self.alpha * self.deriv.min(0.0) + slack
    }
}

impl<P: Nlp> Solver<'_, P> {
    /// The merit line search along `step` from the current point, whose ℓ1 violation is
    /// `theta`; `qp_tol` is the tolerance of this iteration's QPs (for the correction QP).
    pub(crate) fn line_search(&mut self, step: &QpStep, theta: f64, qp_tol: f64) -> LineSearch {
        let _span = tracing::trace_span!("line_search").entered();
        let (p, settings) = (self.p, self.settings);
        let (n, m) = (self.st.n, self.st.m);
        let (lo, hi) = p.bounds();
        let penalty = self.s.penalty;
        let objective = self.ev.objective;
        let phi_now = objective + penalty * theta;
        // nonmonotone reference: the worst merit of the last few accepted points
        let history = &mut self.s.history;
        history.push((objective, theta));
        if history.len() > settings.nonmonotone_window.max(1) {
            history.remove(0);
        }
        let phi0 = history
            .iter()
            .map(|(f, t)| f + penalty * t)
            .fold(phi_now, f64::max);
        let gd: f64 = self
            .ev
            .gradient
            .iter()
            .zip(&step.dx)
            .map(|(g, d)| g * d)
            .sum();
        let mut test = Armijo {
            phi0,
            deriv: gd - penalty * (theta - step.relaxation).max(0.0),
            armijo: settings.armijo,
            alpha: 1.0,
        };
        let mut xt = vec![0.0; n];
        let mut merit_up = false;
        let mut phi_accepted = f64::INFINITY;
        let accepted = loop {
            let alpha = test.alpha;
            for j in 0..n {
                xt[j] = (self.s.x[j] + alpha * step.dx[j]).clamp(lo[j], hi[j]);
            }
            let (phi, ineq_t) = merit(p, &self.st, penalty, &xt, &mut self.trial, &mut self.viol);
            // near feasibility, an f-type step (a filter method's switching condition): accept a
            // sufficient decrease of f itself while the violation stays tiny, against the
            // Maratos effect that makes the ℓ1 merit reject good steps at a feasible point
            let tiny = (m as f64) * settings.tol_primal * 1e-2;
            let near_feasible = theta <= 1e-2 * settings.tol_primal * (m as f64);
            let ftype = settings.ftype_steps && near_feasible && gd < 0.0 && {
                let theta_t = phi - self.trial.objective;
                let theta_t = if penalty > 0.0 {
                    theta_t / penalty
                } else {
                    0.0
                };
                theta_t <= tiny && self.trial.objective <= objective + settings.armijo * alpha * gd
            };
            if test.accepts(phi) || ftype {
                merit_up = !ftype && phi > phi_now;
                phi_accepted = phi;
                break true;
            }
            if alpha == 1.0 && self.rescue_full_step(step, &mut xt, &test, ineq_t, theta, qp_tol) {
                break true;
            }
            test.alpha *= settings.backtrack;
            if test.alpha < settings.min_step {
                break false;
            }
        };
        if accepted && test.alpha >= 1.0 && phi_accepted.is_finite() && self.crawling(step) {
            self.expand_crawl(step, &mut xt, phi_accepted);
        }
        tracing::trace!(accepted, alpha = test.alpha, "line search done");
        LineSearch {
            accepted,
            alpha: test.alpha,
            xt,
            merit_up,
        }
    }

    /// Whether this full step continues a crawl: the iterate feasible, its dual residual within
    /// 10 × `tol_dual`, the step nearly the last full step ([`is_crawl`]).
    fn crawling(&self, step: &QpStep) -> bool {
        let settings = self.settings;
        settings.crawl_expansion > 1.0
            && !step.elastic
            && self.kres.primal <= settings.tol_primal
            && self.kres.dual <= 10.0 * settings.tol_dual
            && is_crawl(&self.s.last_full_step, &step.dx)
    }

    /// A crawl's step taken `crawl_expansion` times (then its square root) instead of once, if
    /// that lowers the merit below the full step's (`phi1`) and keeps the violation as small:
    /// along a direction the model holds by the proximal term alone each QP step is the
    /// gradient over the proximal weight, and the QP would propose the same step again.
    fn expand_crawl(&mut self, step: &QpStep, xt: &mut [f64], phi1: f64) {
        let (p, settings, penalty) = (self.p, self.settings, self.s.penalty);
        let (lo, hi) = p.bounds();
        let m = self.st.m as f64;
        let tiny = m * settings.tol_primal * 1e-2;
        let theta = |phi: f64, f: f64| {
            if penalty > 0.0 {
                (phi - f) / penalty
            } else {
                0.0
            }
        };
        // `trial` still holds the accepted full step's evaluation
        let theta1 = theta(phi1, self.trial.objective);
        for factor in [settings.crawl_expansion, settings.crawl_expansion.sqrt()] {
            let xe: Vec<f64> = (0..xt.len())
                .map(|j| (self.s.x[j] + factor * step.dx[j]).clamp(lo[j], hi[j]))
                .collect();
            let (phi, ineq) = merit(p, &self.st, penalty, &xe, &mut self.trial, &mut self.viol);
            let th = theta(phi, self.trial.objective);
            if phi < phi1 && th <= theta1.max(tiny) && ineq <= settings.tol_primal {
                tracing::trace!(factor, "crawl step expanded");
                xt.copy_from_slice(&xe);
                return;
            }
        }
    }

    /// The second chances of a rejected full step `xt`: taken as it is if it lands on a KKT
    /// point (with the QP's multipliers: the merit's verdict does not matter at a solution),
    /// else replaced by the problem's own correction of it (e.g. re-integrating the dynamics)
    /// if that passes the test without worsening the inequality rows, else by a second-order
    /// correction. Whether `xt` (updated) is accepted.
    fn rescue_full_step(
        &mut self,
        step: &QpStep,
        xt: &mut [f64],
        test: &Armijo,
        ineq_t: f64,
        theta: f64,
        qp_tol: f64,
    ) -> bool {
        let (p, settings) = (self.p, self.settings);
        let (lo, hi) = p.bounds();
        if self.kres.primal <= 1e3 * settings.tol_primal {
            p.evaluate(xt, true, &mut self.trial);
            let kt = kkt(
                p,
                &self.st,
                &self.trial,
                xt,
                &step.z,
                &step.zb,
                &mut self.viol,
                &mut self.scratch,
            );
            if kt.res.primal <= settings.tol_primal
                && kt.res.dual <= settings.tol_dual
                && kt.res.complementarity <= settings.tol_comp
            {
                return true;
            }
        }
        if settings.corrections {
            let mut xc = xt.to_vec();
            if p.correct(&mut xc) {
                for j in 0..xc.len() {
                    xc[j] = xc[j].clamp(lo[j], hi[j]);
                }
                let penalty = self.s.penalty;
                let (phic, ineq_c) =
                    merit(p, &self.st, penalty, &xc, &mut self.trial, &mut self.viol);
                if test.accepts(phic) && ineq_c <= ineq_t.max(0.1 * settings.tol_primal) {
                    xt.copy_from_slice(&xc);
                    return true;
                }
            }
        }
        settings.second_order_correction
            && self.s.iterations >= settings.second_order_correction_from
            && !step.elastic
            && self.second_order_correction(step, xt, test, theta, qp_tol)
    }

    /// The QP again, its rows' constant term replaced by h(x + d) − J d, so that the corrected
    /// step also cancels the rows' curvature along d; first the cheap form, the smallest step
    /// (in the model's metric) from x + d back onto the linearised equality and active rows (a
    /// linear solve on the step's active set, rows it violates joining the set for a few
    /// rounds). Taken if it passes the full step's Armijo test; whether it did (`xt` updated).
    fn second_order_correction(
        &mut self,
        step: &QpStep,
        xt: &mut [f64],
        test: &Armijo,
        theta: f64,
        qp_tol: f64,
    ) -> bool {
        let (p, settings) = (self.p, self.settings);
        let Solver {
            st,
            s,
            ev,
            trial,
            soc_ev,
            trial_rows,
            hm,
            viol,
            jac_rows,
            kres,
            soc_tries,
            soc_accepted,
            ..
        } = self;
        let st = &*st;
        let (n, m) = (st.n, st.m);
        let (lo, hi) = p.bounds();
        let penalty = s.penalty;
        let cx = QpContext {
            p,
            st,
            hm: &*hm,
            jac_rows: jac_rows.as_slice(),
            settings,
        };
        p.objective_and_rows(xt, trial);
        soc_ev.gradient.copy_from_slice(&ev.gradient);
        soc_ev.objective = ev.objective;
        for i in 0..m {
            let jd: f64 = jac_rows[i].iter().map(|&(c, v)| v * step.dx[c]).sum();
            soc_ev.rows[i] = trial.rows[i] - jd;
        }
        let mut xc = vec![0.0; n];
        let corrections =
            settings.active_set_corrections && s.iterations < settings.safeguards_from;
        if let Some(mut active) = s.last_active.clone().filter(|_| corrections) {
            trial_rows.copy_from_slice(&trial.rows);
            for _round in 0..ACTIVE_SET_ROUNDS {
                let Some((c, it)) = solve_active_qp(&cx, trial_rows, xt, &active) else {
                    break;
                };
                s.qp_iterations += u64::from(it);
                *soc_tries += 1;
                for j in 0..n {
                    xc[j] = (xt[j] + c[j]).clamp(lo[j], hi[j]);
                }
                let (phis, ineq_s) = merit(p, st, penalty, &xc, trial, viol);
                // far from a solution a projection (it ignores the objective and the inactive
                // rows) can pass the merit test with a point the QP's correction would beat:
                // there it is taken only if it cuts the violation of x tenfold; at a nearly
                // feasible x it must only not increase it
                let theta_c = viol.iter().sum::<f64>() + bound_violation(lo, hi, &xc).0;
                tracing::trace!(
                    merit = phis,
                    reference = test.phi0,
                    worst_inequality = ineq_s,
                    violation = theta_c,
                    violation_at_x = theta,
                    "active-set correction"
                );
                let enough = if kres.primal <= ACTIVE_SET_NEAR_FEASIBLE {
                    theta_c <= theta
                } else {
                    theta_c <= 0.1 * theta
                };
                if test.accepts(phis) && (enough || theta_c <= settings.tol_primal) {
                    *soc_accepted += 1;
                    xt.copy_from_slice(&xc);
                    // the rows the correction pinned are active at the new point
                    s.last_active = Some(active);
                    return true;
                }
                if !active.add_violated(st, viol) {
                    break;
                }
            }
        }
        let req = QpRequest {
            ev: soc_ev,
            x: &s.x,
            tol: qp_tol,
            elastic_price: None,
            feasibility_only: false,
            trust: s.trust.radii.as_deref(),
        };
        let QpResult::Step(s2) = solve_qp(&cx, &req, &mut s.ws) else {
            return false;
        };
        s.qp_iterations += u64::from(s2.iterations);
        *soc_tries += 1;
        for j in 0..n {
            xc[j] = (s.x[j] + s2.dx[j]).clamp(lo[j], hi[j]);
        }
        let (phis, _) = merit(p, st, penalty, &xc, trial, viol);
        if test.accepts(phis) {
            *soc_accepted += 1;
            xt.copy_from_slice(&xc);
            return true;
        }
        false
    }
}

/// Two consecutive full steps at feasible points that are nearly the same (cosine ≥ 0.9, the
/// second at least 0.8 of the first, ∞-norm): the iterates crawl along a direction the model
/// holds by the proximal term alone, each step the gradient over the proximal weight.
fn is_crawl(prev: &[f64], dx: &[f64]) -> bool {
    if prev.len() != dx.len() || dx.is_empty() {
        return false;
    }
    let dot: f64 = prev.iter().zip(dx).map(|(a, b)| a * b).sum();
    let (n0, n1) = (
        prev.iter().map(|v| v * v).sum::<f64>().sqrt(),
        dx.iter().map(|v| v * v).sum::<f64>().sqrt(),
    );
    let (i0, i1) = (inf_norm(prev), inf_norm(dx));
    n0 > 0.0 && n1 > 0.0 && dot >= 0.9 * n0 * n1 && i1 >= 0.8 * i0
}
