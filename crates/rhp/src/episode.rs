//! The receding-horizon loop (formulation §4), one cycle at a time.

use std::str::FromStr;
use std::time::Instant;

use lgrhp_ocp::check::check_plan_with_mu;
use lgrhp_ocp::io::{
    CycleProblemJson, CycleResultJson, CycleStatus, LocalObjectiveJson, PlanJson, PlannerFailure,
};
use lgrhp_ocp::spec::MAX_HORIZON;
use lgrhp_ocp::warm::{concat_plans, first_steps, guide_plan, shift_plan, step_of, translate_plan};
use lgrhp_ocp::{resume_problem, solve_problem, FrictionModel, SolveOptions};
use lgrhp_sqp::{Cancel, SqpSettings, SqpStatus};
use lgrhp_terrain::file::{Terrain, TerrainFile};
use serde::{Deserialize, Serialize};

use crate::features::{features, local_objective, PredictionError, INPUT_DIM, OUTPUT_DIM};
use crate::record::*;
use crate::state::{step_duration, RobotState};

/// Most cycles one episode may ask for.
pub const MAX_CYCLES: usize = 1000;
/// Tolerance of the independent checker run on every converged plan.
pub const CHECK_TOL: f64 = 1e-6;

/// How each cycle is planned.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum Method {
    /// The long-horizon baseline: an n-step TO with the goal cost (n = 1 is "no guidance").
    Long { lookahead: usize },
    /// LG-RHP: a 1-step TO pulled towards the oracle's local objective, each phase duration
    /// within (1 ± slack) of the predicted one (`None`: the paper's value for the terrain, see
    /// [`default_slack`]). `oracle` names the model (its directory as given, or `default`); the
    /// loaded network is passed to [`Episode::with_oracle`].
    LgRhp {
        oracle: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        slack: Option<f64>,
    },
}

/// Slack ε on moderate terrain (the paper's value).
pub const SLACK_MODERATE: f64 = 0.6;
/// With `rescue`: the share of a cycle's budget the look-ahead's solve may take.
pub const LOOK_AHEAD_SHARE: f64 = 0.25;
/// With `rescue`: the start (in a cycle's attempts) of the cycle after a rescued one, guided by
/// and warm-started from the rescue plan's second step.
pub const RESCUE_STEP: &str = "rescue's step 2";
/// With `rescue`: what the look-ahead two cycles ahead and the rescue it begins leave of a
/// cycle's time (s): the rescue's solve pauses there (`SqpSettings::pause_s`: between two
/// iterations, one it cuts short undone), and may run past it by about one QP (up to 0.21 s
/// measured on the CS2 terrains, where a cold n = 3 QP takes 0.2–0.3 s; docs/oracle.md).
pub const RESCUE_AHEAD_MARGIN_S: f64 = 0.3;
/// With `rescue`: the least time (s) left in a cycle's budget for it to look two cycles ahead.
pub const RESCUE_AHEAD_MIN_S: f64 = 0.1;

/// Slack ε on large slopes (the paper's value, and the one the authors' code hard-coded).
pub const SLACK_LARGE_SLOPE: f64 = 0.15;
/// A terrain with a contact patch steeper than this (rad, 15°) counts as a large slope for the
/// default slack (moderate patches are tilted at most 0.2 rad about one axis).
pub const LARGE_SLOPE_THRESHOLD: f64 = 0.2618;

/// LG-RHP's nonmonotone line-search window ([`lgrhp_sqp::SqpSettings::nonmonotone_window`]) on a
/// large-slope terrain (the rule of [`default_slack`]), unless the episode's settings give one:
/// chosen on the CS2 training terrains (docs/solver.md, "Known limits"). Method long and the
/// rescues on large slopes keep the preset's.
pub const LG_RHP_WINDOW_LARGE_SLOPE: usize = 8;

/// The nonmonotone window of LG-RHP's rescues (long n-step solves) on moderate terrain, unless
/// the episode's settings give one: with the monotone merit, rescues on CS1 training terrains
/// stalled near feasibility (`near_optimal` after 23–33 iterations); with 8, as for the ground
/// truth ([`crate::dataset::GROUND_TRUTH_WINDOW`]), they converge. On large slopes the cold
/// n = 3 rescues keep the preset's (one took 24 iterations instead of 21 and ran out of time;
/// journal 2026-12-22-tail).
pub const LG_RHP_RESCUE_WINDOW: usize = 8;

/// Largest `warm_max_iterations` accepted.
pub const MAX_WARM_ITERATIONS: usize = 1000;

/// lgrhp's LG-RHP (the default of `lgrhp episode`/`eval`, the server and the web UI; beyond the
/// authors): the terminal viability time τ (s), ≈ 1/ω, the capture point's time constant, and
/// measured best on the CS1/CS2 training terrains (docs/oracle.md).
pub const DEFAULT_VIABILITY_S: f64 = 0.28;

/// lgrhp's LG-RHP: the rescue's horizon on a terrain ([`EpisodeConfig::rescue_auto`]): 3 steps
/// if a patch is steeper than 15° (the cycle after a rescue then follows its second step), else 2
/// (on the CS1 test terrains 3 steps made 5 of 560 scored cycles late, 2 none; docs/oracle.md).
pub fn default_rescue(t: &Terrain) -> usize {
    if t.max_slope() > LARGE_SLOPE_THRESHOLD {
        3
    } else {
        2
    }
}

/// Which LG-RHP: lgrhp's (the default: terminal viability [`DEFAULT_VIABILITY_S`], the phase
/// limits, and the look-ahead rescue with the horizon [`default_rescue`] chooses), or the authors'
/// as published (`authors`: none of the three), with each of the three overridable. Parsed by the
/// CLI (`--authors`, `--viability TAU|0`, `--phase-limits`/`--no-phase-limits`, `--rescue N|0`)
/// and the server's episode requests alike; 0 turns that option off.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LgRhpVariant {
    /// The authors' LG-RHP: no viability rows, no phase limits, no rescue, unless given below.
    pub authors: bool,
    pub phase_limits: Option<bool>,
    /// τ (s); `Some(0.0)`: none.
    pub viability: Option<f64>,
    /// The rescue's horizon; `Some(0)`: none.
    pub rescue: Option<usize>,
}

impl LgRhpVariant {
    /// Sets `config`'s LG-RHP options (an LG-RHP method only: a long horizon's configuration is
    /// left as it is, so its hash is unchanged).
    pub fn apply(&self, config: &mut EpisodeConfig) {
        if !matches!(config.method, Method::LgRhp { .. }) {
            return;
        }
        let ours = !self.authors;
        config.phase_limits = self.phase_limits.unwrap_or(ours);
        config.viability = match self.viability {
            Some(0.0) => None,
            Some(t) => Some(t),
            None => ours.then_some(DEFAULT_VIABILITY_S),
        };
        (config.rescue, config.rescue_auto) = match self.rescue {
            Some(0) => (None, false),
            Some(k) => (Some(k), false),
            None => (None, ours),
        };
    }
}

/// The paper's slack for a terrain: 0.15 if a patch is steeper than 15°, else 0.6.
pub fn default_slack(t: &Terrain) -> f64 {
    if t.max_slope() > LARGE_SLOPE_THRESHOLD {
        SLACK_LARGE_SLOPE
    } else {
        SLACK_MODERATE
    }
}

/// What LG-RHP needs from an oracle: 85 features in, 14 outputs out (formulation §5).
pub trait Predictor: Send + Sync {
    fn predict(&self, x: &[f64; INPUT_DIM]) -> Result<[f64; OUTPUT_DIM], String>;

    /// The prediction for a cycle of an episode on a terrain with these contact patches:
    /// [`Predictor::predict`] unless the predictor chooses by terrain ([`BySlope`]).
    fn predict_on(
        &self,
        x: &[f64; INPUT_DIM],
        _patches: &[lgrhp_terrain::Patch],
    ) -> Result<[f64; OUTPUT_DIM], String> {
        self.predict(x)
    }
}

/// Two oracles and an automatic choice between them by terrain: `large` on a terrain with a
/// contact patch steeper than [`LARGE_SLOPE_THRESHOLD`] (15°, the rule of [`default_slack`]), else
/// `moderate`, for every cycle of the episode. (Choosing cycle by cycle, by the 4 patches the
/// features preview, did worse on CS2: 6 of 20 episodes against 13, since the large-slope oracle
/// was trained on whole large-slope episodes, their first cycles included; docs/oracle.md.)
/// The shipped default is one when `oracles/large-slope` exists beside `oracles/default`
/// ([`load_default_oracle`]).
pub struct BySlope {
    pub moderate: std::sync::Arc<dyn Predictor>,
    pub large: std::sync::Arc<dyn Predictor>,
}

