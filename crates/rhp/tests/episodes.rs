//! Receding-horizon episodes end to end on shipped terrains: the loop's bookkeeping (next state =
//! knot 24, feet, swing alternation, budgets), checked plans, records that feed back to the solver,
//! failures that end an episode, bad configurations, and the paper's metrics on real records.

use std::path::{Path, PathBuf};

use lgrhp_ocp::check::check_plan;
use lgrhp_ocp::{solve_problem, SolveOptions};
use lgrhp_rhp::eval::{metrics_with_population, run_eval, EvalJob};
use lgrhp_rhp::metrics::method_metrics;
use lgrhp_rhp::report::{write_report, ReportContext};
use lgrhp_rhp::{Episode, EpisodeConfig, EpisodeError, EpisodeRecord, Method};
use lgrhp_terrain::file::{GeneratorJson, TerrainFile};

fn terrain(name: &str) -> TerrainFile {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../terrains/demo")
        .join(name);
    TerrainFile::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn run(file: TerrainFile, cfg: EpisodeConfig) -> EpisodeRecord {
    let mut ep = Episode::new(file, cfg).expect("valid episode");
    let mut seen = 0;
    ep.run(None, |_| seen += 1).expect("no malformed cycle");
    let rec = ep.record();
    assert_eq!(seen, rec.cycles.len(), "on_cycle is called once per cycle");
    rec
}

#[test]
fn one_step_without_guidance_fails_early_even_on_flat_ground() {
    // the greedy 1-step plan rushes at the goal and cannot stop in the next step: why lookahead
    // (or the oracle's guidance) matters
    let rec = run(terrain("flat.json"), EpisodeConfig::long(1, 6));
    assert!(!rec.summary.completed);
    assert!(
        rec.summary.failed_at.is_some_and(|r| r <= 2),
        "{:?}",
        rec.summary
    );
    let v = rec.cycles[0].result.plan.knots[24].com_vel[0];
    assert!(v > 0.8, "after one greedy step the CoM runs at {v} m/s");
}

#[test]
fn a_moderate_walk_keeps_its_books() {
    let rec = run(terrain("moderate.json"), EpisodeConfig::long(2, 5));
    assert!(rec.summary.completed, "summary {:?}", rec.summary);
    assert_eq!(rec.cycles.len(), 5);
    assert_eq!(rec.method, "long-n2");
    for (r, c) in rec.cycles.iter().enumerate() {
        assert_eq!(c.index, r);
        assert!(c.converged());
        // the problem's horizon is contact patches r, r+1 of the terrain
        assert_eq!(c.problem.horizon.len(), 2);
        assert_eq!(c.problem.horizon[0], rec.terrain.patches[r]);
        assert_eq!(c.problem.swing, if r % 2 == 0 { "left" } else { "right" });
        // budgets: none for cycles 0 and 1, then the previous cycle's executed motion
        if r < 2 {
            assert_eq!(c.budget_s, None);
            assert_eq!(c.online, None);
        } else {
            let b = c.budget_s.expect("scored cycle has a budget");
            let prev: f64 = rec.cycles[r - 1].result.plan.durations[..3].iter().sum();
            assert!(
                (b - prev).abs() < 1e-12,
                "budget {b} vs previous motion {prev}"
            );
            assert_eq!(c.online, Some(c.compute_s <= b));
        }
        let motion: f64 = c.result.plan.durations[..3].iter().sum();
        assert!((c.motion_s - motion).abs() < 1e-12);
        // every converged plan passes the independent checker
        let mut p = c.problem.clone();
        p.warm_start = None;
        let rep = check_plan(&p, &c.result.plan).expect("checkable");
        assert!(rep.passes(1e-6), "cycle {r}: {:?}", rep.worst());
        assert!(c.check.as_ref().is_some_and(|k| k.passes));
        assert!(c.compute_s * 1e3 >= c.result.solve_ms - 1e-6);
        // warm starts from cycle 2 on (the authors' two-back)
        assert_eq!(c.attempts[0].start, if r < 2 { "cold" } else { "two-back" });
        assert_eq!(
            c.problem.warm_start.is_some(),
            c.attempts.last().unwrap().start != "cold"
        );
    }
    // perfect tracking: each cycle starts at knot 24 of the previous plan, the swing foot on its landing
    for r in 1..rec.cycles.len() {
        let (prev, cur) = (&rec.cycles[r - 1], &rec.cycles[r]);
        let k = &prev.result.plan.knots[24];
        assert_eq!(cur.problem.state.com, k.com);
        assert_eq!(cur.problem.state.com_vel, k.com_vel);
        assert_eq!(cur.problem.state.ang_mom, k.ang_mom);
        let landed = prev.result.plan.landings[0];
        if prev.problem.swing == "left" {
            assert_eq!(cur.problem.feet.left, landed);
            assert_eq!(cur.problem.feet.right, prev.problem.feet.right);
            assert_eq!(cur.problem.left_patch, rec.terrain.patches[r - 1]);
        } else {
            assert_eq!(cur.problem.feet.right, landed);
            assert_eq!(cur.problem.right_patch, rec.terrain.patches[r - 1]);
        }
    }
    assert!(
        rec.summary.distance_x > 1.0,
        "walked {} m",
        rec.summary.distance_x
    );
    // the record round-trips through JSON and any cycle feeds back to the solver
    let text = serde_json::to_string(&rec).unwrap();
    let back: EpisodeRecord = serde_json::from_str(&text).unwrap();
    assert_eq!(back, rec);
    let c = &back.cycles[3];
    let again = solve_problem(&c.problem, &SolveOptions::default()).expect("valid problem");
    assert_eq!(again.result.status, "converged");
    let rel = (again.result.objective - c.result.objective).abs() / c.result.objective.abs();
    assert!(
        rel < 1e-6,
        "re-solve objective {} vs {}",
        again.result.objective,
        c.result.objective
    );
    assert_eq!(rec.config_hash.len(), 16);
}

#[test]
fn a_tiny_budget_makes_every_scored_cycle_late_and_the_metrics_say_so() {
    let mut cfg = EpisodeConfig::long(2, 4);
    cfg.budget_scale = 1e-9;
    let rec = run(terrain("moderate.json"), cfg);
    assert!(rec.summary.completed);
    assert_eq!(rec.summary.over_budget_cycles, 2);
    assert_eq!(rec.summary.online_cycles, 0);
    let m = method_metrics("long-n2", &[&rec]);
    assert_eq!((m.attempted, m.online, m.time_out, m.fail), (2, 0, 2, 0));
    assert_eq!(m.offline_pct, 100.0);
    assert_eq!(m.time_out_pct, 100.0);
    // first over-budget scored cycle is cycle 2: zero consecutive online cycles from cycle 2
    assert_eq!(m.consecutive_online_mean, 0.0);
    assert_eq!((m.episodic_success, m.episodic_time_out), (0, 1));
}

#[test]
fn metrics_follow_the_paper_on_edited_records() {
    let rec = run(terrain("moderate.json"), EpisodeConfig::long(2, 6));
    assert!(rec.summary.completed);
    let m = method_metrics("x", &[&rec]);
    assert_eq!(m.attempted, 4);
    assert_eq!(m.online + m.time_out, 4);
    // an over-budget cycle 3 and a failure at cycle 5
    let mut late = rec.clone();
    late.cycles[3].compute_s = 1e3;
    late.cycles[3].online = Some(false);
    late.cycles[5].result.status = lgrhp_sqp::SqpStatus::IterationLimit.into();
    late.summary.completed = false;
    let m2 = method_metrics("x", &[&late]);
    assert_eq!(
        m2.attempted, 4,
        "cycles 2, 3, 4 scored and the failed cycle 5"
    );
    assert_eq!(m2.fail, 1);
    assert!(m2.time_out >= 1);
    assert!((m2.fail_pct - 25.0).abs() < 1e-9 && (m2.offline_pct - 75.0).abs() < 1e-9);
    assert_eq!(m2.episodic_time_out, 1, "the time out is the first event");
    if m.time_out == 0 {
        assert_eq!(
            m2.consecutive_online_mean, 1.0,
            "cycle 2 online, cycle 3 late"
        );
    }
    assert_eq!(m2.failure_statuses.get("iteration_limit"), Some(&1));
    // two episodes: the CI is 1.96 std / sqrt(2)
    let m3 = method_metrics("x", &[&rec, &late]);
    assert_eq!(m3.episodes, 2);
    assert_eq!(m3.cycles_planned, 12);
}

/// The paper's population: the same statistics without the episodes on terrains the ground
/// truth fails on (by generator seed), and the report's section for it.
#[test]
fn the_papers_population_leaves_out_the_terrains_the_ground_truth_fails_on() {
    let mut rec = run(terrain("moderate.json"), EpisodeConfig::long(2, 6));
    assert!(rec.summary.completed);
    let seed = |r: &mut EpisodeRecord, s: u64| {
        r.terrain.generator = Some(GeneratorJson {
            kind: "moderate".into(),
            seed: s,
            steps: r.terrain.patches.len(),
            slope_draw: None,
        })
    };
    seed(&mut rec, 7);
    let mut failed = rec.clone();
    failed.cycles[4].result.status = lgrhp_sqp::SqpStatus::IterationLimit.into();
    failed.cycles.truncate(5);
    failed.summary.completed = false;
    seed(&mut failed, 11);
    let recs = vec![rec.clone(), failed];
    let m = metrics_with_population("x", &recs, &[11]);
    assert_eq!((m.episodes, m.episodic_counted, m.fail), (2, 2, 1));
    let p = m
        .ground_truth_population
        .as_deref()
        .expect("one episode left out");
    assert_eq!(*p, method_metrics("x", &[&rec]));
    assert_eq!((p.episodes, p.fail, p.episodic_fail), (1, 0, 0));
    // nothing to leave out: no second set
    assert!(metrics_with_population("x", &recs, &[])
        .ground_truth_population
        .is_none());
    assert!(metrics_with_population("x", &recs, &[99])
        .ground_truth_population
        .is_none());
    // the report shows it, with the count of all episodes beside it
    let mut md = String::new();
    lgrhp_rhp::report::population_section(&mut md, &[m], "##");
    assert!(md.contains("the paper's population"), "{md}");
    assert!(md.contains("| x | 1 (2) | 100.00 |"), "{md}");
}

#[test]
fn an_unreachable_patch_ends_the_episode_at_that_cycle() {
    let mut file = terrain("flat.json");
    // contact patch 3 three metres further: no step reaches it, and cycle 2 (patches 2 and 3) fails
    for v in file.patches[3].iter_mut() {
        v[0] += 3.0;
    }
    let rec = run(file, EpisodeConfig::long(2, 6));
    assert!(!rec.summary.completed);
    assert_eq!(rec.summary.failed_at, Some(2));
    assert_eq!(
        rec.cycles.len(),
        3,
        "the failed cycle is the last in the list"
    );
    assert!(!rec.cycles[2].converged());
    assert!(rec.cycles[2].check.is_none());
    assert_eq!(
        rec.cycles[2].attempts.len(),
        2,
        "warm, then the cold fallback"
    );
    let m = method_metrics("x", &[&rec]);
    assert_eq!((m.attempted, m.fail), (1, 1));
    assert_eq!(m.episodic_fail, 1);
}

#[test]
fn bad_configurations_are_refused_with_a_reason() {
    let t = terrain("flat.json");
    let err = |cfg: EpisodeConfig| match Episode::new(t.clone(), cfg) {
        Err(e) => e.to_string(),
        Ok(_) => panic!("accepted"),
    };
    assert!(err(EpisodeConfig::long(0, 5)).contains("lookahead"));
    assert!(err(EpisodeConfig::long(9, 5)).contains("lookahead"));
    assert!(err(EpisodeConfig::long(2, 0)).contains("cycles"));
    let mut c = EpisodeConfig::long(2, 5);
    c.budget_scale = f64::NAN;
    assert!(err(c).contains("budget_scale"));
    let mut c = EpisodeConfig::long(2, 5);
    c.preset = "fast".into();
    assert!(err(c).contains("preset"));
    // fewer patches than the horizon needs
    let n = t.patches.len();
    let e = Episode::new(t.clone(), EpisodeConfig::long(4, n))
        .err()
        .unwrap();
    assert!(matches!(e, EpisodeError::Terrain(_)), "{e}");
    assert!(e.to_string().contains("patches"), "{e}");
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lgrhp_rhp_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn eval_runs_methods_side_by_side_and_writes_the_report() {
    let dir = scratch("eval");
    let job = EvalJob {
        methods: vec![EpisodeConfig::long(1, 3), EpisodeConfig::long(2, 3)],
        terrains: vec![
            ("flat".into(), terrain("flat.json")),
            ("moderate".into(), terrain("moderate.json")),
        ],
        jobs: 2,
        out_dir: Some(dir.clone()),
        quiet: true,
        cancel: None,
        oracle: None,
        ground_truth_fails: Vec::new(),
    };
    let out = run_eval(&job).expect("eval runs");
    assert_eq!(out.records.len(), 2);
    for (m, recs) in out.records.iter().enumerate() {
        assert_eq!(recs.len(), 2);
        assert_eq!(recs[0].terrain.name, "flat");
        assert_eq!(recs[0].config.method, Method::Long { lookahead: m + 1 });
        for r in recs {
            let p = lgrhp_rhp::eval::record_path(&dir, &r.method, &r.terrain.name);
            let back = EpisodeRecord::read(&p).expect("record on disk");
            assert_eq!(&back, r);
        }
    }
    let ctx = ReportContext {
        title: "test".into(),
        command: "lgrhp eval ...".into(),
        terrains: "demo".into(),
        provenance: "commit abc, 2026-12-22 06:55 UTC, host".into(),
    };
    let report = write_report(&dir, &ctx, &out).unwrap();
    let md = std::fs::read_to_string(report).unwrap();
    assert!(
        md.contains("Run: commit abc, 2026-12-22 06:55 UTC, host"),
        "{md}"
    );
    for needle in [
        "Tables I and IV",
        "Table II",
        "Table III",
        "Table V",
        "| long-n1 |",
        "| long-n2 |",
    ] {
        assert!(md.contains(needle), "report lacks {needle}");
    }
    for f in [
        "time_per_cycle.svg",
        "compute_time_histogram.svg",
        "time_bars_long-n2.svg",
    ] {
        let s = std::fs::read_to_string(dir.join(f)).unwrap();
        assert!(s.starts_with("<svg") && s.contains("</svg>"), "{f}");
        assert!(
            s.contains("<rect") || s.contains("<polyline"),
            "{f} draws nothing"
        );
    }
    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(metrics.as_array().map(|a| a.len()), Some(2));
    // a bad terrain is reported before any work, naming its source
    let mut bad = terrain("flat.json");
    bad.patches[1].pop();
    let job = EvalJob {
        methods: vec![EpisodeConfig::long(1, 3)],
        terrains: vec![("bad.json".into(), bad)],
        jobs: 1,
        out_dir: None,
        quiet: true,
        cancel: None,
        oracle: None,
        ground_truth_fails: Vec::new(),
    };
    let e = run_eval(&job).err().unwrap();
    assert!(e.contains("bad.json") && e.contains("patches[1]"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
