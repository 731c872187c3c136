//! The ground-truth bench: long-horizon (n = 4) rollouts with the data generator's exact
//! configuration ([`ground_truth_config`]), on a fixed set of training terrains, one job, and
//! what their cycles cost: cycles per second, cycle time quantiles, SQP and interior-point
//! iterations, the near-optimal share, and whether every plan passes the checker.
//!
//! The cycles are the ones `lgrhp dataset generate` solves (warm-started from the plan two
//! cycles back, the `data` preset, cold fallback), not the neighbouring problems of the cycle
//! bench, so this is what the size of a data set is bounded by.

use serde::Serialize;

use lgrhp_ocp::io::CycleStatus;
use lgrhp_sqp::SqpStatus;
use lgrhp_terrain::file::TerrainFile;

pub use crate::dataset::ground_truth_config;
use crate::episode::{Episode, WarmStart};
use crate::metrics::quantile;
use crate::record::CycleRecord;

/// One cycle as the bench sees it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchCycle {
    pub suite: String,
    pub seed: u64,
    pub cycle: usize,
    pub status: CycleStatus,
    /// Wall time of the cycle: every attempt, set-up and solve (s).
    pub compute_s: f64,
    /// SQP iterations of the final attempt.
    pub sqp_iterations: usize,
    /// Interior-point iterations of the final attempt's QPs.
    pub qp_iterations: u64,
    /// Attempts (2 when the warm start failed and the cycle was solved again cold).
    pub attempts: usize,
    /// The plan passes the project's checker (`None`: no plan to check).
    pub check_passes: Option<bool>,
    pub check_violation: Option<f64>,
}

impl BenchCycle {
    pub fn of(suite: &str, seed: u64, c: &CycleRecord) -> Self {
        BenchCycle {
            suite: suite.to_string(),
            seed,
            cycle: c.index,
            status: c.result.status,
            compute_s: c.compute_s,
            sqp_iterations: c.result.iterations,
            qp_iterations: c.result.solver.as_ref().map_or(0, |s| s.qp_iterations),
            attempts: c.attempts.len(),
            check_passes: c.check.as_ref().map(|k| k.passes),
            check_violation: c.check.as_ref().map(|k| k.max_violation),
        }
    }
}

/// What a set of bench cycles cost.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BenchSummary {
    pub cycles: usize,
    /// Cycles that produced a plan (`converged` or `near_optimal`).
    pub succeeded: usize,
    pub converged: usize,
    pub near_optimal: usize,
    /// Share of the cycles that ended `near_optimal`.
    pub near_optimal_share: f64,
    /// Cycles whose plan fails the checker.
    pub check_failures: usize,
    /// Cycles per second of wall time spent in cycles (one job).
    pub cycles_per_s: f64,
    pub total_s: f64,
    pub median_s: f64,
    pub p90_s: f64,
    pub max_s: f64,
    pub median_sqp_iterations: f64,
    pub max_sqp_iterations: usize,
    pub median_qp_iterations: f64,
    /// Cycles that needed a cold fallback.
    pub fallbacks: usize,
}

impl BenchSummary {
    /// `None` for no cycles.
    pub fn of<'a>(cycles: impl IntoIterator<Item = &'a BenchCycle>) -> Option<Self> {
        let cs: Vec<&BenchCycle> = cycles.into_iter().collect();
        if cs.is_empty() {
            return None;
        }
        let times: Vec<f64> = cs.iter().map(|c| c.compute_s).collect();
        let sqp: Vec<f64> = cs.iter().map(|c| c.sqp_iterations as f64).collect();
        let qp: Vec<f64> = cs.iter().map(|c| c.qp_iterations as f64).collect();
        let total: f64 = times.iter().sum();
        let count = |s: SqpStatus| cs.iter().filter(|c| c.status == s).count();
        let converged = count(SqpStatus::Converged);
        let near_optimal = count(SqpStatus::NearOptimal);
        Some(BenchSummary {
            cycles: cs.len(),
            succeeded: converged + near_optimal,
            converged,
            near_optimal,
            near_optimal_share: near_optimal as f64 / cs.len() as f64,
            check_failures: cs.iter().filter(|c| c.check_passes == Some(false)).count(),
            cycles_per_s: if total > 0.0 {
                cs.len() as f64 / total
            } else {
                f64::INFINITY
            },
            total_s: total,
            median_s: quantile(&times, 0.5),
            p90_s: quantile(&times, 0.9),
            max_s: times.iter().copied().fold(0.0, f64::max),
            median_sqp_iterations: quantile(&sqp, 0.5),
            max_sqp_iterations: cs.iter().map(|c| c.sqp_iterations).max().unwrap_or(0),
            median_qp_iterations: quantile(&qp, 0.5),
            fallbacks: cs.iter().filter(|c| c.attempts > 1).count(),
        })
    }
}