impl Predictor for BySlope {
    fn predict(&self, x: &[f64; INPUT_DIM]) -> Result<[f64; OUTPUT_DIM], String> {
        self.moderate.predict(x)
    }

    fn predict_on(
        &self,
        x: &[f64; INPUT_DIM],
        patches: &[lgrhp_terrain::Patch],
    ) -> Result<[f64; OUTPUT_DIM], String> {
        if patches.iter().any(|p| p.slope() > LARGE_SLOPE_THRESHOLD) {
            self.large.predict_on(x, patches)
        } else {
            self.moderate.predict_on(x, patches)
        }
    }
}

/// The directory name, beside the default oracle, of the large-slope oracle [`load_default_oracle`]
/// pairs it with.
pub const LARGE_SLOPE_ORACLE: &str = "large-slope";

/// The directory name, beside the default oracle, of the second moderate-terrain oracle
/// [`load_default_oracle`] averages it with ([`Ensemble`]): an oracle trained on fresh ground
/// truth of the current solver (CS1 training shard 0); the pair was chosen on training terrains
/// none of the two saw as ground truth, against either alone (docs/oracle.md, "The default oracle
/// on moderate terrain: an ensemble chosen on validation terrains").
pub const MODERATE_COMPANION_ORACLE: &str = "cs1-shard0";

/// The oracle in `dir`, or an error naming the directory.
fn load_oracle_dir(dir: &std::path::Path) -> Result<std::sync::Arc<dyn Predictor>, String> {
    let o = lgrhp_oracle::Oracle::load(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    Ok(std::sync::Arc::new(o))
}

/// The default oracle of `dir` (`oracles/default`). On moderate terrain: that oracle, averaged
/// with [`MODERATE_COMPANION_ORACLE`] when a directory of that name with a `config.json` sits
/// beside it. When a [`LARGE_SLOPE_ORACLE`] directory sits beside it too, [`BySlope`] chooses
/// between the moderate one and it by terrain. A companion that is there but does not load is an
/// error naming it, never a silent fallback.
pub fn load_default_oracle(dir: &std::path::Path) -> Result<std::sync::Arc<dyn Predictor>, String> {
    let beside = |name: &str| {
        dir.parent()
            .map(|p| p.join(name))
            .filter(|d| d.join("config.json").is_file())
    };
    let mut moderate = load_oracle_dir(dir)?;
    if let Some(d) = beside(MODERATE_COMPANION_ORACLE) {
        moderate = std::sync::Arc::new(Ensemble(vec![moderate, load_oracle_dir(&d)?]));
    }
    match beside(LARGE_SLOPE_ORACLE) {
        None => Ok(moderate),
        Some(d) => Ok(std::sync::Arc::new(BySlope {
            moderate,
            large: load_oracle_dir(&d)?,
        })),
    }
}

impl Predictor for lgrhp_oracle::Oracle {
    fn predict(&self, x: &[f64; INPUT_DIM]) -> Result<[f64; OUTPUT_DIM], String> {
        lgrhp_oracle::Oracle::predict(self, x).map_err(|e| e.to_string())
    }
}

/// Several oracles, their predictions averaged (variance reduction: oracles trained on the same
/// data from different seeds or incremental iterations disagree in the closed loop).
pub struct Ensemble(pub Vec<std::sync::Arc<dyn Predictor>>);

impl Predictor for Ensemble {
    fn predict(&self, x: &[f64; INPUT_DIM]) -> Result<[f64; OUTPUT_DIM], String> {
        if self.0.is_empty() {
            return Err("an ensemble needs at least one oracle".into());
        }
        let mut y = [0.0; OUTPUT_DIM];
        for o in &self.0 {
            for (a, b) in y.iter_mut().zip(o.predict(x)?) {
                *a += b;
            }
        }
        let n = self.0.len() as f64;
        Ok(y.map(|v| v / n))
    }
}

impl Method {
    /// Short name used in reports and file names, e.g. `long-n2`.
    pub fn name(&self) -> String {
        match self {
            Method::Long { lookahead } => format!("long-n{lookahead}"),
            Method::LgRhp { .. } => "lg-rhp".to_string(),
        }
    }

    /// Steps planned per cycle.
    pub fn lookahead(&self) -> usize {
        match self {
            Method::Long { lookahead } => *lookahead,
            Method::LgRhp { .. } => 1,
        }
    }
}

/// Where the solver of a cycle starts from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WarmStart {
    /// The plan of cycle r−2 (same swing foot) translated by how far the CoM moved since: the
    /// authors' warm start (formulation §1.8); cycles 0 and 1 start cold.
    TwoBack,
    /// The plan of cycle r−1 advanced by one step ([`shift_plan`]); horizons of 1 step use
    /// `two-back`; cycle 0 starts cold.
    Shift,
    /// Every cycle from the deterministic cold guess.
    Cold,
    /// LG-RHP: the `two-back` plan bent to start at the current state and end at the local
    /// objective, with the predicted landing and durations ([`guide_plan`]); other methods
    /// use `two-back`.
    Guided,
}

impl WarmStart {
    /// The default of a method when none is asked for: [`WarmStart::Guided`] for LG-RHP
    /// (the same outcomes as `two-back` on the shipped suites, median solve 15–27 % shorter:
    /// docs/oracle.md), [`WarmStart::TwoBack`] (the authors') for the long horizons.
    pub fn default_for(method: &Method) -> Self {
        match method {
            Method::LgRhp { .. } => WarmStart::Guided,
            Method::Long { .. } => WarmStart::TwoBack,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            WarmStart::TwoBack => "two-back",
            WarmStart::Shift => "shift",
            WarmStart::Cold => "cold",
            WarmStart::Guided => "guided",
        }
    }
}

impl FromStr for WarmStart {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "two-back" => Ok(WarmStart::TwoBack),
            "shift" => Ok(WarmStart::Shift),
            "cold" => Ok(WarmStart::Cold),
            "guided" => Ok(WarmStart::Guided),
            _ => Err(format!(
                "unknown warm start `{s}` (two-back, shift, guided or cold)"
            )),
        }
    }
}

fn default_scale() -> f64 {
    1.0
}
fn default_true() -> bool {
    true
}
fn default_preset() -> String {
    "realtime".into()
}
fn default_friction() -> String {
    "pyramid".into()
}

/// Everything that defines an episode besides its terrain (hashed into the record).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeConfig {
    pub method: Method,
    /// Cycles to plan (the episode stops earlier at a cycle that does not converge).
    pub cycles: usize,
    /// Budget of cycle r = motion duration of cycle r−1 × this.
    #[serde(default = "default_scale")]
    pub budget_scale: f64,
    pub warm_start: WarmStart,
    /// Re-solve a cycle from the cold guess when its warm-started solve fails (the time of both
    /// solves counts against the budget).
    #[serde(default = "default_true")]
    pub cold_fallback: bool,
    /// `pyramid` (the authors' outer pyramid), `inscribed` (the pyramid inside the cone) or `cone`.
    #[serde(default = "default_friction")]
    pub friction: String,
    /// The friction coefficient to plan with, below the formulation's 0.3 a safety margin on the
    /// terrain's (`lgrhp episode --mu`); every plan is checked with it. Omitted from the JSON
    /// when none (0.3), so older configurations keep their hash.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mu: Option<f64>,
    /// Solver preset: `realtime` or `offline`.
    #[serde(default = "default_preset")]
    pub preset: String,
    /// LG-RHP: keep every phase within the long horizon's duration limits as well as within
    /// the slack band (the authors' LG-RHP dropped the limits). Omitted from the JSON when
    /// false, so older configurations keep their hash.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub phase_limits: bool,
    /// LG-RHP: terminal viability rows with this τ (s), beyond the authors (see
    /// `LocalObjectiveJson::terminal_viability`). Omitted from the JSON when none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub viability: Option<f64>,
    /// Solver settings over the preset: a JSON object of `SqpSettings` fields (e.g.
    /// `{"max_iterations": 50}`), each replacing the preset's value. Omitted from the JSON when
    /// none, so older configurations keep their hash.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub settings: Option<serde_json::Map<String, serde_json::Value>>,
    /// LG-RHP, beyond the authors: look one cycle ahead, and rescue dead ends with the long
    /// horizon of this many steps. After a cycle converges, the next cycle's problem (from the
    /// state its plan ends in, with the oracle's objective for it) is solved at once; if that
    /// fails, the cycle is planned again with the long horizon, whose later steps prove a next
    /// step exists, and its first step executes instead. A next cycle solved ahead is not solved
    /// again (its time counted in the cycle that solved it: `planned_ahead` in its record).
    /// With 3 or more steps, the cycle after a rescued one is guided by the rescue plan's second
    /// step instead of the oracle ([`RESCUE_STEP`]: its end state, landing and durations as the
    /// local objective, no viability rows, warm-started from it, within a quarter of the budget).
    /// When the look-ahead succeeds and the cycle's time leaves more than
    /// [`RESCUE_AHEAD_MIN_S`] (to [`RESCUE_AHEAD_MARGIN_S`] before its end), the cycle after
    /// the next is solved too, from the next one's plan (the next cycle's look-ahead, not solved
    /// again), and if it fails the next cycle's rescue begins at once, paused at that margin
    /// and continued by the next cycle: the long horizon then has two cycles' time.
    /// Omitted from the JSON when none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rescue: Option<usize>,
    /// LG-RHP with no `rescue` given: the rescue with the horizon [`default_rescue`] chooses for
    /// the episode's terrain (the episode's own configuration, in its record, then names it in
    /// `rescue`). Omitted from the JSON when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub rescue_auto: bool,
    /// Beyond the authors: an anytime stop at the budget. A scored cycle's solves get the
    /// solver's soft deadline (`SqpSettings::deadline_s`) at the end of the cycle's budget,
    /// counted from the cycle's start (the prediction and earlier attempts included): a solve
    /// still iterating then returns its best feasible point (`near_optimal`) instead of a
    /// better one late; one without a feasible point goes on (and the cycle is late). Omitted
    /// from the JSON when false, so older configurations keep their hash.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub deadline: bool,
    /// SQP iteration limit of a warm-started attempt that a cold fallback follows (below the
    /// preset's): a warm start still iterating then is given up for the cold start sooner. The
    /// ground truth's ([`crate::dataset::ground_truth_config`]). Omitted from the JSON when
    /// none, so older configurations keep their hash.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warm_max_iterations: Option<usize>,
    /// With a nonmonotone line search (`nonmonotone_window` > 1 in `settings`): when every
    /// attempt of a cycle ends at an iteration limit or a line-search failure, one more cold
    /// attempt with the monotone line search (start `cold-monotone`). The nonmonotone search
    /// that unsticks warm starts can wander from a cold guess that the monotone one solves
    /// (CS2 1019's cycle 0: 100 iterations at a primal violation of 0.3, against converged in
    /// 11). The ground truth's ([`crate::dataset::ground_truth_config`]). Omitted from the JSON
    /// when false.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub monotone_retry: bool,
}

