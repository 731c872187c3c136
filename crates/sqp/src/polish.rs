//! The feasibility polish: at a stationary point that is feasible only to within the QPs'
//! accuracy, one step back onto the rows (a projection onto the last step's active set, else
//! the QP with a zero gradient), accepted if the polished point meets every tolerance.

use crate::active_set::{solve_active_qp, ACTIVE_SET_ROUNDS};
use crate::convergence::{kkt, optimal};
use crate::qp_step::{solve_qp, QpContext, QpRequest, QpResult};
use crate::solver::{Solver, MAX_POLISH_ATTEMPTS};
use crate::structure::{jacobian_by_rows, violations};
use crate::{KktResiduals, Nlp, SqpStatus};

impl<P: Nlp> Solver<'_, P> {
    /// Tried a few times per solve at most (in a stalled tail it would double the QP work).
    /// `Some(Converged)` when the polished point passes; a polished point that is feasible and
    /// lowers the merit but whose multipliers no longer fit becomes the current point.
    pub(crate) fn polish(&mut self) -> Option<SqpStatus> {
        let settings = self.settings;
        if !(self.s.have_multipliers
            && optimal(&self.kres, settings)
            && self.kres.primal <= 1e3 * settings.tol_primal
            && self.s.polish_attempts < MAX_POLISH_ATTEMPTS)
        {
            return None;
        }
        self.s.polish_attempts += 1;
        if let Some((xc, res)) = self.polish_on_active_set() {
            tracing::trace!(
                primal = res.primal,
                dual = res.dual,
                "polished on the active set"
            );
            self.s.x = xc;
            std::mem::swap(&mut self.ev, &mut self.trial);
            self.kres = res;
            return Some(SqpStatus::Converged);
        }
        let Solver {
            p,
            st,
            s,
            ev,
            hm,
            jac_rows,
            trial,
            viol,
            scratch,
            ..
        } = self;
        let (p, st) = (*p, &*st);
        let cx = QpContext {
            p,
            st,
            hm: &*hm,
            jac_rows: jac_rows.as_slice(),
            settings,
        };
        let req = QpRequest {
            ev,
            x: &s.x,
            tol: settings.qp_tol,
            elastic_price: None,
            feasibility_only: true,
            trust: None,
        };
        let QpResult::Step(step) = solve_qp(&cx, &req, &mut s.ws) else {
            return None;
        };
        s.qp_iterations += u64::from(step.iterations);
        let (lo, hi) = p.bounds();
        let xc: Vec<f64> = (0..st.n)
            .map(|j| (s.x[j] + step.dx[j]).clamp(lo[j], hi[j]))
            .collect();
        p.evaluate(&xc, true, trial);
        let kc = kkt(p, st, trial, &xc, &s.z, &s.zb, viol, scratch);
        tracing::trace!(primal = kc.res.primal, dual = kc.res.dual, "polished");
        if kc.res.primal <= settings.tol_primal && optimal(&kc.res, settings) {
            self.s.x = xc;
            std::mem::swap(&mut self.ev, &mut self.trial);
            self.kres = kc.res;
            return Some(SqpStatus::Converged);
        }
        // feasible but the old multipliers no longer fit (the polish moved along directions the
        // multipliers were not estimated at): continue from the polished point if it lowers the
        // merit; the QP estimates fresh multipliers there and the test after it may stop
        let phi_x = self.ev.objective + self.s.penalty * self.theta1;
        let phi_c = self.trial.objective + self.s.penalty * kc.theta1;
        if kc.res.primal <= settings.tol_primal && phi_c < phi_x {
            self.s.polish_attempts -= 1;
            self.s.x = xc;
            std::mem::swap(&mut self.ev, &mut self.trial);
            self.kres = kc.res;
            jacobian_by_rows(self.p, &self.ev, &mut self.jac_rows);
            self.hm
                .assemble(self.p, &self.s.x, &self.s.z, self.s.prox, self.st.n);
        }
        None
    }

    /// The projection onto the last step's active set (a linear solve), rows it violates
    /// joining the set for a few rounds: the polished point and its residuals if it passes.
    fn polish_on_active_set(&mut self) -> Option<(Vec<f64>, KktResiduals)> {
        let settings = self.settings;
        if !(settings.active_set_corrections && self.s.iterations < settings.safeguards_from) {
            return None;
        }
        let Solver {
            p,
            st,
            s,
            ev,
            hm,
            jac_rows,
            trial,
            viol,
            scratch,
            ..
        } = self;
        let (p, st) = (*p, &*st);
        let active = s.last_active.as_mut()?;
        let cx = QpContext {
            p,
            st,
            hm: &*hm,
            jac_rows: jac_rows.as_slice(),
            settings,
        };
        let (lo, hi) = p.bounds();
        for _round in 0..ACTIVE_SET_ROUNDS {
            let (dx, it) = solve_active_qp(&cx, &ev.rows, &s.x, active)?;
            s.qp_iterations += u64::from(it);
            let xc: Vec<f64> = (0..st.n)
                .map(|j| (s.x[j] + dx[j]).clamp(lo[j], hi[j]))
                .collect();
            p.evaluate(&xc, true, trial);
            let kc = kkt(p, st, trial, &xc, &s.z, &s.zb, viol, scratch);
            if kc.res.primal <= settings.tol_primal && optimal(&kc.res, settings) {
                return Some((xc, kc.res));
            }
            violations(st, &trial.rows, viol);
            if !active.add_violated(st, viol) {
                return None;
            }
        }
        None
    }
}
