//! The anytime stop at the budget (`EpisodeConfig::deadline`, beyond the authors): a scored
//! cycle's solver gets a soft deadline at the end of the cycle's budget and returns its best
//! feasible point when it comes. Independent of the machine's speed: the `data` preset has no
//! practical wall-clock limit, and a budget of a millionth of the motion is over before any
//! solve starts, so every scored cycle stops at its first feasible iterate, on any machine.

use std::path::{Path, PathBuf};

use lgrhp_rhp::metrics::method_metrics;
use lgrhp_rhp::{Episode, EpisodeConfig, EpisodeRecord};
use lgrhp_terrain::file::TerrainFile;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn run(deadline: bool) -> EpisodeRecord {
    let cfg = EpisodeConfig {
        preset: "data".into(),
        budget_scale: 1e-6,
        deadline,
        ..EpisodeConfig::long(2, 4)
    };
    let file = TerrainFile::read(&repo().join("terrains/cs1/validation/cs1-seed-74.json")).unwrap();
    let mut ep = Episode::new(file, cfg).expect("valid episode");
    ep.run(None, |_| {}).expect("no malformed cycle");
    ep.record()
}

#[test]
fn scored_cycles_stop_at_their_first_feasible_point_and_unscored_ones_do_not() {
    let plain = run(false);
    let anytime = run(true);
    assert!(plain.summary.completed, "{:?}", plain.summary);
    assert!(anytime.summary.completed, "{:?}", anytime.summary);
    // the configuration says so, and one without the stop keeps its old hash (no field)
    let cfg = serde_json::to_value(&anytime.config).unwrap();
    assert_eq!(cfg["deadline"], true);
    let cfg = serde_json::to_value(&plain.config).unwrap();
    assert!(cfg.get("deadline").is_none(), "{cfg}");

    // cycles 0 and 1 have no budget, so no deadline: the same solves
    for r in 0..2 {
        let (a, b) = (&plain.cycles[r].result, &anytime.cycles[r].result);
        assert_eq!(a.iterations, b.iterations, "cycle {r}");
        assert_eq!(a.objective, b.objective, "cycle {r}");
    }
    // cycle 2 starts from the same state: the stop comes at its first feasible iterate, which
    // is a checked plan, no better than the solve that ran on
    let (a, b) = (&plain.cycles[2], &anytime.cycles[2]);
    assert_eq!(a.problem, b.problem);
    assert_eq!(a.result.status, "converged");
    assert!(
        b.result.status == "near_optimal" || b.result.status == "converged",
        "{}",
        b.result.status
    );
    // every later cycle stops at its first feasible iterate too: no more iterations than the
    // cycles of the run without the stop, where both start from the same state
    for (a, b) in plain.cycles.iter().zip(&anytime.cycles).skip(3) {
        if a.problem == b.problem {
            assert!(
                b.result.iterations <= a.result.iterations,
                "cycle {}",
                a.index
            );
        }
    }
    // (here the first feasible iterate is the converged one: the stop never cuts a solve
    // short of feasibility; crates/ocp/tests/deadline.rs has a solve it does cut short)
    assert!(
        b.result.iterations <= a.result.iterations,
        "{} against {} iterations",
        b.result.iterations,
        a.result.iterations
    );
    if b.result.iterations == a.result.iterations {
        assert_eq!(b.result.objective, a.result.objective);
    }
    assert!(b.result.objective >= a.result.objective - 1e-9);
    for c in &anytime.cycles {
        let k = c.check.as_ref().expect("checked");
        assert!(k.passes, "cycle {}: {k:?}", c.index);
        // far over budgets of a millionth of the motion
        assert_eq!(c.online, c.budget_s.map(|_| false), "cycle {}", c.index);
    }
    // a smaller budget would change these plans: the metrics say the budget sweep is only a
    // reading of the recorded times, and the report marks the row
    let m_plain = method_metrics("plain", &[&plain]);
    let m_any = method_metrics("anytime", &[&anytime]);
    assert!(!m_plain.budget_sweep_post_hoc);
    assert!(m_any.budget_sweep_post_hoc);
    let json = serde_json::to_value(&m_plain).unwrap();
    assert!(json.get("budget_sweep_post_hoc").is_none(), "{json}");
    let md = lgrhp_rhp::report::budget_section(&[m_plain, m_any]);
    assert!(
        md.contains("| plain |") && md.contains("| anytime † |"),
        "{md}"
    );
    assert!(md.contains(lgrhp_rhp::report::POST_HOC_NOTE), "{md}");
}