/// The start name of the monotone retry ([`EpisodeConfig::monotone_retry`]).
pub const COLD_MONOTONE: &str = "cold-monotone";

impl EpisodeConfig {
    /// The defaults for a long-horizon episode.
    pub fn long(lookahead: usize, cycles: usize) -> Self {
        EpisodeConfig {
            method: Method::Long { lookahead },
            cycles,
            budget_scale: 1.0,
            warm_start: WarmStart::TwoBack,
            cold_fallback: true,
            friction: default_friction(),
            mu: None,
            preset: default_preset(),
            phase_limits: false,
            viability: None,
            settings: None,
            rescue: None,
            rescue_auto: false,
            deadline: false,
            warm_max_iterations: None,
            monotone_retry: false,
        }
    }

    pub(crate) fn solve_options(&self) -> Result<SolveOptions, EpisodeError> {
        let friction = FrictionModel::from_str(&self.friction)
            .map_err(|e| EpisodeError::Config(format!("friction: {e}")))?;
        let settings = SqpSettings::preset(&self.preset).ok_or_else(|| {
            EpisodeError::Config(format!(
                "preset: unknown solver preset `{}` (realtime, offline or data)",
                self.preset
            ))
        })?;
        let settings = match &self.settings {
            None => settings,
            Some(over) => {
                let mut v = serde_json::to_value(&settings)
                    .map_err(|e| EpisodeError::Config(format!("settings: {e}")))?;
                if let Some(obj) = v.as_object_mut() {
                    obj.extend(over.clone());
                }
                let s: SqpSettings = serde_json::from_value(v)
                    .map_err(|e| EpisodeError::Config(format!("settings: {e}")))?;
                s.validate()
                    .map_err(|e| EpisodeError::Config(format!("settings: {e}")))?;
                s
            }
        };
        if let Some(mu) = self.mu {
            if !(mu.is_finite() && mu > 0.0 && mu <= 1.0) {
                return Err(EpisodeError::Config(format!(
                    "mu: {mu} is not a friction coefficient in (0, 1]"
                )));
            }
        }
        Ok(SolveOptions {
            friction,
            settings,
            exact_hessian: false,
            cancel: None,
            mu: self.mu,
        })
    }

    /// Checks the ranges; the terrain's length is checked by [`Episode::new`].
    pub fn validate(&self) -> Result<(), EpisodeError> {
        let bad = |m: String| Err(EpisodeError::Config(m));
        let n = self.method.lookahead();
        if n == 0 || n > MAX_HORIZON {
            return bad(format!("lookahead: {n} steps is outside 1..={MAX_HORIZON}"));
        }
        if self.cycles == 0 || self.cycles > MAX_CYCLES {
            return bad(format!(
                "cycles: {} is outside 1..={MAX_CYCLES}",
                self.cycles
            ));
        }
        if let Method::LgRhp {
            slack: Some(slack), ..
        } = &self.method
        {
            if !(slack.is_finite() && *slack > 0.0 && *slack < 1.0) {
                return bad(format!("slack: {slack} is outside (0, 1)"));
            }
        }
        if self.rescue_auto && !matches!(self.method, Method::LgRhp { .. }) {
            return bad("rescue_auto: only LG-RHP looks ahead and rescues (method long plans its own horizon)".into());
        }
        if let Some(k) = self.warm_max_iterations {
            if !(1..=MAX_WARM_ITERATIONS).contains(&k) {
                return bad(format!(
                    "warm_max_iterations: {k} is outside 1..={MAX_WARM_ITERATIONS}"
                ));
            }
        }
        if let Some(k) = self.rescue {
            if !matches!(self.method, Method::LgRhp { .. }) {
                return bad("rescue: only LG-RHP looks ahead and rescues (method long plans its own horizon)".into());
            }
            if !(2..=MAX_HORIZON).contains(&k) {
                return bad(format!(
                    "rescue: a {k}-step horizon is outside 2..={MAX_HORIZON}"
                ));
            }
        }
        if !(self.budget_scale.is_finite() && self.budget_scale > 0.0) {
            return bad(format!(
                "budget_scale: {} must be a positive finite number",
                self.budget_scale
            ));
        }
        self.solve_options().map(|_| ())
    }
}

/// Why an episode cannot start.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EpisodeError {
    #[error("terrain: {0}")]
    Terrain(String),
    #[error("{0}")]
    Config(String),
    /// A cycle problem the solver rejected as malformed (a bug or a terrain the validation missed).
    #[error("cycle {cycle}: {message}")]
    Problem { cycle: usize, message: String },
}

/// `opts` with the solver's soft deadline at `deadline` (at least 1 ms away: a solve that
/// starts late still returns its first feasible point); `opts` as they are without one.
fn with_deadline(
    opts: &SolveOptions,
    deadline: Option<Instant>,
) -> std::borrow::Cow<'_, SolveOptions> {
    match deadline {
        None => std::borrow::Cow::Borrowed(opts),
        Some(d) => {
            let mut o = opts.clone();
            let left = d.saturating_duration_since(Instant::now()).as_secs_f64();
            o.settings.deadline_s = Some(left.max(1e-3));
            std::borrow::Cow::Owned(o)
        }
    }
}

/// A receding-horizon episode in progress.
pub struct Episode {
    file: TerrainFile,
    terrain: Terrain,
    config: EpisodeConfig,
    opts: SolveOptions,
    /// The long horizon's options for LG-RHP's rescues (`opts` without LG-RHP's own defaults).
    rescue_opts: SolveOptions,
    state: RobotState,
    /// CoM at the start of each cycle, and the converged plan of each cycle.
    starts: Vec<[f64; 3]>,
    plans: Vec<PlanJson>,
    cycles: Vec<CycleRecord>,
    done: bool,
    cancelled: bool,
    oracle: Option<std::sync::Arc<dyn Predictor>>,
    /// Index of the first cycle planned (0 unless started from a state mid-terrain).
    first_cycle: usize,
    /// With `rescue`: the next cycle, solved ahead by the last one.
    pending: Option<Planned>,
    /// With `rescue`: the cycle after the next, solved ahead by the last one from the next
    /// one's plan (the next cycle's look-ahead, whether it succeeded or not).
    pending2: Option<Planned>,
    /// With `rescue`: the next cycle's rescue, begun by the last one in what its budget left
    /// (its look-ahead two cycles ahead had found the dead end): its problem and how it ended.
    rescue_ahead: Option<(CycleProblemJson, RescueEnd)>,
    /// With `rescue`, after a rescued cycle: the local objective read off the rescue plan's
    /// second step and that step, which guide the next cycle (its objective and warm start)
    /// instead of the oracle ([`Episode::follow_of`]).
    follow: Option<(LocalObjectiveJson, PlanJson)>,
}

