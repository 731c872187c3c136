//! The paper's statistics (formulation §7) computed from episode records.
//!
//! With `R_e` the converged cycles of episode e, `N` the requested cycles, the scored window
//! `start = 2 … end = N − 1`, `t_r` the computation time and `B_r` the budget of cycle r:
//!
//! - **cycle-wise rates** (Tables I, IV): scored cycles `start … min(R_e, end+1) − 1` are attempted,
//!   each *online* if `t_r ≤ B_r`, else *time out*; an episode that failed inside the window adds one
//!   attempted *fail* cycle. Offline % = 100 − Fail %.
//! - **time against budget** (Table II): mean ± population std of `t_r` and `B_r` over online cycles.
//! - **consecutive online cycles** (Table III), counted from cycle 2: per episode with `R_e ≥ 2`, the
//!   index of the first over-budget scored cycle, else `R_e`, minus 2; mean ± 1.96·std/√|E|.
//! - **episodic success** (Table V): over episodes with `R_e ≥ 2`, *success* if no scored cycle was
//!   over budget and the episode did not fail inside the window, *time out* if some scored cycle was
//!   over budget, else *fail*.
//!
//! Beyond the paper: the convergence rate over every cycle (0 and 1 included), the offline
//! episodic success (every cycle converged, no budget), the checker's verdicts, and quantiles of the
//! computation time.

use lgrhp_sqp::SqpStatus;
use serde::{Deserialize, Serialize};

use crate::record::EpisodeRecord;

/// First scored cycle.
pub const SCORE_START: usize = 2;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    #[serde(deserialize_with = "nan_if_null")]
    pub mean: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub std: f64,
    pub count: usize,
}

fn mean_std(v: &[f64]) -> MeanStd {
    if v.is_empty() {
        return MeanStd {
            mean: f64::NAN,
            std: f64::NAN,
            count: 0,
        };
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    MeanStd {
        mean,
        std: var.sqrt(),
        count: v.len(),
    }
}

/// The q-quantile (linear interpolation) of unsorted values; NaN if empty.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let pos = q.clamp(0.0, 1.0) * (s.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos.fract());
    if i + 1 < s.len() {
        s[i] * (1.0 - f) + s[i + 1] * f
    } else {
        s[i]
    }
}

/// Statistics of one method over a set of episodes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MethodMetrics {
    pub method: String,
    pub episodes: usize,
    /// Requested cycles per episode (the largest over the episodes).
    pub cycles_per_episode: usize,
    // Tables I / IV
    pub attempted: usize,
    pub online: usize,
    pub time_out: usize,
    pub fail: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub online_pct: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub time_out_pct: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub fail_pct: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub offline_pct: f64,
    // Table II
    pub online_compute_s: MeanStd,
    pub online_budget_s: MeanStd,
    // Table III
    #[serde(deserialize_with = "nan_if_null")]
    pub consecutive_online_mean: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub consecutive_online_ci95: f64,
    pub consecutive_online_episodes: usize,
    // Table V
    pub episodic_counted: usize,
    pub episodic_success: usize,
    pub episodic_time_out: usize,
    pub episodic_fail: usize,
    // beyond the paper
    /// Every cycle planned (0 and 1 included): converged / planned.
    pub cycles_planned: usize,
    pub cycles_converged: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub convergence_pct: f64,
    /// Episodes whose every requested cycle converged.
    pub episodes_completed: usize,
    #[serde(deserialize_with = "nan_if_null")]
    pub completed_pct: f64,
    pub cold_fallbacks: usize,
    /// Cycles that ended `near_optimal` (counted in `cycles_converged`).
    #[serde(default)]
    pub near_optimal: usize,
    pub plans_checked: usize,
    pub check_failures: usize,
    /// Computation time of the scored cycles (s).
    #[serde(deserialize_with = "nan_if_null")]
    pub compute_median_s: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub compute_p90_s: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub compute_max_s: f64,
    /// Failures by solver status.
    pub failure_statuses: std::collections::BTreeMap<String, usize>,
    /// Budget sweep, exact from the records (over-budget cycles execute, so a smaller budget
    /// changes which cycles are online, not the walk; except with the anytime stop, see
    /// `budget_sweep_post_hoc`): online % of the attempted cycles with every budget scaled by
    /// s, relative to the budget the episodes ran with.
    #[serde(default)]
    pub budget_sweep: Vec<(f64, f64)>,
    /// The smallest budget scale at which ≥ 95 % of the attempted cycles are online (none if
    /// more than 5 % fail to converge).
    #[serde(default)]
    pub min_budget_scale_95: Option<f64>,
    /// The episodes ran with the anytime stop at the budget (`EpisodeConfig::deadline`) or with
    /// LG-RHP's look-ahead and rescue (`EpisodeConfig::rescue`, whose look-aheads and rescues
    /// begun ahead take shares of the budget): a smaller budget would stop their solves earlier
    /// and change the plans, so the sweep above is only the reading of the recorded times at
    /// each scale, not what that budget gives (`lgrhp eval [--deadline] [--rescue N]
    /// --budget-scale s` measures one scale). Exact at s = 1.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub budget_sweep_post_hoc: bool,
    /// The same statistics over the paper's population: the episodes on terrains the ground
    /// truth crosses, when the suite's manifest names those it does not
    /// (`Manifest::ground_truth_fails`) and some episode ran on one of them; none otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_truth_population: Option<Box<MethodMetrics>>,
}

