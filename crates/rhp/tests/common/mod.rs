//! Shared by the episode tests: the repository root and the LG-RHP configuration they run.

use std::path::{Path, PathBuf};

use lgrhp_rhp::{EpisodeConfig, Method, WarmStart};

pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// LG-RHP with the shipped default oracle, terminal viability and phase limits (and the rescue
/// of `rescue` steps), independent of the machine's speed: the `data` preset has no practical
/// wall-clock limit and a budget 1000× the motion gives the look-ahead (a share of the budget)
/// none either, so every solve ends by its iterations.
pub fn lg_rhp(cycles: usize, rescue: Option<usize>) -> EpisodeConfig {
    let method = Method::LgRhp {
        oracle: "default".into(),
        slack: None,
    };
    EpisodeConfig {
        warm_start: WarmStart::default_for(&method),
        method,
        phase_limits: true,
        viability: Some(0.28),
        rescue,
        preset: "data".into(),
        budget_scale: 1e3,
        ..EpisodeConfig::long(1, cycles)
    }
}