/// A cycle's problem (without its warm start), solved: the problem as its last attempt solved
/// it, the result and every attempt.
#[derive(Clone)]
struct Planned {
    base: CycleProblemJson,
    problem: CycleProblemJson,
    result: CycleResultJson,
    attempts: Vec<AttemptJson>,
    predict_s: Option<f64>,
}

/// A rescue under way: the long horizon's problem, the starts not yet tried, a solve paused at
/// the end of the budget of the cycle that began it, and the attempts made so far.
#[derive(Clone)]
struct RescueRun {
    k: usize,
    base: CycleProblemJson,
    starts: Vec<(Option<PlanJson>, &'static str)>,
    paused: Option<Paused>,
    attempts: Vec<AttemptJson>,
}

/// A rescue's solve stopped at a pause: its problem (with its warm start), the start's name,
/// the solver's state there and the time it has had.
#[derive(Clone)]
struct Paused {
    problem: CycleProblemJson,
    name: &'static str,
    sqp: lgrhp_sqp::SqpResult,
    used_s: f64,
}

/// How a (part of a) rescue ended.
#[derive(Clone)]
enum RescueEnd {
    Converged(Planned),
    /// Every start failed: their attempts.
    Failed(Vec<AttemptJson>),
    /// Stopped at the pause, to be continued.
    Paused(RescueRun),
}

/// A cycle's problem, or why the cycle fails before any solve.
enum CycleProblem {
    Ready(CycleProblemJson, Option<f64>),
    /// The problem, the status, why, the prediction's time.
    Fails(CycleProblemJson, PlannerFailure, String, Option<f64>),
}

impl Episode {
    /// Validates the terrain and the configuration (the terrain must hold the
    /// `cycles + lookahead − 1` contact patches the episode needs).
    pub fn new(file: TerrainFile, config: EpisodeConfig) -> Result<Self, EpisodeError> {
        Self::with_oracle(file, config, None)
    }

    /// [`Episode::new`] with the oracle an `lg-rhp` method needs (an error if it is missing).
    pub fn with_oracle(
        file: TerrainFile,
        config: EpisodeConfig,
        oracle: Option<std::sync::Arc<dyn Predictor>>,
    ) -> Result<Self, EpisodeError> {
        let terrain = file
            .validate()
            .map_err(|e| EpisodeError::Terrain(e.to_string()))?;
        let start = RobotState::initial(&terrain);
        Self::from_state(file, config, oracle, start)
    }

    /// An episode that starts from `start` (the robot at the start of cycle `start.cycle`, e.g. a
    /// state of another episode) and plans `config.cycles` cycles from there: the recoveries of
    /// incremental training (formulation §6). Budgets are those of cycles after the first.
    pub fn from_state(
        file: TerrainFile,
        config: EpisodeConfig,
        oracle: Option<std::sync::Arc<dyn Predictor>>,
        start: RobotState,
    ) -> Result<Self, EpisodeError> {
        if matches!(config.method, Method::LgRhp { .. }) && oracle.is_none() {
            return Err(EpisodeError::Config(
                "method lg-rhp needs an oracle (--oracle MODEL_DIR)".into(),
            ));
        }
        let terrain = file
            .validate()
            .map_err(|e| EpisodeError::Terrain(e.to_string()))?;
        let mut config = config;
        if config.rescue_auto && config.rescue.is_none() {
            config.rescue = Some(default_rescue(&terrain));
        }
        config.validate()?;
        terrain
            .require_patches(start.cycle + config.cycles, config.method.lookahead())
            .map_err(|e| EpisodeError::Terrain(e.to_string()))?;
        let mut rescue_opts = config.solve_options()?;
        let mut opts = rescue_opts.clone();
        let window_given = config
            .settings
            .as_ref()
            .is_some_and(|s| s.contains_key("nonmonotone_window"));
        if matches!(config.method, Method::LgRhp { .. }) && !window_given {
            if terrain.max_slope() > LARGE_SLOPE_THRESHOLD {
                opts.settings.nonmonotone_window = LG_RHP_WINDOW_LARGE_SLOPE;
            } else {
                rescue_opts.settings.nonmonotone_window = LG_RHP_RESCUE_WINDOW;
            }
        }
        let first_cycle = start.cycle;
        let state = start;
        Ok(Episode {
            file,
            terrain,
            config,
            opts,
            rescue_opts,
            state,
            starts: Vec::new(),
            plans: Vec::new(),
            cycles: Vec::new(),
            done: false,
            cancelled: false,
            oracle,
            first_cycle,
            pending: None,
            pending2: None,
            rescue_ahead: None,
            follow: None,
        })
    }

    pub fn config(&self) -> &EpisodeConfig {
        &self.config
    }
    /// The solver options of the method's own solves (LG-RHP's defaults on a large slope
    /// applied, [`LG_RHP_WINDOW_LARGE_SLOPE`]), and those of LG-RHP's rescues
    /// ([`LG_RHP_RESCUE_WINDOW`]).
    pub fn solve_options(&self) -> (&SolveOptions, &SolveOptions) {
        (&self.opts, &self.rescue_opts)
    }
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }
    pub fn cycles(&self) -> &[CycleRecord] {
        &self.cycles
    }
    /// Where the robot stands now (before the next cycle).
    pub fn robot(&self) -> &RobotState {
        &self.state
    }
    /// No cycle left: all requested cycles planned, or one failed, or cancelled.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Swaps in an edited terrain for the cycles still to plan (a world that changes on the fly):
    /// its start and the contact patches already stepped on (`0..cycle`) must be unchanged, and
    /// it must still hold the patches the episode needs. The record carries the new terrain.
    pub fn update_terrain(&mut self, file: TerrainFile) -> Result<(), EpisodeError> {
        let bad = |m: String| Err(EpisodeError::Terrain(m));
        let t = file
            .validate()
            .map_err(|e| EpisodeError::Terrain(e.to_string()))?;
        let r = self.state.cycle;
        let old = &self.terrain;
        if t.to_file().start != old.to_file().start {
            return bad("the start of a running episode cannot change".into());
        }
        if t.patches.get(..r) != old.patches.get(..r) {
            return bad(format!(
                "contact patches 0..{r} were already stepped on and cannot change"
            ));
        }
        t.require_patches(
            self.first_cycle + self.config.cycles,
            self.config.method.lookahead(),
        )
        .map_err(|e| EpisodeError::Terrain(e.to_string()))?;
        // a rescue's second step was planned on the old patches ahead (a no-op edit keeps it)
        if t.patches.get(r..) != old.patches.get(r..) {
            self.follow = None;
        }
        self.file = file;
        self.terrain = t;
        // the next cycles solved (and the rescue begun) ahead were on the old terrain
        self.pending = None;
        self.pending2 = None;
        self.rescue_ahead = None;
        Ok(())
    }

    /// The warm start of the next cycle, and its name.
    fn warm_start(&self) -> Option<(PlanJson, &'static str)> {
        // plans and starts are indexed from the episode's first cycle
        let r = self.state.cycle - self.first_cycle;
        let com = self.state.state.com;
        let two_back = || {
            let plan = self.plans.get(r.checked_sub(2)?)?;
            let c0 = self.starts[r - 2];
            let t = [com[0] - c0[0], com[1] - c0[1], com[2] - c0[2]];
            Some((translate_plan(plan, t), WarmStart::TwoBack.as_str()))
        };
        match self.config.warm_start {
            WarmStart::Cold => None,
            WarmStart::TwoBack | WarmStart::Guided => two_back(),
            WarmStart::Shift if self.config.method.lookahead() >= 2 => {
                let plan = self.plans.get(r.checked_sub(1)?)?;
                shift_plan(plan).map(|p| (p, WarmStart::Shift.as_str()))
            }
            WarmStart::Shift => two_back(),
        }
    }

