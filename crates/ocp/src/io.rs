//! The cycle-problem and result formats read and written by `lgrhp solve`
//! (field names are a contract, see `docs/formats.md`).

use serde::{Deserialize, Serialize};

use lgrhp_sqp::SqpStatus;

pub type Vec3 = [f64; 3];

/// Initial centroidal state, world frame, SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateJson {
    pub com: Vec3,
    pub com_vel: Vec3,
    pub ang_mom: Vec3,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeetJson {
    pub left: Vec3,
    pub right: Vec3,
}

/// Targets of the local objective (LG-RHP), world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LocalObjectiveJson {
    pub com: Vec3,
    pub com_vel: Vec3,
    pub ang_mom: Vec3,
    pub landing: Vec3,
    /// Predicted phase durations (pre-swing DS, swing, landing DS).
    pub durations: Vec3,
    /// ε: each duration stays within (1 ± ε)·predicted. Default 0.15 (the authors' code).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slack: Option<f64>,
    /// Also keep each phase within the long horizon's limits (double support 0.05–0.5 s, swing
    /// 0.7–1.2 s), which the authors' LG-RHP dropped. Default false.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phase_limits: Option<bool>,
    /// Terminal viability τ (s), beyond the authors: the last knot's CoM moved on by τ at its
    /// velocity, `c_N + τ ċ_N`, must also satisfy the CoM-in-polytope and CoM-height rows of
    /// both feet, so that the next cycle's first knots (fixed by the state alone) can satisfy
    /// them. Default: none (the authors' formulation).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terminal_viability: Option<f64>,
}

/// One planning cycle. Patches are 4 vertices p1 (x+,y+), p2 (x−,y+), p3 (x−,y−), p4 (x+,y−).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleProblemJson {
    pub left_patch: Vec<Vec<f64>>,
    pub right_patch: Vec<Vec<f64>>,
    pub horizon: Vec<Vec<Vec<f64>>>,
    pub state: StateJson,
    pub feet: FeetJson,
    pub swing: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal: Option<[f64; 2]>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local_objective: Option<LocalObjectiveJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_start: Option<PlanJson>,
}

/// Corner forces of both feet at one knot: front-left, front-right, rear-left, rear-right.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ForcesJson {
    pub left: Vec<Vec3>,
    pub right: Vec<Vec3>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KnotJson {
    pub com: Vec3,
    pub com_vel: Vec3,
    pub ang_mom: Vec3,
    pub forces: ForcesJson,
}

/// A plan: 3n phase durations, n landings, 24n+1 knots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanJson {
    pub durations: Vec<f64>,
    pub landings: Vec<Vec3>,
    pub knots: Vec<KnotJson>,
}

/// KKT residuals of the returned point.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KktJson {
    pub primal: f64,
    pub dual: f64,
    pub complementarity: f64,
}

/// The most violated constraint at the returned point (`family@knot`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorstConstraintJson {
    pub name: String,
    pub violation: f64,
}

/// How a cycle ended: the solver's outcome, or a failure of the planner before any solve.
/// Serialised as one snake_case string (`"converged"`, `"invalid_prediction"`, ...).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CycleStatus {
    Solver(SqpStatus),
    Planner(PlannerFailure),
}

/// A cycle that failed before its solve.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlannerFailure {
    /// The oracle's prediction is finite but no timing can meet it (a phase duration out of
    /// reach): LG-RHP fails at this cycle, as the authors' timing rows were infeasible then.
    InvalidPrediction,
}

impl CycleStatus {
    pub const CONVERGED: CycleStatus = CycleStatus::Solver(SqpStatus::Converged);

    /// A usable plan: converged, or near optimal.
    pub fn is_success(self) -> bool {
        matches!(self, CycleStatus::Solver(s) if s.is_success())
    }

    pub fn as_str(self) -> &'static str {
        match self {
            CycleStatus::Solver(s) => s.as_str(),
            CycleStatus::Planner(PlannerFailure::InvalidPrediction) => "invalid_prediction",
        }
    }
}

impl From<SqpStatus> for CycleStatus {
    fn from(s: SqpStatus) -> Self {
        CycleStatus::Solver(s)
    }
}

impl PartialEq<SqpStatus> for CycleStatus {
    fn eq(&self, other: &SqpStatus) -> bool {
        *self == CycleStatus::Solver(*other)
    }
}

/// Compares with the serialised name, as the JSON contract spells it.
impl PartialEq<&str> for CycleStatus {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

impl std::fmt::Display for CycleStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What `lgrhp solve` prints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleResultJson {
    pub status: CycleStatus,
    pub objective: f64,
    pub iterations: usize,
    pub solve_ms: f64,
    pub plan: PlanJson,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective_terms: Option<ObjectiveTermsJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kkt: Option<KktJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_constraint: Option<WorstConstraintJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverInfoJson>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectiveTermsJson {
    pub running: f64,
    pub goal: f64,
    pub local_objective: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverInfoJson {
    pub name: String,
    pub friction: String,
    /// The friction coefficient planned with, when not the formulation's 0.3.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    pub qp_iterations: u64,
    pub qp_vars: usize,
    pub qp_rows: usize,
    pub nlp_vars: usize,
    pub nlp_rows: usize,
    pub warm_started: bool,
}

impl CycleResultJson {
    /// Whether the plan is usable: `converged`, or `near_optimal` (feasible within the
    /// tolerance, the objective no longer improving: KNITRO's −100, which the authors counted
    /// as a success).
    pub fn succeeded(&self) -> bool {
        self.status.is_success()
    }
}

#[cfg(test)]
mod status_tests {
    use super::*;

    #[test]
    fn cycle_statuses_serialise_as_the_contracts_strings_and_read_back() {
        let all = [
            (CycleStatus::CONVERGED, "converged"),
            (SqpStatus::NearOptimal.into(), "near_optimal"),
            (SqpStatus::LocallyInfeasible.into(), "locally_infeasible"),
            (SqpStatus::IterationLimit.into(), "iteration_limit"),
            (SqpStatus::TimeLimit.into(), "time_limit"),
            (SqpStatus::LineSearchFailure.into(), "line_search_failure"),
            (SqpStatus::QpFailure.into(), "qp_failure"),
            (SqpStatus::Cancelled.into(), "cancelled"),
            (
                CycleStatus::Planner(PlannerFailure::InvalidPrediction),
                "invalid_prediction",
            ),
        ];
        for (status, name) in all {
            let json = serde_json::to_string(&status).unwrap();
            assert_eq!(json, format!("\"{name}\""));
            assert_eq!(status.to_string(), name);
            let back: CycleStatus = serde_json::from_str(&json).unwrap();
            assert_eq!(back, status);
            assert_eq!(
                status.is_success(),
                matches!(name, "converged" | "near_optimal")
            );
        }
        assert!(serde_json::from_str::<CycleStatus>("\"solved\"").is_err());
    }
}
