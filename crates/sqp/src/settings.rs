//! Solver settings: one struct, presets and validation.

use serde::{Deserialize, Serialize};

/// Every tunable of the SQP. Start from a preset ([`SqpSettings::realtime`],
/// [`SqpSettings::offline`]) and override fields; [`SqpSettings::validate`] says what is wrong.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SqpSettings {
    /// SQP iterations (QP solves that produce a step) before `IterationLimit`.
    pub max_iterations: usize,
    /// Wall-clock limit in seconds before `TimeLimit` (checked between iterations).
    pub time_limit_s: f64,
    /// Largest row or bound violation accepted at convergence, in the rows' units.
    pub tol_primal: f64,
    /// Relative dual (stationarity) residual accepted at convergence.
    pub tol_dual: f64,
    /// Relative complementarity accepted at convergence.
    pub tol_comp: f64,
    /// Diagonal regularisation added to the Hessian model.
    pub hessian_regularisation: f64,
    /// Multiply the proximal term by 10 after an iteration whose step was cut below 1/2
    /// (the model missed curvature: the next QP then stays closer), halve it after a full
    /// step, never below `hessian_regularisation`.
    pub adaptive_proximal: bool,
    /// With a nonmonotone line search, a full step accepted although the merit rose multiplies
    /// the proximal term by 3 (as a step cut below 1 does): without it, full steps could cycle
    /// between two points with the proximal term at its floor until the iteration limit.
    pub nonmonotone_damping: bool,
    /// When the iterates crawl (a full step at a feasible iterate, dual residual within 10 ×
    /// `tol_dual`, nearly the same as the full step before it), the step is also tried this many
    /// times longer, then the square root of that, and taken if the merit is lower and the
    /// violation no larger. 1 disables it.
    pub crawl_expansion: f64,
    /// Try the problem's correction ([`crate::Nlp::correct`]) of every trial point.
    pub corrections: bool,
    /// After a rejected full step, try one second-order correction (Fletcher): re-solve the
    /// QP with the rows' linearisation shifted by their value at the trial point, which
    /// follows the curvature of the constraints (the bilinear moment rows) that the model lacks.
    pub second_order_correction: bool,
    /// Try the second-order correction and the feasibility polish first as a projection onto
    /// the last QP step's active set (equality rows and active inequalities as equalities, a
    /// few rounds adding the rows the projection violates): one linear solve each instead of a
    /// full interior-point QP. The result passes the same test as the QP's, which remains the
    /// fallback.
    pub active_set_corrections: bool,
    /// Solve each QP step first on the last step's active set (an equality QP, one linear
    /// solve), and take it if it is the QP's solution: every other row and bound holds at it
    /// and every active multiplier has its inequality's sign (a few rounds fixing the set);
    /// otherwise the interior-point QP. Not with a trust region or in elastic mode.
    pub active_set_steps: bool,
    /// After a step the line search cut below 0.1, bound the next steps componentwise by
    /// twice the accepted step (doubling after full steps, dropped after four of them): the
    /// QP then stops proposing long moves along directions where the model is flat.
    pub trust_region: bool,
    /// The second-order correction is tried from this iteration on (0: from the first). From
    /// the first pays on warm starts: the first step of a neighbouring problem is rejected for
    /// the bilinear moment rows' curvature alone, and the corrected step then converges at once
    /// (`cycle/n4/warm` of the cycle bench: 1 iteration instead of 4, docs/solver.md).
    pub second_order_correction_from: usize,
    /// The trust region starts at this iteration (before it, it only slows solves that would
    /// converge anyway in a few iterations).
    pub safeguards_from: usize,
    /// Near-optimal stop: when the best feasible iterate (primal ≤ `tol_primal`) improved by at
    /// most `near_optimal_decrease · max(1, |f|)` over this many iterations while the dual
    /// residual did not improve tenfold, nor fast enough to reach `tol_dual` within one more
    /// window at that rate (checked from iteration 2 × window on), stop with
    /// `NearOptimal` at that iterate; a solve that hits a limit after passing
    /// through feasible points also returns the best of them as `NearOptimal`. 0 disables both.
    pub near_optimal_window: usize,
    /// Relative objective decrease over the window below which progress counts as stalled.
    pub near_optimal_decrease: f64,
    /// Near feasibility (ℓ1 violation below 1 % of `tol_primal` per row), accept steps that
    /// decrease the objective enough and keep the violation that small, whatever the merit.
    pub ftype_steps: bool,
    /// Armijo constant of the merit line search.
    pub armijo: f64,
    /// Step shrink factor of the backtracking line search.
    pub backtrack: f64,
    /// Merit values the line search compares against (1: monotone; more tolerates the
    /// temporary merit increases of full steps near a solution, the Maratos effect).
    pub nonmonotone_window: usize,
    /// Smallest step length tried before the line search gives up.
    pub min_step: f64,
    /// Penalty parameter is kept ≥ `penalty_factor · ‖z‖_∞`.
    pub penalty_factor: f64,
    /// Price of one unit of relaxation in the elastic QP, relative to the penalty parameter.
    pub elastic_price: f64,
    /// In the elastic QP, relax only the rows the current point violates (equality rows with a
    /// nonzero residual, inequality rows below zero) and keep the others hard: d = 0 with each
    /// relaxation at its row's violation is still feasible, and the QP has a relaxation per
    /// violated row instead of one per row (two per equality row): 1 377 instead of 9 511 in the
    /// first QP of a cold 3-step solve on a steep slope, which then takes 2.2–2.5 s instead of
    /// 3.3–4.1 s (docs/solver.md, "A leaner elastic QP"). `false` relaxes every row in the QP
    /// (the `data` preset, so that the shipped data sets and oracles reproduce).
    pub elastic_violated_rows_only: bool,
    /// Leave screenable rows far from active out of the QP.
    pub screening: bool,
    /// Rounds of "add violated screened rows and re-solve" per iteration.
    pub max_screen_rounds: usize,
    /// Clarabel's interior-point iteration limit per QP.
    pub qp_max_iterations: u32,
    /// Clarabel's feasibility and gap tolerances.
    pub qp_tol: f64,
    /// Loosen the QP tolerance far from a solution (to 1 % of the KKT residual, within
    /// [`qp_tol`, 1e-6]).
    pub qp_tol_adaptive: bool,
    /// Clarabel's iterative-refinement steps per linear solve (its default is 10). The QPs
    /// here are well enough conditioned that none are needed: with 0 the SQP iteration counts of
    /// the cycle bench stay the same and a warm n = 1 cycle takes 20 % less time; a QP that
    /// stalls is retried with 5 (see docs/solver.md).
    pub qp_refinement_steps: u32,
    /// The sparse LDLᵀ factorisation inside Clarabel: `faer` (supernodal, the default) or
    /// `qdldl` (Clarabel's own, simplicial).
    pub qp_linear_solver: QpLinearSolver,
    /// Print one line per iteration to stderr.
    pub verbose: bool,
    /// Soft deadline in seconds from the start of the solve (none by default): once the next
    /// iteration would end past it (judged by the last one's duration), a solve that has passed
    /// through a feasible point (primal ≤ `tol_primal`) stops and returns the best of them as
    /// `NearOptimal`; one that has not goes on until `time_limit_s`. An anytime stop for a
    /// cycle with a budget: a feasible plan on time rather than a better one late.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deadline_s: Option<f64>,
    /// Pause in seconds from the start of the call (none by default): a time limit (for the
    /// inner loops too, if sooner than `time_limit_s`) at which the solve stops between two
    /// iterations with `TimeLimit` (or `NearOptimal`, as at any limit) and its state, which
    /// [`crate::resume`] goes on from as if it had not stopped: an iteration the pause cuts
    /// short (a screening round or an active-set step left out, which would make it and what
    /// follows differ from the solve's without the pause) is undone, its time lost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pause_s: Option<f64>,
}