    /// The problem of the cycle about to be planned, from the current state (LG-RHP: with the
    /// oracle's local objective, whose time is returned).
    fn cycle_problem(&self) -> Result<CycleProblem, EpisodeError> {
        let r = self.state.cycle;
        let n = self.config.method.lookahead();
        let mut base: CycleProblemJson =
            self.state
                .problem(&self.terrain, n)
                .ok_or_else(|| EpisodeError::Problem {
                    cycle: r,
                    message: "the terrain has no patches left for this horizon".into(),
                })?;
        let (Method::LgRhp { slack, .. }, Some(oracle)) = (&self.config.method, &self.oracle)
        else {
            return Ok(CycleProblem::Ready(base, None));
        };
        // after a rescue: its second step, which exists from this very state, is the local
        // objective (the oracle led into the dead end the rescue avoided)
        if let Some((lo, _)) = &self.follow {
            base.local_objective = Some(lo.clone());
            return Ok(CycleProblem::Ready(base, None));
        }
        // LG-RHP: features, prediction and the local objective (their time counts)
        let tp = Instant::now();
        let x = features(&self.state, &self.terrain).ok_or_else(|| EpisodeError::Problem {
            cycle: r,
            message: "no contact surface left for the oracle's features".into(),
        })?;
        let y =
            oracle
                .predict_on(&x, &self.terrain.patches)
                .map_err(|e| EpisodeError::Problem {
                    cycle: r,
                    message: format!("oracle: {e}"),
                })?;
        let slack = slack.unwrap_or_else(|| default_slack(&self.terrain));
        let mut lo = match local_objective(
            &self.state,
            &self.terrain,
            &y,
            slack,
            self.config.phase_limits,
        ) {
            Ok(lo) => lo,
            // a finite prediction the TO cannot use (a phase duration no timing can meet) is a
            // failure of LG-RHP at this cycle, as it was for the authors (their timing rows
            // were infeasible then), not malformed input
            Err(e @ PredictionError::Duration { .. }) => {
                return Ok(CycleProblem::Fails(
                    base,
                    PlannerFailure::InvalidPrediction,
                    e.to_string(),
                    Some(tp.elapsed().as_secs_f64()),
                ));
            }
            Err(e) => {
                return Err(EpisodeError::Problem {
                    cycle: r,
                    message: e.to_string(),
                })
            }
        };
        lo.terminal_viability = self.config.viability;
        base.local_objective = Some(lo);
        Ok(CycleProblem::Ready(base, Some(tp.elapsed().as_secs_f64())))
    }

    /// Solves the cycle's problem `base` from its warm start, then (with the fallback, or
    /// without a warm start) from the cold guess, until an attempt succeeds.
    fn solve_cycle(
        &self,
        base: CycleProblemJson,
        predict_s: Option<f64>,
        opts: &SolveOptions,
        cold_fallback: bool,
        deadline: Option<Instant>,
    ) -> Result<Planned, EpisodeError> {
        let r = self.state.cycle;
        let mut attempts = Vec::new();
        let mut starts: Vec<(Option<PlanJson>, &str)> = Vec::new();
        if let Some((_, step)) = &self.follow {
            starts.push((Some(step.clone()), RESCUE_STEP));
        } else if let Some((p, name)) = self.warm_start() {
            let guided = match (&base.local_objective, self.config.warm_start) {
                (Some(lo), WarmStart::Guided) => guide_plan(&p, &self.state.state, lo),
                _ => None,
            };
            match guided {
                Some(g) => starts.push((Some(g), WarmStart::Guided.as_str())),
                None => starts.push((Some(p), name)),
            }
        }
        if starts.is_empty() || cold_fallback {
            starts.push((None, WarmStart::Cold.as_str()));
        }
        let mut last = None;
        // the cycle after a rescue starts from the rescue's feasible second step: within a
        // share of the budget, the best feasible point it reaches (near optimal at the limit);
        // a cold fallback after it has the usual limit
        let from_step = self.follow.as_ref().map(|_| {
            let mut o = opts.clone();
            if let Some(b) = self.budget() {
                let t = &mut o.settings.time_limit_s;
                *t = t.min((LOOK_AHEAD_SHARE * b).max(0.05));
            }
            o
        });
        // a warm attempt that a cold fallback follows, with the configured iteration limit
        let warm_capped = self.config.warm_max_iterations.map(|k| {
            let mut o = opts.clone();
            o.settings.max_iterations = o.settings.max_iterations.min(k);
            o
        });
        let attempts_planned = starts.len();
        for (i, (warm, name)) in starts.into_iter().enumerate() {
            let falls_back = warm.is_some() && i + 1 < attempts_planned;
            let mut problem = base.clone();
            problem.warm_start = warm;
            let opts = match (&from_step, &warm_capped) {
                (Some(o), _) if name == RESCUE_STEP => o,
                (_, Some(o)) if falls_back => o,
                _ => opts,
            };
            let sol = solve_problem(&problem, &with_deadline(opts, deadline)).map_err(|e| {
                EpisodeError::Problem {
                    cycle: r,
                    message: e.to_string(),
                }
            })?;
            attempts.push(AttemptJson {
                start: name.to_string(),
                status: sol.result.status,
                iterations: sol.result.iterations,
                solve_ms: sol.result.solve_ms,
            });
            let ok = sol.result.succeeded();
            last = Some((problem, sol.result));
            if ok {
                break;
            }
        }
        let retry = self.config.monotone_retry
            && opts.settings.nonmonotone_window > 1
            && last.as_ref().is_some_and(|(_, r)| {
                matches!(
                    r.status,
                    CycleStatus::Solver(SqpStatus::IterationLimit | SqpStatus::LineSearchFailure)
                )
            });
        if retry {
            let mut o = opts.clone();
            o.settings.nonmonotone_window = 1;
            let mut problem = base.clone();
            problem.warm_start = None;
            let sol = solve_problem(&problem, &with_deadline(&o, deadline)).map_err(|e| {
                EpisodeError::Problem {
                    cycle: r,
                    message: e.to_string(),
                }
            })?;
            attempts.push(AttemptJson {
                start: COLD_MONOTONE.to_string(),
                status: sol.result.status,
                iterations: sol.result.iterations,
                solve_ms: sol.result.solve_ms,
            });
            last = Some((problem, sol.result));
        }
        let (problem, result) = last.expect("at least one attempt");
        Ok(Planned {
            base,
            problem,
            result,
            attempts,
            predict_s,
        })
    }

    /// Runs `f` on the episode as if `plan` had executed from the current state; the episode is
    /// left as it was. The next cycle there is guided by the oracle (a rescue's step guides
    /// only the cycle right after the rescue).
    fn as_if<T>(&mut self, plan: &PlanJson, f: impl FnOnce(&mut Self) -> T) -> T {
        let saved = self.state.clone();
        let follow = self.follow.take();
        self.starts.push(self.state.state.com);
        self.plans.push(plan.clone());
        self.state = self.state.advance(&self.terrain, plan);
        let out = f(self);
        self.state = saved;
        self.follow = follow;
        self.starts.pop();
        self.plans.pop();
        out
    }

    /// Solves the next cycle as if `plan` had executed (the episode is left as it was): the
    /// next cycle's plan, or `None` when there is no next cycle to solve (the episode's last
    /// cycle, or no terrain left for it); a next cycle that fails before any solve comes back as
    /// a failed result. `known`: the next cycle as the last cycle solved it, two ahead, taken
    /// instead of a solve if it is the same problem (the `bool` says so).
    fn solve_ahead(
        &mut self,
        plan: &PlanJson,
        opts: &SolveOptions,
        known: Option<Planned>,
    ) -> Result<Option<(Planned, bool)>, EpisodeError> {
        if self.state.cycle + 1 >= self.first_cycle + self.config.cycles {
            return Ok(None);
        }
        self.as_if(plan, |ep| match ep.cycle_problem() {
            Ok(CycleProblem::Ready(base, predict_s)) => {
                if let Some(p) = known.filter(|p| p.base == base) {
                    return Ok(Some((p, true)));
                }
                // no cold fallback: a next cycle its warm start does not solve counts as a dead
                // end (the rescue that follows is safe; the cycle itself, if it comes, has its
                // fallback)
                ep.solve_cycle(base, predict_s, opts, false, None)
                    .map(|p| Some((p, false)))
            }
            Ok(CycleProblem::Fails(base, status, why, predict_s)) => {
                let mut result = ep.failed_result(status, why);
                result.solve_ms = 0.0;
                Ok(Some((
                    Planned {
                        problem: base.clone(),
                        base,
                        result,
                        attempts: Vec::new(),
                        predict_s,
                    },
                    false,
                )))
            }
            // no patches (or features) left for it: nothing to look at
            Err(EpisodeError::Problem { .. }) => Ok(None),
            Err(e) => Err(e),
        })
    }

