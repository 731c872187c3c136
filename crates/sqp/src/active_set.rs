//! Active-set projections and predicted steps: equality QPs over the constraints a QP step
//! held active, solved with one factorisation instead of an interior-point run.

use crate::qp::{Qp, QpCone, QpOutcome};
use crate::qp_step::{QpContext, QpStep};
use crate::structure::{inf_norm, Structure};
use crate::{Cone, Evaluation, Nlp};

/// Largest row violation below which an active-set correction need only not increase the
/// violation (above it, it must cut it tenfold; see the line search).
pub(crate) const ACTIVE_SET_NEAR_FEASIBLE: f64 = 1e-3;

/// Projections onto a growing active set tried per correction or polish, and equality QPs
/// tried per predicted step.
pub(crate) const ACTIVE_SET_ROUNDS: usize = 3;

/// Equality QPs tried per predicted step ([`predicted_step`]).
const ACTIVE_SET_STEP_ROUNDS: usize = 6;

/// Changes of the set in one round beyond which a predicted step is abandoned.
const ACTIVE_SET_STEP_MAX_CHANGES: usize = 150;

/// Feasibility and multiplier-sign tolerance of a predicted step ([`predicted_step`]).
const ACTIVE_SET_STEP_TOL: f64 = 1e-7;

/// The constraints a QP step held active: inequality rows and bounds whose multiplier exceeds
/// their linearised slack at the step (an interior-point solution's own classification).
#[derive(Clone, Debug)]
pub(crate) struct ActiveSet {
    pub rows: Vec<bool>,
    pub lo: Vec<bool>,
    pub hi: Vec<bool>,
}

impl ActiveSet {
    pub fn of_step<P: Nlp>(cx: &QpContext<P>, ev: &Evaluation, x: &[f64], step: &QpStep) -> Self {
        let (st, (lo, hi)) = (cx.st, cx.p.bounds());
        let n = st.n;
        let rows = (0..st.m)
            .map(|i| {
                st.row_cone[i] == Cone::Nonnegative
                    && step.z[i] > cx.linearised(&ev.rows, i, &step.dx).max(0.0)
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
    pub fn add_violated(&mut self, st: &Structure, viol: &[f64]) -> bool {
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
pub(crate) fn solve_active_qp<P: Nlp>(
    cx: &QpContext<P>,
    rows_at_x: &[f64],
    x: &[f64],
    active: &ActiveSet,
) -> Option<(Vec<f64>, u32)> {
    equality_qp(cx, rows_at_x, x, active, None).map(|s| (s.dx, s.iterations))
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
/// sign convention of [`crate::qp_step::solve_qp`]'s: a row's or an upper bound's multiplier is ≥ 0 at a
/// solution of the inequality QP, a lower bound's ≤ 0 (in `zb`).
fn equality_qp<P: Nlp>(
    cx: &QpContext<P>,
    rows_at_x: &[f64],
    x: &[f64],
    active: &ActiveSet,
    gradient: Option<&[f64]>,
) -> Option<EqualityQpSolution> {
    let (st, hm, (lo, hi)) = (cx.st, cx.hm, cx.p.bounds());
    if !st.soc_blocks.is_empty() {
        return None;
    }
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
            let entries: Vec<(usize, f64)> = cx.jac_rows[i].iter().map(|&(c, v)| (c, -v)).collect();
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
    tracing::trace!(
        iterations = sol.iterations,
        outcome = ?sol.outcome,
        rows,
        kind = if gradient.is_some() { "step" } else { "projection" },
        "equality qp solved"
    );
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
pub(crate) fn predicted_step<P: Nlp>(
    cx: &QpContext<P>,
    ev: &Evaluation,
    x: &[f64],
    active: &mut ActiveSet,
    qp_iterations: &mut u64,
) -> Option<QpStep> {
    let (st, (lo, hi)) = (cx.st, cx.p.bounds());
    let n = st.n;
    let tol = ACTIVE_SET_STEP_TOL.min(10.0 * cx.settings.qp_tol);
    for round in 0..ACTIVE_SET_STEP_ROUNDS {
        if st.cut_at_deadline() {
            return None;
        }
        let sol = equality_qp(cx, &ev.rows, x, active, Some(&ev.gradient))?;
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
                let lin = cx.linearised(&ev.rows, i, &sol.dx);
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
        tracing::trace!(
            round,
            added_rows,
            worst = worst_lin,
            dropped_rows,
            bounds_changed,
            "active-set step round"
        );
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
