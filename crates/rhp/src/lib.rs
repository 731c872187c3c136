//! Receding-horizon planning (RHP) episodes, their records, and the evaluation harness.
//!
//! An *episode* walks a terrain file cycle by cycle (formulation §4): cycle `r` plans `n` steps over
//! contact patches `r … r+n−1` from the current state, executes the first step (the next state is
//! the plan's knot 24, perfect tracking; the swing foot moves to the first landing), and the swing
//! foot alternates. A cycle that does not converge ends the episode. Time is accounted the paper's
//! way: the budget of cycle `r` is the motion duration of the step executed at cycle `r − 1` (times
//! a budget scale); cycles 0 and 1 are not scored; over-budget cycles still execute.
//!
//! - [`dataset`]: oracle training data from long-horizon rollouts, per terrain, resumable and sharded;
//! - [`features`]: the oracle's 85 inputs and 14 outputs in the stance-foot frame, and the local
//!   objective of a prediction;
//! - [`state`]: where the robot stands at the start of a cycle and the cycle problem it poses;
//! - [`episode`]: the loop, one cycle at a time ([`Episode::step`]) or to the end;
//! - [`record`]: the self-contained JSON record of an episode (any cycle feeds back to `lgrhp solve`);
//! - [`metrics`]: the paper's cycle-wise and episodic statistics (Tables I–V) from records;
//! - [`eval`]: many episodes in parallel, several methods on the same terrains;
//! - [`report`]: the Markdown report and the SVG plots.
pub mod bench;
pub mod dataset;
pub mod episode;
pub mod eval;
pub mod features;
pub mod incremental;
pub mod metrics;
pub mod progress;
pub mod record;
pub mod report;
pub mod state;
pub mod svg;

pub use episode::{
    default_rescue, load_default_oracle, BySlope, Ensemble, Episode, EpisodeConfig, EpisodeError,
    LgRhpVariant, Method, Predictor, WarmStart, DEFAULT_VIABILITY_S, LARGE_SLOPE_ORACLE,
    LG_RHP_RESCUE_WINDOW, LG_RHP_WINDOW_LARGE_SLOPE, MODERATE_COMPANION_ORACLE, RESCUE_STEP,
};
pub use record::{CycleRecord, EpisodeRecord};