    /// With `rescue`, after this cycle's own plan (in `planned`): the look-ahead (the next
    /// cycle solved as if the plan executed) and, if it fails, the rescue, whose plan then
    /// replaces `planned`. If the look-ahead succeeds and the budget leaves time (up to
    /// [`RESCUE_AHEAD_MARGIN_S`] before its end), the look-ahead of the cycle after the next
    /// and, if that one fails, the next cycle's rescue, begun now and continued by the next
    /// cycle: the dead ends of a large slope are seen a cycle earlier, and the long horizon's
    /// solve has two budgets instead of one. Returns what the next cycle follows after a
    /// rescue ([`Episode::follow_of`]).
    fn look_ahead_and_rescue(
        &mut self,
        k: usize,
        planned: &mut Planned,
        t0: Instant,
        deadline: Option<Instant>,
    ) -> Result<Option<(LocalObjectiveJson, PlanJson)>, EpisodeError> {
        let r = self.state.cycle;
        let plan = planned.result.plan.clone();
        let budget = self.budget();
        // the look-ahead gets a share of the budget: a next cycle that does not converge
        // in it counts as a dead end (its solve would have been late anyway)
        let mut ahead_opts = self.opts.clone();
        if let Some(b) = budget {
            let t = &mut ahead_opts.settings.time_limit_s;
            *t = t.min((LOOK_AHEAD_SHARE * b).max(0.05));
        }
        // what the last cycle did two ahead: this one's look-ahead, and this one's rescue begun
        let known = self.pending2.take();
        let begun = self.rescue_ahead.take();
        let Some((next, was_known)) = self.solve_ahead(&plan, &ahead_opts, known)? else {
            return Ok(None);
        };
        note_look_ahead(&mut planned.attempts, "look-ahead", &next, was_known);
        if next.result.succeeded() {
            let next_plan = next.result.plan.clone();
            self.pending = Some(next);
            let pause_at = self
                .time_given()
                .and_then(|b| {
                    std::time::Duration::try_from_secs_f64(b - RESCUE_AHEAD_MARGIN_S).ok()
                })
                .and_then(|d| t0.checked_add(d))
                .filter(|p| {
                    p.saturating_duration_since(Instant::now()).as_secs_f64() > RESCUE_AHEAD_MIN_S
                });
            if let Some(pause_at) = pause_at {
                self.two_ahead(k, &plan, &next_plan, &ahead_opts, pause_at, planned)?;
            }
            return Ok(None);
        }
        // a dead end ahead: this cycle again with the long horizon (continuing the rescue the
        // last cycle began, if it is this cycle's)
        let Some(fresh) = self.rescue_run(k, &plan) else {
            return Ok(None);
        };
        let end = match begun.filter(|(base, _)| *base == fresh.base) {
            Some((_, RescueEnd::Paused(mut run))) => {
                // its attempts so far were the last cycle's (and their time)
                for a in &mut run.attempts {
                    *a = by_the_last_cycle(a);
                }
                self.run_rescue(run, r, deadline, None, "rescue")?
            }
            Some((_, end)) => {
                // ended within the last cycle (whose computation has its time)
                let done = match &end {
                    RescueEnd::Converged(p) => &p.attempts,
                    RescueEnd::Failed(a) => a,
                    RescueEnd::Paused(_) => unreachable!("matched above"),
                };
                planned.attempts.extend(done.iter().map(by_the_last_cycle));
                match end {
                    RescueEnd::Converged(mut p) => {
                        p.attempts.clear();
                        RescueEnd::Converged(p)
                    }
                    _ => RescueEnd::Failed(Vec::new()),
                }
            }
            None => self.run_rescue(fresh, r, deadline, None, "rescue")?,
        };
        match end {
            RescueEnd::Converged(rescued) => {
                let follow = self.follow_of(&rescued.result.plan);
                let lg = std::mem::take(&mut planned.attempts);
                *planned = rescued;
                planned.attempts = lg.into_iter().chain(planned.attempts.drain(..)).collect();
                Ok(follow)
            }
            // the cycle keeps its own plan; the record keeps the rescue's attempts (their
            // time is in the cycle's computation)
            RescueEnd::Failed(a) => {
                planned.attempts.extend(a);
                Ok(None)
            }
            RescueEnd::Paused(_) => unreachable!("a rescue without a pause does not pause"),
        }
    }

    /// In what this cycle's budget leaves (until `pause_at`): the cycle after the next, as if
    /// this cycle's `plan` and the next one's `next_plan` had executed, kept for the next
    /// cycle's look-ahead; if it fails, the next cycle's rescue, begun and kept for the next
    /// cycle. Their attempts go to this cycle's (`planned`), whose computation has their time.
    fn two_ahead(
        &mut self,
        k: usize,
        plan: &PlanJson,
        next_plan: &PlanJson,
        opts: &SolveOptions,
        pause_at: Instant,
        planned: &mut Planned,
    ) -> Result<(), EpisodeError> {
        let mut o = opts.clone();
        let left = pause_at
            .saturating_duration_since(Instant::now())
            .as_secs_f64();
        // cut short by what this cycle leaves, a look-ahead that runs out of time says nothing
        // about the cycle after the next: the next cycle looks at it again with its own share
        let cut_short = left < o.settings.time_limit_s;
        o.settings.time_limit_s = o.settings.time_limit_s.min(left.max(0.01));
        let r = self.state.cycle;
        let (after, usable, begun) = self.as_if(plan, |ep| -> Result<_, EpisodeError> {
            let Some((after, _)) = ep.solve_ahead(next_plan, &o, None)? else {
                return Ok((None, false, None));
            };
            if after.result.succeeded() {
                return Ok((Some(after), true, None));
            }
            if cut_short && after.result.status == SqpStatus::TimeLimit {
                return Ok((Some(after), false, None));
            }
            let Some(run) = ep.rescue_run(k, next_plan) else {
                return Ok((Some(after), true, None));
            };
            let base = run.base.clone();
            let end = ep.run_rescue(run, r + 1, None, Some(pause_at), "rescue ahead")?;
            Ok((Some(after), true, Some((base, end))))
        })?;
        if let Some(after) = after {
            note_look_ahead(&mut planned.attempts, "look-ahead 2", &after, false);
            if usable {
                self.pending2 = Some(after);
            }
        }
        if let Some((base, end)) = begun {
            let attempts = match &end {
                RescueEnd::Converged(p) => &p.attempts,
                RescueEnd::Failed(a) => a,
                RescueEnd::Paused(run) => &run.attempts,
            };
            planned.attempts.extend(attempts.iter().cloned());
            self.rescue_ahead = Some((base, end));
        }
        Ok(())
    }

    /// Plans the next cycle and executes its first step if it converged. `Ok(None)` when the
    /// episode is already done.
    pub fn step(&mut self) -> Result<Option<&CycleRecord>, EpisodeError> {
        if self.done {
            return Ok(None);
        }
        let r = self.state.cycle;
        let t0 = Instant::now();
        let (base, predict_s) = match self.cycle_problem()? {
            CycleProblem::Ready(base, predict_s) => (base, predict_s),
            CycleProblem::Fails(base, status, why, predict_s) => {
                self.pending = None;
                let compute_s = t0.elapsed().as_secs_f64();
                return Ok(Some(
                    self.fail_cycle(base, status, why, compute_s, predict_s),
                ));
            }
        };
        // solved ahead by the last cycle (the same problem): not solved again
        let ahead = self.pending.take().filter(|p| p.base == base);
        let planned_ahead = ahead.is_some();
        // the anytime stop: the end of this cycle's budget
        let deadline = self
            .budget()
            .filter(|_| self.config.deadline)
            .and_then(|b| std::time::Duration::try_from_secs_f64(b).ok())
            .and_then(|b| t0.checked_add(b));
        let mut planned = match ahead {
            Some(p) => p,
            None => self.solve_cycle(
                base,
                predict_s,
                &self.opts,
                self.config.cold_fallback,
                deadline,
            )?,
        };
        // set by a rescue of this cycle: its second step, for the next cycle
        let mut follow = None;
        if let (Some(k), true) = (self.config.rescue, planned.result.succeeded()) {
            follow = self.look_ahead_and_rescue(k, &mut planned, t0, deadline)?;
        }
        if self.stop_if_cancelled() {
            return Ok(None);
        }
        let compute_s = t0.elapsed().as_secs_f64();
        let Planned {
            problem,
            result,
            attempts,
            predict_s,
            ..
        } = planned;
        let converged = result.succeeded();
        let check = converged.then(|| {
            let mut p = problem.clone();
            p.warm_start = None;
            let mu = self.opts.mu.unwrap_or(lgrhp_ocp::robot::MU);
            match check_plan_with_mu(&p, &result.plan, self.opts.friction, mu) {
                Ok(rep) => CheckJson {
                    passes: rep.passes(CHECK_TOL),
                    tolerance: CHECK_TOL,
                    max_violation: rep.max_violation,
                    worst: rep.worst().map(|(f, _)| f.to_string()).unwrap_or_default(),
                },
                Err(e) => CheckJson {
                    passes: false,
                    tolerance: CHECK_TOL,
                    max_violation: f64::INFINITY,
                    worst: format!("checker error: {e}"),
                },
            }
        });
        let budget_s = self.budget();
        let online = budget_s.map(|b| compute_s <= b);
        let motion_s = if converged {
            step_duration(&result.plan)
        } else {
            0.0
        };
        let record = CycleRecord {
            index: r,
            problem,
            result,
            budget_s,
            online,
            compute_s,
            motion_s,
            attempts,
            check,
            predict_s,
            planned_ahead,
        };
        self.follow = if converged { follow } else { None };
        if converged {
            self.starts.push(self.state.state.com);
            // a rescue's plan is longer than the method's horizon: the warm starts of later
            // cycles take its first steps
            let n = self.config.method.lookahead();
            self.plans.push(first_steps(&record.result.plan, n));
            self.state = self.state.advance(&self.terrain, &record.result.plan);
            if self.state.cycle >= self.first_cycle + self.config.cycles {
                self.done = true;
            }
        } else {
            self.done = true;
        }
        self.cycles.push(record);
        Ok(self.cycles.last())
    }