/// Clarabel's direct solver for its KKT systems.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QpLinearSolver {
    /// faer's supernodal LDLᵀ (Clarabel's `faer-sparse` feature), single-threaded.
    Faer,
    /// QDLDL, Clarabel's simplicial LDLᵀ.
    Qdldl,
}

impl QpLinearSolver {
    /// Clarabel's name for it (`direct_solve_method`).
    pub fn clarabel_name(self) -> &'static str {
        match self {
            QpLinearSolver::Faer => "faer",
            QpLinearSolver::Qdldl => "qdldl",
        }
    }
}

impl Default for SqpSettings {
    fn default() -> Self {
        Self::realtime()
    }
}

/// A setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid SQP setting `{field}` = {value}: {reason}")]
pub struct SqpSettingsError {
    pub field: &'static str,
    pub value: String,
    pub reason: &'static str,
}

impl SqpSettings {
    /// For receding-horizon cycles: tolerances tight enough for a plan checked at 1e-6
    /// (rows are in their own units: metres, m/s, newtons), a 10 s time limit.
    pub fn realtime() -> Self {
        SqpSettings {
            max_iterations: 100,
            time_limit_s: 10.0,
            tol_primal: 5e-7,
            tol_dual: 1e-5,
            tol_comp: 1e-5,
            hessian_regularisation: 1e-4,
            adaptive_proximal: true,
            nonmonotone_damping: true,
            crawl_expansion: 16.0,
            corrections: true,
            second_order_correction: true,
            active_set_corrections: true,
            active_set_steps: true,
            trust_region: true,
            second_order_correction_from: 0,
            safeguards_from: 12,
            near_optimal_window: 10,
            near_optimal_decrease: 1e-5,
            ftype_steps: true,
            armijo: 1e-4,
            backtrack: 0.5,
            nonmonotone_window: 1,
            min_step: 1e-6,
            penalty_factor: 2.0,
            elastic_price: 10.0,
            elastic_violated_rows_only: true,
            screening: true,
            max_screen_rounds: 5,
            qp_max_iterations: 100,
            qp_tol: 1e-9,
            qp_refinement_steps: 0,
            qp_tol_adaptive: true,
            qp_linear_solver: QpLinearSolver::Faer,
            verbose: false,
            deadline_s: None,
            pause_s: None,
        }
    }

