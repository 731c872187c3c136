//! The episode record: one walk, self-contained (terrain, configuration, every cycle's problem and
//! result in the `lgrhp solve` formats), so that any cycle can be fed back to the solver.

use lgrhp_ocp::io::{CycleProblemJson, CycleResultJson, CycleStatus};
use lgrhp_terrain::file::TerrainFile;
use serde::{Deserialize, Serialize};

use crate::episode::EpisodeConfig;

/// Version of the record format (bumped when a field changes meaning).
pub const RECORD_VERSION: u32 = 1;

/// One solver attempt of a cycle (a warm start, then a cold fallback if it failed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AttemptJson {
    /// `two-back`, `shift` or `cold`.
    pub start: String,
    pub status: CycleStatus,
    pub iterations: usize,
    pub solve_ms: f64,
}

/// The independent checker's verdict on a converged plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CheckJson {
    pub passes: bool,
    pub tolerance: f64,
    pub max_violation: f64,
    pub worst: String,
}

/// One cycle of an episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CycleRecord {
    pub index: usize,
    /// The problem exactly as the final attempt solved it (with its warm start, if any).
    pub problem: CycleProblemJson,
    /// The final attempt's result (`solve_ms` is that attempt's own time).
    pub result: CycleResultJson,
    /// Budget (s): the motion duration of the previous cycle's executed step × the budget scale;
    /// null for the unscored cycles 0 and 1.
    pub budget_s: Option<f64>,
    /// Whether the cycle's computation time fits its budget; null for unscored cycles.
    pub online: Option<bool>,
    /// Computation time of the cycle (s): every attempt, problem set-up and solve.
    pub compute_s: f64,
    /// Motion duration (s) of the step this cycle executes (0 if it did not converge).
    pub motion_s: f64,
    pub attempts: Vec<AttemptJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub check: Option<CheckJson>,
    /// LG-RHP: time (s) of the features, the prediction and the local objective (part of
    /// `compute_s`); the prediction itself is in `problem.local_objective`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub predict_s: Option<f64>,
    /// With `rescue`: the cycle was solved ahead by the previous one (its solves are in that
    /// cycle's `compute_s`, its attempts here); omitted when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub planned_ahead: bool,
}

impl CycleRecord {
    /// The cycle produced a plan (`converged` or `near_optimal`): it executes.
    pub fn converged(&self) -> bool {
        self.result.succeeded()
    }

    /// The cycle converged after its first start failed (a cold fallback): more than one of its
    /// own attempts, not counting LG-RHP's look-aheads and rescues (`look-ahead...`, `rescue:`,
    /// `rescue ahead:`), which are other problems.
    pub fn fell_back(&self) -> bool {
        let own = self
            .attempts
            .iter()
            .filter(|a| {
                !(a.start.starts_with("look-ahead")
                    || a.start.starts_with("rescue:")
                    || a.start.starts_with("rescue ahead:"))
            })
            .count();
        self.converged() && own > 1
    }
}

/// Summary of an episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    /// Cycles asked for.
    pub cycles_requested: usize,
    /// Cycles that produced a plan (R_e in the paper's notation): `converged` or `near_optimal`.
    pub converged_cycles: usize,
    /// Of those, the cycles that ended `near_optimal` (feasible, objective stalled).
    #[serde(default)]
    pub near_optimal_cycles: usize,
    /// Every requested cycle converged.
    pub completed: bool,
    /// Index of the cycle that did not converge.
    pub failed_at: Option<usize>,
    /// Status of that cycle.
    pub failure_status: Option<CycleStatus>,
    /// Scored cycles within / over their budget.
    pub online_cycles: usize,
    pub over_budget_cycles: usize,
    /// Cycles whose warm start failed and that a cold start rescued ([`CycleRecord::fell_back`]).
    pub cold_fallbacks: usize,
    /// Converged plans the independent checker rejected.
    pub check_failures: usize,
    /// Sum of computation times (s).
    pub total_compute_s: f64,
    /// Distance walked along x by the CoM (m).
    pub distance_x: f64,
    /// Whether the episode was cancelled before its end.
    #[serde(default)]
    pub cancelled: bool,
}

/// A whole episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRecord {
    pub version: u32,
    pub lgrhp_version: String,
    pub config: EpisodeConfig,
    /// FNV-1a 64 of the canonical JSON of `config` (hex).
    pub config_hash: String,
    pub terrain: TerrainFile,
    pub method: String,
    pub cycles: Vec<CycleRecord>,
    pub summary: EpisodeSummary,
}

/// FNV-1a 64-bit hash, hex: a stable fingerprint (not cryptographic).
pub fn fnv1a_hex(bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// The hash of a configuration (its JSON, fields in declaration order).
pub fn config_hash(config: &EpisodeConfig) -> String {
    let s = serde_json::to_string(config).unwrap_or_default();
    fnv1a_hex(s.as_bytes())
}

impl EpisodeRecord {
    /// Reads a record, with a clear error.
    pub fn read(path: &std::path::Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text)
            .map_err(|e| format!("{}: not an episode record: {e}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv_matches_known_values() {
        // reference values of FNV-1a 64
        assert_eq!(fnv1a_hex(b""), "cbf29ce484222325");
        assert_eq!(fnv1a_hex(b"a"), "af63dc4c8601ec8c");
        assert_eq!(fnv1a_hex(b"foobar"), "85944171f73967e8");
    }
}