    /// The rescue of the current cycle, not yet begun: the cycle planned again with the long
    /// horizon of `k` steps (its later steps prove that a next step exists from where its
    /// first ends), warm-started from this cycle's `plan` followed by the previous cycle's,
    /// moved to where this one ends (for k = 2), then from the cold guess. `None` if the
    /// terrain has no patches for it.
    fn rescue_run(&self, k: usize, plan: &PlanJson) -> Option<RescueRun> {
        let base = self.state.problem(&self.terrain, k)?;
        // this cycle's plan followed by the last one's (the other foot's step), moved to where
        // this one ends; the failed look-ahead's own iterate is a worse guess (measured: the
        // solve from it failed where the cold guess converged, docs/oracle.md)
        let warm = (k == 2)
            .then(|| {
                let prev = self.plans.last()?;
                let c0 = prev.knots.first()?.com;
                let c1 = plan.knots.last()?.com;
                let moved = translate_plan(prev, [c1[0] - c0[0], c1[1] - c0[1], c1[2] - c0[2]]);
                concat_plans(plan, &moved)
            })
            .flatten();
        let mut starts = Vec::new();
        if let Some(w) = warm {
            starts.push((Some(w), "warm"));
        }
        starts.push((None, "cold"));
        Some(RescueRun {
            k,
            base,
            starts,
            paused: None,
            attempts: Vec::new(),
        })
    }

    /// Runs a rescue of cycle `r` on (its paused solve, then its starts in turn) until a start
    /// converges or none is left; with `pause_at`, a solve still running then stops and the
    /// rescue comes back `Paused`, to be continued by [`Episode::run_rescue`] again (each start
    /// has the long horizon's time limit in all). Attempts are named `{label}: long-n{k}, ...`.
    fn run_rescue(
        &self,
        mut run: RescueRun,
        r: usize,
        deadline: Option<Instant>,
        pause_at: Option<Instant>,
        label: &str,
    ) -> Result<RescueEnd, EpisodeError> {
        let k = run.k;
        let limit = self.rescue_opts.settings.time_limit_s;
        loop {
            let left = pause_at.map(|p| p.saturating_duration_since(Instant::now()).as_secs_f64());
            if left.is_some_and(|l| l < 0.01) {
                return Ok(RescueEnd::Paused(run));
            }
            let (problem, name, used) = match run.paused.take() {
                Some(p) => (p.problem, p.name, Some((p.sqp, p.used_s))),
                None if !run.starts.is_empty() => {
                    let (warm, name) = run.starts.remove(0);
                    let mut problem = run.base.clone();
                    problem.warm_start = warm;
                    (problem, name, None)
                }
                None => return Ok(RescueEnd::Failed(run.attempts)),
            };
            let used_s = used.as_ref().map_or(0.0, |(_, u)| *u);
            let mut opts = with_deadline(&self.rescue_opts, deadline).into_owned();
            let remaining = (limit - used_s).max(0.01);
            let paused_by = left.filter(|&l| l < remaining);
            opts.settings.time_limit_s = remaining;
            // between two iterations, so that the next cycle goes on as if it had not stopped
            opts.settings.pause_s = paused_by;
            let sol = match &used {
                Some((sqp, _)) => resume_problem(&problem, &opts, sqp),
                None => solve_problem(&problem, &opts),
            }
            .map_err(|e| EpisodeError::Problem {
                cycle: r,
                message: e.to_string(),
            })?;
            let resumed = if used.is_some() { ", resumed" } else { "" };
            run.attempts.push(AttemptJson {
                start: format!("{label}: long-n{k}, {name}{resumed}"),
                status: sol.result.status,
                iterations: sol.result.iterations,
                solve_ms: sol.result.solve_ms,
            });
            if sol.result.succeeded() {
                return Ok(RescueEnd::Converged(Planned {
                    base: run.base,
                    problem,
                    result: sol.result,
                    attempts: run.attempts,
                    predict_s: None,
                }));
            }
            if paused_by.is_some() && sol.sqp.status == SqpStatus::TimeLimit {
                run.paused = Some(Paused {
                    problem,
                    name,
                    used_s: used_s + sol.result.solve_ms / 1e3,
                    sqp: sol.sqp,
                });
                return Ok(RescueEnd::Paused(run));
            }
        }
    }

    /// What the cycle after a rescue follows: the local objective read off the rescue plan's
    /// second step (its end state, landing and phase durations; no viability rows, the third
    /// step is the proof that a next step exists from where it ends) and the step itself as
    /// the warm start. Only a middle step: after a 2-step rescue `None` (the last step of a
    /// horizon ends where its goal cost, not a next step, shaped it), and `None` but for LG-RHP.
    fn follow_of(&self, rescue: &PlanJson) -> Option<(LocalObjectiveJson, PlanJson)> {
        let Method::LgRhp { slack, .. } = &self.config.method else {
            return None;
        };
        if rescue.landings.len() < 3 {
            return None;
        }
        let step = step_of(rescue, 1)?;
        let end = step.knots.last()?;
        let lo = LocalObjectiveJson {
            com: end.com,
            com_vel: end.com_vel,
            ang_mom: end.ang_mom,
            landing: step.landings[0],
            durations: [step.durations[0], step.durations[1], step.durations[2]],
            slack: Some(slack.unwrap_or_else(|| default_slack(&self.terrain))),
            phase_limits: self.config.phase_limits.then_some(true),
            terminal_viability: None,
        };
        Some((lo, step))
    }

    /// The budget of the cycle about to be planned: the previous cycle's motion × the budget
    /// scale, none for cycles 0 and 1 (not scored) or the first cycle of the episode.
    fn budget(&self) -> Option<f64> {
        self.time_given().filter(|_| self.state.cycle >= 2)
    }

    /// The time the cycle about to be planned has, scored or not: the previous cycle's motion
    /// × the budget scale (none for the episode's first cycle). What LG-RHP's look-ahead two
    /// cycles ahead may use in cycle 1, which is not scored, as in every later cycle.
    fn time_given(&self) -> Option<f64> {
        self.cycles
            .last()
            .map(|prev| prev.motion_s * self.config.budget_scale)
    }

    /// Ends the episode with a cycle that failed before any solve (`status`, `why`).
    fn fail_cycle(
        &mut self,
        problem: CycleProblemJson,
        status: PlannerFailure,
        why: String,
        compute_s: f64,
        predict_s: Option<f64>,
    ) -> &CycleRecord {
        let r = self.state.cycle;
        let budget_s = self.budget();
        let result = self.failed_result(status, why);
        self.cycles.push(CycleRecord {
            index: r,
            problem,
            result,
            budget_s,
            online: budget_s.map(|b| compute_s <= b),
            compute_s,
            motion_s: 0.0,
            attempts: Vec::new(),
            check: None,
            predict_s,
            planned_ahead: false,
        });
        self.done = true;
        self.cycles.last().expect("just pushed")
    }

    /// The result of a cycle that failed before any solve (`status`, `why`).
    fn failed_result(&self, status: PlannerFailure, why: String) -> CycleResultJson {
        CycleResultJson {
            status: CycleStatus::Planner(status),
            // finite values: records must read back (JSON has no NaN)
            objective: 0.0,
            iterations: 0,
            solve_ms: 0.0,
            plan: PlanJson {
                durations: Vec::new(),
                landings: Vec::new(),
                knots: Vec::new(),
            },
            objective_terms: None,
            kkt: None,
            worst_constraint: Some(lgrhp_ocp::io::WorstConstraintJson {
                name: why,
                violation: f64::MAX,
            }),
            solver: None,
        }
    }