/// The budget scales of the sweep.
pub const SWEEP_SCALES: [f64; 8] = [1.0, 0.5, 0.25, 0.2, 0.15, 0.1, 0.05, 0.02];

/// Online % at each scale and the smallest scale with `target_pct` online, from the ratios
/// computation / budget of the converged scored cycles and the attempted count.
pub fn budget_sweep(
    ratios: &[f64],
    attempted: usize,
    scales: &[f64],
    target_pct: f64,
) -> (Vec<(f64, f64)>, Option<f64>) {
    let mut r: Vec<f64> = ratios.iter().copied().filter(|x| !x.is_nan()).collect();
    r.sort_by(f64::total_cmp);
    if attempted == 0 {
        return (Vec::new(), None);
    }
    let sweep = scales
        .iter()
        .map(|&s| (s, pct(r.iter().filter(|&&x| x <= s).count(), attempted)))
        .collect();
    let need = (target_pct / 100.0 * attempted as f64).ceil() as usize;
    let min = if attempted == 0 || need > r.len() {
        None
    } else {
        Some(r[need.max(1) - 1])
    };
    (sweep, min)
}

/// NaN (no data) is written as JSON `null`; read it back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

fn pct(a: usize, b: usize) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        100.0 * a as f64 / b as f64
    }
}

