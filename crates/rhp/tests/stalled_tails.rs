//! Two causes of LG-RHP cycles ending `near_optimal` on CS1 training terrains, each kept as a
//! fixed problem (from the records of `lgrhp eval --terrains 'terrains/cs1/manifest.json#train'
//! --limit 10 --method lg-rhp`, warm starts included) and solved with the episode's own options:
//!
//! - a 1-step solve crawling along a direction the Gauss–Newton model holds by the proximal term
//!   alone (each step the dual residual over the proximal weight, 0.03 per iteration): taking
//!   such a step several times longer when the merit allows (`crawl_expansion`) lets it converge;
//! - a rescue (long n = 2) cut by the monotone merit near feasibility (the Maratos effect): the
//!   rescue's nonmonotone window (`LG_RHP_RESCUE_WINDOW`) lets it converge;
//! - a rescue whose full steps, accepted by that nonmonotone reference, cycle between two points
//!   with the proximal term at its floor: counting a step the merit rose on as a cut one
//!   (`nonmonotone_damping`) lets it converge.
//!
//! Iterations, not the wall clock, end every solve here (time limits raised to an hour).

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, SolveOptions};
use lgrhp_rhp::{load_default_oracle, Episode, LG_RHP_RESCUE_WINDOW};
use lgrhp_terrain::file::TerrainFile;

mod common;
use common::repo;

fn problem(name: &str) -> CycleProblemJson {
    let text = std::fs::read_to_string(repo().join("examples").join(name)).unwrap();
    serde_json::from_str(&text).unwrap()
}

/// The solve options of an LG-RHP episode on CS1 terrain (realtime preset), own and rescue.
fn cs1_options() -> (SolveOptions, SolveOptions) {
    let file = TerrainFile::read(&repo().join("terrains/cs1/validation/cs1-seed-74.json")).unwrap();
    let mut cfg = common::lg_rhp(8, None);
    cfg.preset = "realtime".into();
    let oracle = load_default_oracle(&repo().join("oracles/default")).unwrap();
    let ep = Episode::with_oracle(file, cfg, Some(oracle)).expect("valid episode");
    let (own, rescue) = ep.solve_options();
    let (mut own, mut rescue) = (own.clone(), rescue.clone());
    own.settings.time_limit_s = 3600.0;
    rescue.settings.time_limit_s = 3600.0;
    (own, rescue)
}

fn converges(p: &CycleProblemJson, o: &SolveOptions, max_iterations: usize) {
    let sol = solve_problem(p, o).unwrap();
    assert_eq!(sol.result.status, "converged");
    assert!(
        sol.result.iterations <= max_iterations,
        "{} iterations",
        sol.result.iterations
    );
    let report = check_plan(p, &sol.result.plan).unwrap();
    assert!(report.passes(1e-6), "{report:?}");
}

#[test]
fn a_one_step_crawl_converges_with_the_crawl_expansion() {
    let p = problem("lg-rhp-cs1-2-cycle3.problem.json");
    let (own, _) = cs1_options();
    assert!(own.settings.crawl_expansion > 1.0);
    converges(&p, &own, 19);
    // without it the same solve crawls until the near-optimal test stops it
    let mut flat = own.clone();
    flat.settings.crawl_expansion = 1.0;
    let stalled = solve_problem(&p, &flat).unwrap();
    assert_eq!(stalled.result.status, "near_optimal");
}

#[test]
fn a_rescue_stalled_by_the_monotone_merit_converges_with_the_rescue_window() {
    let p = problem("lg-rhp-cs1-1-cycle15-rescue-n2.problem.json");
    let (own, rescue) = cs1_options();
    assert_eq!(own.settings.nonmonotone_window, 1);
    assert_eq!(rescue.settings.nonmonotone_window, LG_RHP_RESCUE_WINDOW);
    converges(&p, &rescue, 30);
    let mut monotone = rescue.clone();
    monotone.settings.nonmonotone_window = 1;
    let stalled = solve_problem(&p, &monotone).unwrap();
    assert_eq!(stalled.result.status, "near_optimal");
}

#[test]
fn full_steps_cycling_under_the_nonmonotone_merit_are_damped() {
    let p = problem("lg-rhp-cs1-3-cycle3-rescue-n2.problem.json");
    let (_, rescue) = cs1_options();
    assert!(rescue.settings.nonmonotone_damping);
    converges(&p, &rescue, 40);
    let mut undamped = rescue.clone();
    undamped.settings.nonmonotone_damping = false;
    let cycling = solve_problem(&p, &undamped).unwrap();
    assert_eq!(cycling.result.status, "iteration_limit");
}