    /// Stops the episode soon after `cancel` is set: the solve in progress ends within an SQP
    /// iteration, its cycle is not recorded, and the episode is done and cancelled.
    pub fn set_cancel(&mut self, cancel: Cancel) {
        self.opts.cancel = Some(cancel.clone());
        self.rescue_opts.cancel = Some(cancel);
    }

    /// Whether the cancel flag is set; if so the episode is done and cancelled.
    fn stop_if_cancelled(&mut self) -> bool {
        if self.opts.cancel.as_ref().is_some_and(Cancel::is_set) {
            self.cancelled = true;
            self.done = true;
        }
        self.cancelled
    }

    /// Runs to the end (or until `cancel` is set), calling `on_cycle` after each cycle.
    pub fn run(
        &mut self,
        cancel: Option<&Cancel>,
        mut on_cycle: impl FnMut(&CycleRecord),
    ) -> Result<(), EpisodeError> {
        if let Some(c) = cancel {
            self.set_cancel(c.clone());
        }
        while !self.done {
            if self.stop_if_cancelled() {
                break;
            }
            if let Some(c) = self.step()? {
                on_cycle(c);
            }
        }
        Ok(())
    }

    /// The record of the episode so far.
    pub fn record(&self) -> EpisodeRecord {
        let cycles = self.cycles.clone();
        let converged = cycles.iter().filter(|c| c.converged()).count();
        let failed = cycles.iter().find(|c| !c.converged());
        let first = self.terrain.com.x;
        let summary = EpisodeSummary {
            cycles_requested: self.config.cycles,
            converged_cycles: converged,
            near_optimal_cycles: cycles
                .iter()
                .filter(|c| c.result.status == SqpStatus::NearOptimal)
                .count(),
            completed: converged == self.config.cycles,
            failed_at: failed.map(|c| c.index),
            failure_status: failed.map(|c| c.result.status),
            online_cycles: cycles.iter().filter(|c| c.online == Some(true)).count(),
            over_budget_cycles: cycles.iter().filter(|c| c.online == Some(false)).count(),
            cold_fallbacks: cycles.iter().filter(|c| c.fell_back()).count(),
            check_failures: cycles
                .iter()
                .filter(|c| c.check.as_ref().is_some_and(|k| !k.passes))
                .count(),
            total_compute_s: cycles.iter().map(|c| c.compute_s).sum(),
            distance_x: self.state.state.com[0] - first,
            cancelled: self.cancelled,
        };
        EpisodeRecord {
            version: RECORD_VERSION,
            lgrhp_version: env!("CARGO_PKG_VERSION").to_string(),
            config_hash: config_hash(&self.config),
            config: self.config.clone(),
            terrain: self.file.clone(),
            method: self.config.method.name(),
            cycles,
            summary,
        }
    }
}

/// A rescue's attempt made ahead by the last cycle, as the cycle it was for lists it: named
/// `rescue: ..., by the last cycle`, with no time (it is in the last cycle's computation).
fn by_the_last_cycle(a: &AttemptJson) -> AttemptJson {
    AttemptJson {
        start: format!(
            "{}, by the last cycle",
            a.start.replacen("rescue ahead", "rescue", 1)
        ),
        solve_ms: 0.0,
        ..a.clone()
    }
}

/// Adds a look-ahead's attempts to a cycle's, named `{label}: ...`; one that the last cycle
/// solved (`known`) or that failed before any solve (an unusable prediction) gets one line
/// with its status (no time: a known one's is in the last cycle's computation).
fn note_look_ahead(attempts: &mut Vec<AttemptJson>, label: &str, next: &Planned, known: bool) {
    if known || next.attempts.is_empty() {
        let by = if known { ", by the last cycle" } else { "" };
        attempts.push(AttemptJson {
            start: format!("{label}{by}"),
            status: next.result.status,
            iterations: 0,
            solve_ms: 0.0,
        });
        return;
    }
    attempts.extend(next.attempts.iter().map(|a| AttemptJson {
        start: format!("{label}: {}", a.start),
        ..a.clone()
    }));
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rescue paused part-way (as the cycle that begins it ahead pauses it at its time's end)
    /// and continued ends as the rescue never paused does, and its record shows both parts; a
    /// pause already past begins nothing.
    #[test]
    fn a_paused_rescue_goes_on_where_it_stopped() {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let file =
            TerrainFile::read(&repo.join("terrains/cs1/validation/cs1-seed-74.json")).unwrap();
        let oracle = load_default_oracle(&repo.join("oracles/default")).unwrap();
        let method = Method::LgRhp {
            oracle: "default".into(),
            slack: None,
        };
        let cfg = EpisodeConfig {
            warm_start: WarmStart::default_for(&method),
            method,
            phase_limits: true,
            viability: Some(0.28),
            rescue: Some(2),
            preset: "data".into(),
            budget_scale: 1e3,
            ..EpisodeConfig::long(1, 5)
        };
        let mut ep = Episode::with_oracle(file, cfg, Some(oracle)).unwrap();
        // cycles 0 and 1: cycle 2 is the one rescued (cycle 3 is a dead end), solved ahead
        ep.step().unwrap();
        ep.step().unwrap();
        let plan = ep
            .pending
            .as_ref()
            .expect("cycle 2 solved ahead")
            .result
            .plan
            .clone();
        let run = ep.rescue_run(2, &plan).expect("patches for n = 2");
        let past = Instant::now();
        let Ok(RescueEnd::Paused(idle)) = ep.run_rescue(run.clone(), 2, None, Some(past), "x")
        else {
            panic!("a pause already past begins nothing")
        };
        assert!(idle.attempts.is_empty() && idle.paused.is_none());
        assert_eq!(idle.starts.len(), run.starts.len());
        // the rescue never paused, then paused halfway through its first start's solve
        let RescueEnd::Converged(whole) = ep.run_rescue(run.clone(), 2, None, None, "x").unwrap()
        else {
            panic!("the rescue did not converge")
        };
        assert_eq!(whole.attempts.len(), 1, "the warm start converges");
        let half = std::time::Duration::from_secs_f64(whole.result.solve_ms / 2e3);
        let paused = match ep.run_rescue(run, 2, None, Some(Instant::now() + half), "x") {
            Ok(RescueEnd::Paused(p)) => p,
            _ => panic!("not paused"),
        };
        let stopped = paused.paused.as_ref().expect("a solve under way");
        assert!(stopped.sqp.iterations < whole.result.iterations);
        assert_eq!(paused.attempts.len(), 1);
        assert_eq!(paused.attempts[0].status, SqpStatus::TimeLimit);
        let RescueEnd::Converged(done) = ep.run_rescue(paused, 2, None, None, "x").unwrap() else {
            panic!("the continued rescue did not converge")
        };
        let starts: Vec<&str> = done.attempts.iter().map(|a| a.start.as_str()).collect();
        assert_eq!(starts, ["x: long-n2, warm", "x: long-n2, warm, resumed"]);
        assert_eq!(done.result.plan.landings.len(), 2);
        let rep = lgrhp_ocp::check::check_plan(&done.problem, &done.result.plan).unwrap();
        assert!(rep.passes(CHECK_TOL), "{:?}", rep.worst());
        // as if it had not paused: the same iterations in all, the same plan
        assert_eq!(done.result.iterations, whole.result.iterations);
        assert_eq!(done.result.objective, whole.result.objective);

        // the cycle it was for, given it as begun ahead and paused: it resumes it, and lists
        // the part made ahead without its time
        let half = std::time::Duration::from_secs_f64(whole.result.solve_ms / 2e3);
        let run = ep.rescue_run(2, &plan).unwrap();
        let base = run.base.clone();
        let Ok(RescueEnd::Paused(p)) =
            ep.run_rescue(run, 2, None, Some(Instant::now() + half), "rescue ahead")
        else {
            panic!("not paused")
        };
        ep.rescue_ahead = Some((base, RescueEnd::Paused(p)));
        let c2 = ep.step().unwrap().expect("cycle 2").clone();
        let starts: Vec<&str> = c2.attempts.iter().map(|a| a.start.as_str()).collect();
        let n = starts.len();
        assert_eq!(
            starts[n - 2..],
            [
                "rescue: long-n2, warm, by the last cycle",
                "rescue: long-n2, warm, resumed"
            ],
            "{starts:?}"
        );
        assert_eq!(c2.attempts[n - 2].solve_ms, 0.0);
        assert_eq!(c2.result.iterations, whole.result.iterations);
        assert_eq!(c2.result.objective, whole.result.objective);
        // (its own plan was solved by cycle 1)
        let solved_here: f64 = c2.attempts.iter().skip(1).map(|a| a.solve_ms).sum();
        assert!(
            c2.compute_s * 1e3 >= solved_here,
            "{} s against {solved_here} ms",
            c2.compute_s
        );
    }
}
