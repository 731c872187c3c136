//! The ground truth's solver settings on the cycles where the monotone line search stalled.
//!
//! `examples/long-n4-cs1-1-cycle7` and `long-n4-cs1-2-cycle9` are cycles of the ground-truth
//! bench (`lgrhp bench ground-truth`: n = 4 rollouts on the CS1 training terrains of seeds 1
//! and 2, warm-started from two cycles back). With the `data` preset's monotone merit line
//! search both ended `near_optimal` (26 and 46 iterations, the objective stalled with the dual
//! residual far above its tolerance: the full steps near feasibility raise the violation of
//! the bilinear moment rows and are cut to α ≈ 1e-3). With the ground truth's window they
//! converge, to lower objectives.

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::{solve_problem, SolveOptions};
use lgrhp_rhp::dataset::{ground_truth_config, GROUND_TRUTH_WINDOW};
use lgrhp_sqp::SqpSettings;

fn example(name: &str) -> CycleProblemJson {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn ground_truth_settings() -> SolveOptions {
    let mut settings = SqpSettings::data();
    settings.nonmonotone_window = GROUND_TRUTH_WINDOW;
    SolveOptions {
        settings,
        ..SolveOptions::default()
    }
}

#[test]
fn the_ground_truth_config_carries_its_window() {
    let c = ground_truth_config(4, 30);
    assert_eq!(c.preset, "data");
    assert_eq!(
        c.settings
            .as_ref()
            .and_then(|s| s.get("nonmonotone_window")),
        Some(&serde_json::json!(GROUND_TRUTH_WINDOW))
    );
}

/// (example, the objective the monotone line search stalled at)
const STALLED: [(&str, f64); 2] = [
    ("long-n4-cs1-1-cycle7.problem.json", 6896.767920),
    ("long-n4-cs1-2-cycle9.problem.json", 6669.014743),
];

#[test]
fn stalled_rollout_cycles_converge() {
    for (name, stalled_at) in STALLED {
        let p = example(name);
        assert!(
            p.warm_start.is_some(),
            "{name}: keeps its two-back warm start"
        );
        let s = solve_problem(&p, &ground_truth_settings()).expect("a valid problem");
        let r = &s.result;
        assert_eq!(r.status, "converged", "{name}: {:?}", r.worst_constraint);
        assert!(r.iterations <= 20, "{name}: {} iterations", r.iterations);
        assert!(
            r.objective < stalled_at,
            "{name}: objective {} not below the stalled {stalled_at}",
            r.objective
        );
        let rep = check_plan(&p, &r.plan).expect("a plan of the problem's shape");
        assert!(
            rep.passes(1e-6),
            "{name}: violates its constraints by {:.3e}",
            rep.max_violation
        );
    }
}

/// A warm attempt that a cold fallback follows stops at `warm_max_iterations`; the cold attempt
/// keeps the preset's limit. With a limit of 1 on the moderate demo terrain (long n = 2, cycles
/// 2.. warm-started from two cycles back) every warm attempt takes at most one iteration, and
/// every cycle still gets a plan (from the cold start where the warm one stopped).
#[test]
fn the_warm_attempts_iteration_limit_applies_to_warm_attempts_only() {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../terrains/demo/moderate.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let file: lgrhp_terrain::file::TerrainFile = serde_json::from_str(&text).unwrap();
    let mut config = ground_truth_config(2, 5);
    config.warm_max_iterations = Some(1);
    let mut ep = lgrhp_rhp::Episode::new(file, config).expect("a valid configuration");
    ep.run(None, |_| {}).expect("the episode runs");
    let rec = ep.record();
    assert!(rec.summary.completed, "{:?}", rec.summary);
    let mut warm = 0;
    let mut cold_beyond = 0;
    for c in &rec.cycles {
        for a in &c.attempts {
            if a.start == "cold" {
                cold_beyond += usize::from(a.iterations > 1);
            } else {
                warm += 1;
                assert!(
                    a.iterations <= 1,
                    "cycle {}: {} warm iterations",
                    c.index,
                    a.iterations
                );
            }
        }
    }
    assert!(warm >= 3, "{warm} warm attempts");
    assert!(
        cold_beyond >= 1,
        "no cold attempt went beyond the warm limit"
    );
    // out of range is a configuration error
    let mut bad = ground_truth_config(2, 5);
    bad.warm_max_iterations = Some(0);
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("warm_max_iterations: 0 is outside"), "{e}");
    assert_eq!(
        ground_truth_config(4, 30).warm_max_iterations,
        Some(lgrhp_rhp::dataset::GROUND_TRUTH_WARM_MAX_ITERATIONS)
    );
}
