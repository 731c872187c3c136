//! How a solve ended, and what it returns.

use serde::{Deserialize, Serialize};

use crate::{SqpSettingsError, SqpState};

/// How a solve ended. Every variant is an outcome, not an error. Serialised (results, records,
/// server messages) as its snake_case name, [`SqpStatus::as_str`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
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
    /// The caller's cancel flag was set ([`crate::solve_cancellable`]).
    Cancelled,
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
            SqpStatus::Cancelled => "cancelled",
        }
    }
}

impl std::fmt::Display for SqpStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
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

#[derive(Debug, thiserror::Error)]
pub enum SqpError {
    #[error(transparent)]
    Settings(#[from] SqpSettingsError),
    #[error("problem is inconsistent: {0}")]
    Problem(String),
}