    /// For data generation and reference solves: tighter dual tolerance, no practical time limit.
    pub fn offline() -> Self {
        SqpSettings {
            max_iterations: 400,
            time_limit_s: 120.0,
            tol_primal: 2e-7,
            qp_tol: 1e-10,
            tol_dual: 1e-7,
            tol_comp: 1e-7,
            near_optimal_window: 20,
            near_optimal_decrease: 1e-6,
            ..Self::realtime()
        }
    }

    /// For data generation: the real-time settings with no practical wall-clock limit (an hour),
    /// so that results are limited by iterations only and do not depend on the machine's load,
    /// and the elastic QP relaxing every row, as when the shipped data sets were generated.
    pub fn data() -> Self {
        SqpSettings {
            time_limit_s: 3600.0,
            elastic_violated_rows_only: false,
            ..Self::realtime()
        }
    }

    /// A preset by name (`realtime`, `offline` or `data`).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "realtime" => Some(Self::realtime()),
            "offline" => Some(Self::offline()),
            "data" => Some(Self::data()),
            _ => None,
        }
    }

    pub fn validate(&self) -> Result<(), SqpSettingsError> {
        fn positive(field: &'static str, v: f64) -> Result<(), SqpSettingsError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SqpSettingsError {
                    field,
                    value: v.to_string(),
                    reason: "must be a finite positive number",
                })
            }
        }
        fn fraction(field: &'static str, v: f64) -> Result<(), SqpSettingsError> {
            if v > 0.0 && v < 1.0 {
                Ok(())
            } else {
                Err(SqpSettingsError {
                    field,
                    value: v.to_string(),
                    reason: "must lie strictly between 0 and 1",
                })
            }
        }
        if self.max_iterations == 0 {
            return Err(SqpSettingsError {
                field: "max_iterations",
                value: "0".into(),
                reason: "must be at least 1",
            });
        }
        positive("time_limit_s", self.time_limit_s)?;
        if let Some(d) = self.pause_s {
            positive("pause_s", d)?;
        }
        if let Some(d) = self.deadline_s {
            positive("deadline_s", d)?;
        }
        positive("tol_primal", self.tol_primal)?;
        positive("tol_dual", self.tol_dual)?;
        positive("tol_comp", self.tol_comp)?;
        positive("qp_tol", self.qp_tol)?;
        positive("near_optimal_decrease", self.near_optimal_decrease)?;
        if !(self.crawl_expansion.is_finite() && self.crawl_expansion >= 1.0) {
            return Err(SqpSettingsError {
                field: "crawl_expansion",
                value: self.crawl_expansion.to_string(),
                reason: "must be a finite number of at least 1",
            });
        }
        if !(self.hessian_regularisation.is_finite() && self.hessian_regularisation >= 0.0) {
            return Err(SqpSettingsError {
                field: "hessian_regularisation",
                value: self.hessian_regularisation.to_string(),
                reason: "must be finite and ≥ 0",
            });
        }
        fraction("armijo", self.armijo)?;
        fraction("backtrack", self.backtrack)?;
        fraction("min_step", self.min_step)?;
        if !(self.penalty_factor.is_finite() && self.penalty_factor >= 1.0) {
            return Err(SqpSettingsError {
                field: "penalty_factor",
                value: self.penalty_factor.to_string(),
                reason: "must be finite and ≥ 1 (the penalty must exceed the multipliers)",
            });
        }
        positive("elastic_price", self.elastic_price)?;
        if self.qp_max_iterations == 0 {
            return Err(SqpSettingsError {
                field: "qp_max_iterations",
                value: "0".into(),
                reason: "must be at least 1",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_differ() {
        SqpSettings::realtime().validate().unwrap();
        SqpSettings::offline().validate().unwrap();
        assert!(SqpSettings::offline().tol_dual < SqpSettings::realtime().tol_dual);
        assert_eq!(SqpSettings::preset("offline"), Some(SqpSettings::offline()));
        assert_eq!(SqpSettings::preset("fast"), None);
    }

    #[test]
    fn validation_names_the_field() {
        let s = SqpSettings {
            tol_dual: f64::NAN,
            ..SqpSettings::realtime()
        };
        let e = s.validate().unwrap_err();
        assert_eq!(e.field, "tol_dual");
        let s = SqpSettings {
            backtrack: 1.0,
            ..SqpSettings::realtime()
        };
        assert_eq!(s.validate().unwrap_err().field, "backtrack");
        let s = SqpSettings {
            max_iterations: 0,
            ..SqpSettings::realtime()
        };
        assert!(s
            .validate()
            .unwrap_err()
            .to_string()
            .contains("max_iterations"));
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let s = SqpSettings {
                deadline_s: Some(bad),
                ..SqpSettings::realtime()
            };
            assert_eq!(s.validate().unwrap_err().field, "deadline_s", "{bad}");
            let s = SqpSettings {
                pause_s: Some(bad),
                ..SqpSettings::realtime()
            };
            assert_eq!(s.validate().unwrap_err().field, "pause_s", "{bad}");
        }
        let s = SqpSettings {
            deadline_s: Some(0.5),
            ..SqpSettings::realtime()
        };
        s.validate().unwrap();
    }

    #[test]
    fn settings_parse_from_partial_json() {
        let s: SqpSettings = serde_json::from_str(r#"{"max_iterations": 7}"#).unwrap();
        assert_eq!(s.max_iterations, 7);
        assert_eq!(s.tol_primal, SqpSettings::realtime().tol_primal);
        assert!(serde_json::from_str::<SqpSettings>(r#"{"max_iteration": 7}"#).is_err());
        let s: SqpSettings = serde_json::from_str(r#"{"qp_linear_solver": "qdldl"}"#).unwrap();
        assert_eq!(s.qp_linear_solver, QpLinearSolver::Qdldl);
        let e = serde_json::from_str::<SqpSettings>(r#"{"qp_linear_solver": "mumps"}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown variant `mumps`"), "{e}");
    }
}