/// The statistics of one method's episodes.
pub fn method_metrics(method: &str, records: &[&EpisodeRecord]) -> MethodMetrics {
    let mut m = MethodMetrics {
        method: method.to_string(),
        episodes: records.len(),
        ..Default::default()
    };
    let mut online_t = Vec::new();
    let mut online_b = Vec::new();
    let mut consecutive = Vec::new();
    let mut scored_t = Vec::new();
    let mut ratios = Vec::new();
    for rec in records {
        let n_req = rec.config.cycles;
        m.cycles_per_episode = m.cycles_per_episode.max(n_req);
        let end = n_req.saturating_sub(1);
        let r_e = rec.cycles.iter().take_while(|c| c.converged()).count();
        // cycle-wise
        let mut first_over: Option<usize> = None;
        for c in rec.cycles.iter().take(r_e.min(end + 1)).skip(SCORE_START) {
            m.attempted += 1;
            scored_t.push(c.compute_s);
            let budget = c.budget_s.unwrap_or(f64::INFINITY);
            ratios.push(c.compute_s / budget);
            if c.compute_s <= budget {
                m.online += 1;
                online_t.push(c.compute_s);
                online_b.push(budget);
            } else {
                m.time_out += 1;
                first_over.get_or_insert(c.index);
            }
        }
        let failed_in_window = r_e < n_req && (SCORE_START..=end).contains(&r_e);
        if failed_in_window {
            m.attempted += 1;
            m.fail += 1;
        }
        // consecutive online cycles and episodic success
        if r_e >= SCORE_START {
            let v = first_over.unwrap_or(r_e) - SCORE_START;
            consecutive.push(v as f64);
            m.episodic_counted += 1;
            if first_over.is_some() {
                m.episodic_time_out += 1;
            } else if failed_in_window {
                m.episodic_fail += 1;
            } else {
                m.episodic_success += 1;
            }
        }
        // beyond the paper
        m.cycles_planned += rec.cycles.len();
        m.cycles_converged += rec.cycles.iter().filter(|c| c.converged()).count();
        if rec.summary.completed {
            m.episodes_completed += 1;
        }
        for c in &rec.cycles {
            if c.fell_back() {
                m.cold_fallbacks += 1;
            }
            if c.result.status == SqpStatus::NearOptimal {
                m.near_optimal += 1;
            }
            if let Some(k) = &c.check {
                m.plans_checked += 1;
                if !k.passes {
                    m.check_failures += 1;
                }
            }
            if !c.converged() {
                *m.failure_statuses
                    .entry(c.result.status.to_string())
                    .or_default() += 1;
            }
        }
    }
    m.online_pct = pct(m.online, m.attempted);
    m.time_out_pct = pct(m.time_out, m.attempted);
    m.fail_pct = pct(m.fail, m.attempted);
    m.offline_pct = 100.0 - m.fail_pct;
    m.online_compute_s = mean_std(&online_t);
    m.online_budget_s = mean_std(&online_b);
    let cs = mean_std(&consecutive);
    m.consecutive_online_mean = cs.mean;
    m.consecutive_online_ci95 = if cs.count > 0 {
        1.96 * cs.std / (cs.count as f64).sqrt()
    } else {
        f64::NAN
    };
    m.consecutive_online_episodes = cs.count;
    m.convergence_pct = pct(m.cycles_converged, m.cycles_planned);
    m.completed_pct = pct(m.episodes_completed, m.episodes);
    m.compute_median_s = quantile(&scored_t, 0.5);
    m.compute_p90_s = quantile(&scored_t, 0.9);
    m.compute_max_s = scored_t.iter().copied().fold(f64::NAN, f64::max);
    (m.budget_sweep, m.min_budget_scale_95) =
        budget_sweep(&ratios, m.attempted, &SWEEP_SCALES, 95.0);
    m.budget_sweep_post_hoc = records
        .iter()
        .any(|r| r.config.deadline || r.config.rescue.is_some());
    m
}

#[cfg(test)]
mod sweep_tests {
    use super::budget_sweep;

    #[test]
    fn the_sweep_counts_cycles_within_the_scaled_budget_over_all_attempted() {
        // 10 attempted cycles: 9 converged with these computation/budget ratios, 1 failed
        let ratios = [0.01, 0.02, 0.03, 0.05, 0.08, 0.1, 0.2, 0.5, 1.5];
        let (sweep, min) = budget_sweep(&ratios, 10, &[1.0, 0.1, 0.05, 0.01], 80.0);
        let pct: Vec<f64> = sweep.iter().map(|(_, p)| *p).collect();
        assert_eq!(pct, vec![80.0, 60.0, 40.0, 10.0]);
        // 8 of 10 online needs the 8th smallest ratio
        assert_eq!(min, Some(0.5));
        // 95 % is out of reach with one failure in ten
        assert_eq!(budget_sweep(&ratios, 10, &[1.0], 95.0).1, None);
        // nothing attempted: no scale
        assert_eq!(budget_sweep(&[], 0, &[1.0], 95.0).1, None);
    }

    #[test]
    fn metrics_without_scored_cycles_survive_a_json_round_trip() {
        // NaN (no data) is written as null and must read back as NaN, not fail
        let m = super::method_metrics("none", &[]);
        assert!(m.online_pct.is_nan());
        let text = serde_json::to_string(&m).unwrap();
        let back: super::MethodMetrics = serde_json::from_str(&text).unwrap();
        assert!(back.online_pct.is_nan() && back.online_compute_s.mean.is_nan());
        assert_eq!(back.attempted, 0);
    }
}
