//! The ground truth's monotone retry: without the nonmonotone damping (`nonmonotone_damping`,
//! docs/solver.md "The tail") the nonmonotone line search that unsticks its warm starts wanders
//! from the cold guess of CS2 1019's first cycle (long n = 4) to the iteration limit, which the
//! monotone search solves; the retry turns that lost episode back into data. With the damping the
//! nonmonotone search itself converges there.

use lgrhp_rhp::dataset::ground_truth_config;
use lgrhp_rhp::episode::COLD_MONOTONE;
use lgrhp_rhp::Episode;

fn cs2_1019() -> lgrhp_terrain::file::TerrainFile {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../terrains/cs2/validation/cs2-seed-1019.json");
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

fn undamped(mut config: lgrhp_rhp::EpisodeConfig) -> lgrhp_rhp::EpisodeConfig {
    let settings = config.settings.get_or_insert_with(serde_json::Map::new);
    settings.insert("nonmonotone_damping".into(), false.into());
    config
}

#[test]
fn with_the_damping_the_nonmonotone_search_solves_the_cold_cycle_itself() {
    let config = ground_truth_config(4, 1);
    let mut ep = Episode::new(cs2_1019(), config).unwrap();
    let c = ep.step().unwrap().expect("cycle 0").clone();
    assert_eq!(c.attempts.len(), 1, "{:?}", c.attempts);
    assert_eq!(c.attempts[0].start, "cold");
    assert_eq!(c.result.status, "converged");
    assert!(c.check.as_ref().is_some_and(|k| k.passes), "{:?}", c.check);
}

#[test]
fn a_cold_cycle_the_nonmonotone_search_loses_is_solved_monotone() {
    let config = undamped(ground_truth_config(4, 1));
    assert!(config.monotone_retry);
    let mut ep = Episode::new(cs2_1019(), config.clone()).unwrap();
    let c = ep.step().unwrap().expect("cycle 0").clone();
    let starts: Vec<(&str, &str)> = c
        .attempts
        .iter()
        .map(|a| (a.start.as_str(), a.status.as_str()))
        .collect();
    assert_eq!(
        starts,
        [("cold", "iteration_limit"), (COLD_MONOTONE, "converged")]
    );
    assert_eq!(c.result.status, "converged");
    assert!(c.check.as_ref().is_some_and(|k| k.passes), "{:?}", c.check);
    // the monotone attempt's iterations are the cycle's
    assert_eq!(c.result.iterations, c.attempts[1].iterations);
    assert!(c.result.iterations < 30, "{}", c.result.iterations);

    // without the retry the cycle is lost
    let mut off = config;
    off.monotone_retry = false;
    let mut ep = Episode::new(cs2_1019(), off).unwrap();
    let c = ep.step().unwrap().expect("cycle 0").clone();
    assert_eq!(c.attempts.len(), 1);
    assert_eq!(c.result.status, "iteration_limit");
}