/// One terrain of the bench.
pub struct BenchTerrain {
    pub suite: String,
    pub seed: u64,
    pub file: TerrainFile,
    pub cycles: usize,
}

/// Rolls out each terrain in turn (one job) with [`ground_truth_config`] of `lookahead` steps,
/// calling `on_cycle` after every cycle; returns every cycle and the episode records.
/// `warm` replaces the generator's warm start and `settings` overrides fields of its solver
/// preset (to measure others).
pub fn run_ground_truth(
    terrains: &[BenchTerrain],
    lookahead: usize,
    warm: Option<WarmStart>,
    settings: Option<&serde_json::Map<String, serde_json::Value>>,
    mut on_cycle: impl FnMut(&BenchCycle),
) -> Result<(Vec<BenchCycle>, Vec<crate::record::EpisodeRecord>), String> {
    let mut cycles = Vec::new();
    let mut records = Vec::new();
    for t in terrains {
        let mut config = ground_truth_config(lookahead, t.cycles);
        if let Some(w) = warm {
            config.warm_start = w;
        }
        if let Some(over) = settings {
            config
                .settings
                .get_or_insert_with(Default::default)
                .extend(over.clone());
        }
        let mut ep = Episode::new(t.file.clone(), config)
            .map_err(|e| format!("{} seed {}: {e}", t.suite, t.seed))?;
        ep.run(None, |c| {
            let b = BenchCycle::of(&t.suite, t.seed, c);
            on_cycle(&b);
            cycles.push(b);
        })
        .map_err(|e| format!("{} seed {}: {e}", t.suite, t.seed))?;
        records.push(ep.record());
    }
    Ok((cycles, records))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cycle(status: SqpStatus, s: f64, it: usize, check: Option<bool>) -> BenchCycle {
        BenchCycle {
            suite: "cs1".into(),
            seed: 1,
            cycle: 0,
            status: status.into(),
            compute_s: s,
            sqp_iterations: it,
            qp_iterations: 10 * it as u64,
            attempts: 1,
            check_passes: check,
            check_violation: None,
        }
    }

    #[test]
    fn summary_counts_and_quantiles() {
        let cs = [
            cycle(SqpStatus::Converged, 1.0, 5, Some(true)),
            cycle(SqpStatus::Converged, 2.0, 7, Some(true)),
            cycle(SqpStatus::NearOptimal, 3.0, 40, Some(false)),
            cycle(SqpStatus::LocallyInfeasible, 4.0, 9, None),
        ];
        let s = BenchSummary::of(&cs).unwrap();
        assert_eq!(
            (s.cycles, s.succeeded, s.converged, s.near_optimal),
            (4, 3, 2, 1)
        );
        assert_eq!(s.check_failures, 1);
        assert!((s.near_optimal_share - 0.25).abs() < 1e-12);
        assert!((s.total_s - 10.0).abs() < 1e-12);
        assert!((s.cycles_per_s - 0.4).abs() < 1e-12);
        assert_eq!(s.max_s, 4.0);
        assert_eq!(s.max_sqp_iterations, 40);
        assert_eq!(s.median_s, quantile(&[1.0, 2.0, 3.0, 4.0], 0.5));
        assert!(BenchSummary::of(&[]).is_none());
    }

    #[test]
    fn the_config_is_the_data_generators() {
        let c = ground_truth_config(4, 12);
        assert_eq!(c.method, crate::episode::Method::Long { lookahead: 4 });
        assert_eq!(c.preset, "data");
        assert_eq!(c.warm_start, WarmStart::TwoBack);
        assert!(c.cold_fallback);
        assert_eq!(c.cycles, 12);
        let over = c
            .settings
            .as_ref()
            .expect("the ground truth's own settings");
        assert_eq!(
            over.get("nonmonotone_window"),
            Some(&serde_json::json!(crate::dataset::GROUND_TRUTH_WINDOW))
        );
        // the override is a valid solver setting
        let opts = c.solve_options().expect("valid settings");
        assert_eq!(
            opts.settings.nonmonotone_window,
            crate::dataset::GROUND_TRUTH_WINDOW
        );
    }
}
