//! LG-RHP's nonmonotone line-search window on large slopes (`LG_RHP_WINDOW_LARGE_SLOPE`, chosen
//! on the CS2 training terrains, docs/solver.md "Known limits"): it applies to LG-RHP's own 1-step
//! solves on a terrain steeper than 15° unless the settings give a window; LG-RHP's rescues on
//! moderate terrain have their own (`LG_RHP_RESCUE_WINDOW`), those on large slopes and method
//! long keep the preset's. On a cycle of CS2 terrain 1059 it is what
//! lets the solve converge: with the preset's window it stalls on its dual residual
//! (`examples/lg-rhp-cs2-1059-cycle6.problem.json`, 100 iterations, near optimal).
//!
//! Iterations, not the wall clock, end every solve (the `data` preset and a budget 1000× the
//! motion): the same on any machine.

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::solve_problem;
use lgrhp_rhp::{
    load_default_oracle, Episode, EpisodeConfig, Method, LG_RHP_RESCUE_WINDOW,
    LG_RHP_WINDOW_LARGE_SLOPE,
};
use lgrhp_sqp::SqpSettings;
use lgrhp_terrain::file::TerrainFile;

mod common;
use common::repo;

fn lg_rhp(cycles: usize) -> EpisodeConfig {
    common::lg_rhp(cycles, None)
}

fn episode(terrain: &str, cfg: EpisodeConfig) -> Episode {
    let file = TerrainFile::read(&repo().join(terrain)).unwrap();
    let oracle = matches!(cfg.method, Method::LgRhp { .. })
        .then(|| load_default_oracle(&repo().join("oracles/default")).unwrap());
    Episode::with_oracle(file, cfg, oracle).expect("valid episode")
}

const CS2: &str = "terrains/cs2/validation/cs2-seed-1059.json";
const CS1: &str = "terrains/cs1/validation/cs1-seed-74.json";

#[test]
fn the_window_is_lg_rhps_on_large_slopes_only() {
    let preset = SqpSettings::data().nonmonotone_window;
    assert_ne!(preset, LG_RHP_WINDOW_LARGE_SLOPE);
    let windows = |ep: &Episode| {
        let (own, rescue) = ep.solve_options();
        (
            own.settings.nonmonotone_window,
            rescue.settings.nonmonotone_window,
        )
    };
    assert_eq!(
        windows(&episode(CS2, lg_rhp(8))),
        (LG_RHP_WINDOW_LARGE_SLOPE, preset)
    );
    assert_eq!(
        windows(&episode(CS1, lg_rhp(8))),
        (preset, LG_RHP_RESCUE_WINDOW)
    );
    let mut long = EpisodeConfig::long(3, 8);
    long.preset = "data".into();
    assert_eq!(windows(&episode(CS2, long)), (preset, preset));
    // a window in the settings is the user's choice
    let mut given = lg_rhp(8);
    let mut s = serde_json::Map::new();
    s.insert("nonmonotone_window".into(), 2.into());
    given.settings = Some(s);
    assert_eq!(windows(&episode(CS2, given)), (2, 2));
}

/// The state where the window mattered: cycle 6 of LG-RHP on CS2 terrain 1059 with the
/// large-slope oracle shipped until 2026-12-22 (`examples/lg-rhp-cs2-1059-cycle6.problem.json`,
/// its warm start included), solved with the episode's own options. A fixed problem, so that the
/// test does not depend on which oracle ships.
#[test]
fn on_the_cs2_terrain_1059_cycle_6_the_window_converges_where_the_presets_stalls() {
    let text = std::fs::read_to_string(repo().join("examples/lg-rhp-cs2-1059-cycle6.problem.json"))
        .unwrap();
    let p: CycleProblemJson = serde_json::from_str(&text).unwrap();
    let ep = episode(CS2, lg_rhp(7));
    let (own, _) = ep.solve_options();
    assert_eq!(own.settings.nonmonotone_window, LG_RHP_WINDOW_LARGE_SLOPE);
    let mut preset = own.clone();
    preset.settings.nonmonotone_window = SqpSettings::data().nonmonotone_window;
    let sol = solve_problem(&p, own).unwrap();
    assert_eq!(sol.result.status, "converged");
    assert!(
        sol.result.iterations < 50,
        "{} iterations",
        sol.result.iterations
    );
    let report = check_plan(&p, &sol.result.plan).unwrap();
    assert!(report.passes(1e-6), "{report:?}");
    // with the preset's window the same cycle stalls
    let stalled = solve_problem(&p, &preset).unwrap();
    assert!(
        stalled.result.status != "converged" || stalled.result.iterations >= 50,
        "{} in {} iterations",
        stalled.result.status,
        stalled.result.iterations
    );
}
