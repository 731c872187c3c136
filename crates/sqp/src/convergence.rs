//! Convergence tests: KKT residuals, the near-optimal stall test, the elastic stall test.

use crate::structure::{bound_violation, inf_norm, violations, Structure};
use crate::{Cone, Evaluation, KktResiduals, Nlp, SqpSettings};

/// The KKT residuals at a point, and its ℓ1 constraint violation θ.
pub(crate) struct Kkt {
    pub res: KktResiduals,
    pub theta1: f64,
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn kkt<P: Nlp>(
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
    if tracing::enabled!(tracing::Level::TRACE) {
        let (j, v) =
            scratch.iter().enumerate().fold(
                (0, 0.0),
                |a, (j, v)| if v.abs() > a.1 { (j, v.abs()) } else { a },
            );
        tracing::trace!(residual = v, at = %p.variable_label(j), scale, "largest dual residual");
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

/// Consecutive elastic iterations over which a stalled violation means local infeasibility.
pub(crate) const ELASTIC_STALL_WINDOW: usize = 8;

/// Whether the elastic mode has stalled: the price of relaxation at its cap (more than 10
/// consecutive elastic iterations) and the ℓ1 violation, above the tolerance, decreased by less
/// than 1 % over the last [`ELASTIC_STALL_WINDOW`] of them. Such a solve sits at a stationary
/// point of the violation (the CS2 cycles that used to end in a line-search failure or the time
/// limit after tens of identical elastic iterations, docs/solver.md).
pub(crate) fn elastic_stalled(thetas: &[f64], elastic_run: usize, tol_primal: f64) -> bool {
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

/// The near-optimal stop: over the last `near_optimal_window` iterations the best feasible
/// objective (`best_history`, one entry per iteration) fell by less than
/// `near_optimal_decrease · max(1, |f|)` and the dual residual did not improve tenfold either,
/// nor fast enough to reach `tol_dual` within one more window at the same rate (a solve
/// converging normally, or linearly at a fair rate, gets there through iterations of flat
/// objective).
pub(crate) fn objective_stalled(
    best_history: &[f64],
    dual_history: &[f64],
    settings: &SqpSettings,
) -> bool {
    let w = settings.near_optimal_window;
    let h = best_history.len();
    if w == 0 || h <= 2 * w {
        return false;
    }
    let f_then = best_history[h - 1 - w];
    let f_now = best_history[h - 1];
    let min_dual = |r: &[f64]| r.iter().fold(f64::INFINITY, |a, &v| a.min(v));
    let (recent, before) = (
        min_dual(&dual_history[h - w..]),
        min_dual(&dual_history[..h - w]),
    );
    // stalled: not tenfold better over the window, and at that rate not within the tolerance
    // after one more window either (a linear rate of 0.8 per iteration is progress, not a stall)
    let dual_stalled = recent >= 0.1 * before && recent * (recent / before) > settings.tol_dual;
    f_then.is_finite()
        && f_then - f_now <= settings.near_optimal_decrease * f_now.abs().max(1.0)
        && dual_stalled
}

/// Whether `r` meets the dual and complementarity tolerances.
pub(crate) fn optimal(r: &KktResiduals, settings: &SqpSettings) -> bool {
    r.dual <= settings.tol_dual && r.complementarity <= settings.tol_comp
}
