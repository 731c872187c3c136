//! LG-RHP's look-ahead and rescue (`EpisodeConfig::rescue`, beyond the authors): on the CS1 test
//! terrain of seed 74, LG-RHP with the shipped default oracle, terminal viability and phase limits
//! plans cycles 0–2 and fails at cycle 3 (a state no step leaves: docs/oracle.md). With the
//! look-ahead, cycle 2 sees that cycle 3 would fail, is planned again with the long horizon
//! n = 2, and the episode goes on.

use lgrhp_rhp::{load_default_oracle, Episode, EpisodeConfig, EpisodeRecord, RESCUE_STEP};
use lgrhp_terrain::file::TerrainFile;

mod common;
use common::{lg_rhp, repo};

fn run(cfg: EpisodeConfig) -> EpisodeRecord {
    let file = TerrainFile::read(&repo().join("terrains/cs1/validation/cs1-seed-74.json")).unwrap();
    let oracle = load_default_oracle(&repo().join("oracles/default")).unwrap();
    let mut ep = Episode::with_oracle(file, cfg, Some(oracle)).expect("valid episode");
    ep.run(None, |_| {}).expect("no malformed cycle");
    ep.record()
}

#[test]
fn the_look_ahead_sees_a_dead_end_and_the_long_horizon_rescues_the_cycle_before_it() {
    let plain = run(lg_rhp(5, None));
    assert_eq!(plain.summary.failed_at, Some(3), "{:?}", plain.summary);

    let rec = run(lg_rhp(5, Some(2)));
    assert!(rec.summary.completed, "{:?}", rec.summary);
    assert_eq!(rec.cycles.len(), 5);
    for c in &rec.cycles {
        assert!(c.converged(), "cycle {}: {}", c.index, c.result.status);
        let k = c.check.as_ref().expect("checked");
        assert!(k.passes, "cycle {}: {k:?}", c.index);
    }
    // cycle 2: the look-ahead failed and the rescue's plan of two steps executes its first
    let c2 = &rec.cycles[2];
    let starts: Vec<&str> = c2.attempts.iter().map(|a| a.start.as_str()).collect();
    let ahead = c2
        .attempts
        .iter()
        .find(|a| a.start.starts_with("look-ahead"))
        .expect("a look-ahead");
    assert!(
        !matches!(ahead.status.as_str(), "converged" | "near_optimal"),
        "{starts:?}"
    );
    let rescue = c2.attempts.last().unwrap();
    assert!(rescue.start.starts_with("rescue: long-n2"), "{starts:?}");
    assert_eq!(c2.problem.horizon.len(), 2);
    assert!(c2.problem.local_objective.is_none());
    assert_eq!(c2.result.plan.landings.len(), 2);
    // the state after it is the rescue plan's knot 24, and the next cycle starts there
    assert_eq!(
        rec.cycles[3].problem.state.com,
        c2.result.plan.knots[24].com
    );
    let (f2, f3) = (&c2.problem.feet, &rec.cycles[3].problem.feet);
    let landed = c2.result.plan.landings[0];
    if c2.problem.swing == "left" {
        assert_eq!((f3.left, f3.right), (landed, f2.right));
    } else {
        assert_eq!((f3.left, f3.right), (f2.left, landed));
    }
    // every other cycle is LG-RHP's 1-step TO, and a cycle the one before solved ahead is not
    // solved again: its attempts are the look-ahead's, and the time went to the cycle before
    for c in rec.cycles.iter().filter(|c| c.index != 2) {
        assert!(c.problem.local_objective.is_some(), "cycle {}", c.index);
        assert_eq!(c.problem.horizon.len(), 1);
    }
    let ahead: Vec<usize> = rec
        .cycles
        .iter()
        .filter(|c| c.planned_ahead)
        .map(|c| c.index)
        .collect();
    assert!(
        ahead.contains(&4),
        "cycle 3 solved cycle 4 ahead: {ahead:?}"
    );
    assert!(
        !ahead.contains(&3),
        "cycle 2's look-ahead failed: {ahead:?}"
    );
    // the last cycle has no next one to look at
    assert!(rec.cycles[4]
        .attempts
        .iter()
        .all(|a| !a.start.starts_with("look-ahead")));
    // a cold fallback is a cycle's own second start, not a look-ahead's or a rescue's: here
    // no cycle has a warm start that failed (cycle 0 starts cold, the others are solved ahead)
    let fallbacks = rec
        .cycles
        .iter()
        .filter(|c| c.converged() && c.attempts.iter().skip(1).any(|a| a.start == "cold"))
        .count();
    assert_eq!(rec.summary.cold_fallbacks, fallbacks, "{:?}", rec.summary);
    assert!(rec.cycles.iter().any(|c| c.attempts.len() > 1));
    // the look-aheads and rescues begun ahead take shares of the budget, so a smaller one
    // would change the walk: the budget sweep is marked as a reading of the recorded times
    assert!(lgrhp_rhp::metrics::method_metrics("rescue", &[&rec]).budget_sweep_post_hoc);
    assert!(!lgrhp_rhp::metrics::method_metrics("plain", &[&plain]).budget_sweep_post_hoc);
    // the configuration is in the record (and hashed): absent without the option
    assert_eq!(rec.config.rescue, Some(2));
    assert_ne!(rec.config_hash, plain.config_hash);
    assert!(!serde_json::to_string(&plain.config)
        .unwrap()
        .contains("rescue"));
}

/// The time of a cycle's attempts solved in that cycle (a plan solved ahead, its first
/// attempt, was solved by the cycle before).
fn solved_here_ms(c: &lgrhp_rhp::CycleRecord) -> f64 {
    let skip = usize::from(c.planned_ahead);
    c.attempts.iter().skip(skip).map(|a| a.solve_ms).sum()
}

/// With the time the cycle before leaves, the dead end is seen two cycles ahead: cycle 1 (not
/// scored, but held to the time cycle 0's motion gives it like any other) solves cycle 2 ahead,
/// then cycle 3 from cycle 2's plan, finds it fails and begins cycle 2's rescue at once (here it
/// ends within cycle 1: the test's budget has no practical limit). Cycle 2 then takes both from
/// cycle 1 without solving anything: its record names them, with no time of their own.
#[test]
fn the_dead_end_is_seen_two_cycles_ahead_and_its_rescue_begun_a_cycle_early() {
    let rec = run(lg_rhp(5, Some(2)));
    let (c1, c2) = (&rec.cycles[1], &rec.cycles[2]);
    let find = |c: &lgrhp_rhp::CycleRecord, p: &str| {
        c.attempts
            .iter()
            .find(|a| a.start.starts_with(p))
            .cloned()
            .unwrap_or_else(|| panic!("cycle {}: no `{p}` in {:?}", c.index, c.attempts))
    };
    let two = find(c1, "look-ahead 2: ");
    assert!(
        !matches!(two.status.as_str(), "converged" | "near_optimal"),
        "{two:?}"
    );
    assert!(two.iterations > 0 && two.solve_ms > 0.0, "{two:?}");
    let begun = find(c1, "rescue ahead: long-n2, ");
    assert_eq!(begun.status, "converged", "{:?}", c1.attempts);
    assert!(begun.solve_ms > 0.0);
    let solved_ms = solved_here_ms(c1);
    assert!(
        c1.compute_s * 1e3 >= solved_ms,
        "{} s against {solved_ms} ms",
        c1.compute_s
    );
    // cycle 2: its own plan, its look-ahead and its rescue were all cycle 1's
    assert!(c2.planned_ahead);
    let known = find(c2, "look-ahead, by the last cycle");
    assert_eq!(known.status, two.status);
    let taken = c2.attempts.last().unwrap();
    assert_eq!(
        taken.start,
        format!(
            "{}, by the last cycle",
            begun.start.replacen("rescue ahead", "rescue", 1)
        )
    );
    assert_eq!((taken.iterations, taken.solve_ms), (begun.iterations, 0.0));
    assert_eq!(c2.result.plan.landings.len(), 2);
    assert_eq!(c2.result.iterations, begun.iterations);
    assert!(c2.check.as_ref().expect("checked").passes);
    // nothing was solved in cycle 2
    assert!(
        c2.attempts.iter().skip(1).all(|a| a.solve_ms == 0.0),
        "{:?}",
        c2.attempts
    );
}

/// A rescue that fails (here: every solve capped at 8 SQP iterations, too few for the long
/// horizon's; deterministic with the `data` preset) leaves the cycle its own plan, and the
/// records keep the rescue's attempts: cycle 1, which began it (two cycles ahead, see above),
/// with their time, and cycle 2, whose rescue it was, naming them without time (before, a
/// failed rescue's attempts were dropped: a cycle of 20 s showed 0.6 s of solves).
#[test]
fn a_failed_rescue_keeps_its_attempts_in_the_record() {
    let mut cfg = lg_rhp(4, Some(2));
    let mut settings = serde_json::Map::new();
    settings.insert("max_iterations".into(), 8.into());
    cfg.settings = Some(settings);
    let rec = run(cfg);
    let (c1, c2) = (&rec.cycles[1], &rec.cycles[2]);
    let starts: Vec<&str> = c2.attempts.iter().map(|a| a.start.as_str()).collect();
    assert!(c2.converged(), "{starts:?}");
    // its own 1-step plan, not a rescue's 2-step one
    assert_eq!(c2.result.plan.landings.len(), 1, "{starts:?}");
    let begun: Vec<_> = c1
        .attempts
        .iter()
        .filter(|a| a.start.starts_with("rescue ahead: long-n2"))
        .collect();
    assert!(!begun.is_empty(), "{:?}", c1.attempts);
    for a in &begun {
        assert!(
            !matches!(a.status.as_str(), "converged" | "near_optimal"),
            "{a:?}"
        );
        assert!(a.iterations > 0 && a.solve_ms > 0.0, "{a:?}");
    }
    let named: Vec<_> = c2
        .attempts
        .iter()
        .filter(|a| a.start.starts_with("rescue: long-n2"))
        .collect();
    assert_eq!(named.len(), begun.len(), "{starts:?}");
    for (a, b) in named.iter().zip(&begun) {
        assert!(a.start.ends_with(", by the last cycle"), "{a:?}");
        assert_eq!(
            (&a.status, a.iterations, a.solve_ms),
            (&b.status, b.iterations, 0.0)
        );
    }
    // every cycle's computation holds its attempts' solves
    for c in &rec.cycles {
        let solved_ms = solved_here_ms(c);
        assert!(
            c.compute_s * 1e3 >= solved_ms,
            "cycle {}: computation {} s against the attempts' {solved_ms} ms",
            c.index,
            c.compute_s
        );
    }
}

/// After a rescue of three or more steps the next cycle is guided by the rescue plan's second
/// step (its end state, landing and phase durations as the local objective, no viability rows:
/// the third step proves a next step exists) and starts from it; after a 2-step rescue, whose
/// second step is the horizon's last, the oracle guides it as usual.
#[test]
fn the_cycle_after_a_rescue_follows_the_rescue_plans_second_step() {
    let rec = run(lg_rhp(5, Some(3)));
    assert!(rec.summary.completed, "{:?}", rec.summary);
    for c in &rec.cycles {
        assert!(c.converged(), "cycle {}: {}", c.index, c.result.status);
        let k = c.check.as_ref().expect("checked");
        assert!(k.passes, "cycle {}: {k:?}", c.index);
    }
    let rescued: Vec<usize> = rec
        .cycles
        .iter()
        .filter(|c| c.result.plan.landings.len() == 3)
        .map(|c| c.index)
        .collect();
    assert!(!rescued.is_empty(), "no cycle was rescued");
    for &r in &rescued {
        let (c, next) = (&rec.cycles[r], &rec.cycles[r + 1]);
        let starts: Vec<&str> = next.attempts.iter().map(|a| a.start.as_str()).collect();
        assert_eq!(starts[0], RESCUE_STEP, "cycle {}: {starts:?}", r + 1);
        let lo = next.problem.local_objective.as_ref().expect("guided");
        let plan = &c.result.plan;
        assert_eq!(lo.com, plan.knots[48].com);
        assert_eq!(lo.com_vel, plan.knots[48].com_vel);
        assert_eq!(lo.ang_mom, plan.knots[48].ang_mom);
        assert_eq!(lo.landing, plan.landings[1]);
        assert_eq!(lo.durations.as_slice(), &plan.durations[3..6]);
        assert_eq!(lo.terminal_viability, None);
        // it starts where the rescue's first step ended, on the patch of its second
        assert_eq!(next.problem.state.com, plan.knots[24].com);
        // and its plan stays close to the step it follows (the objective's 1e4 pull)
        let end = &next.result.plan.knots[24].com;
        let d = (0..3)
            .map(|i| (end[i] - lo.com[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(
            d < 0.05,
            "cycle {}: ends {d:.3} m from the rescue's step",
            r + 1
        );
    }
    // the oracle guides every other cycle, with the viability rows
    for c in rec
        .cycles
        .iter()
        .filter(|c| !rescued.iter().any(|&r| c.index == r || c.index == r + 1))
    {
        let lo = c.problem.local_objective.as_ref().expect("guided");
        assert_eq!(lo.terminal_viability, Some(0.28), "cycle {}", c.index);
    }
    // a 2-step rescue's second step is not followed
    let two = run(lg_rhp(5, Some(2)));
    for c in &two.cycles {
        assert!(
            c.attempts.iter().all(|a| a.start != RESCUE_STEP),
            "cycle {}",
            c.index
        );
    }
}

/// A terrain edit ahead of a rescued cycle drops the rescue's step (planned on the old patches):
/// the next cycle goes back to the oracle; an edit that changes nothing ahead keeps it.
#[test]
fn an_edit_ahead_drops_the_rescues_step() {
    let path = repo().join("terrains/cs1/validation/cs1-seed-74.json");
    let oracle = load_default_oracle(&repo().join("oracles/default")).unwrap();
    let first_start = |edit: bool| {
        let file = TerrainFile::read(&path).unwrap();
        let mut ep = Episode::with_oracle(file.clone(), lg_rhp(5, Some(3)), Some(oracle.clone()))
            .expect("valid episode");
        // up to the first rescued cycle
        loop {
            let c = ep.step().expect("no malformed cycle").expect("a cycle");
            assert!(c.converged(), "cycle {}", c.index);
            if c.result.plan.landings.len() == 3 {
                break;
            }
        }
        let r = ep.cycles().len();
        let mut edited = file;
        if edit {
            // the patch after next moves up by a millimetre
            for v in &mut edited.patches[r + 1] {
                v[2] += 1e-3;
            }
        }
        ep.update_terrain(edited).expect("a valid edit");
        let c = ep.step().expect("no malformed cycle").expect("a cycle");
        c.attempts[0].start.clone()
    };
    assert_eq!(first_start(false), RESCUE_STEP);
    assert_ne!(first_start(true), RESCUE_STEP);
}

#[test]
fn a_rescue_is_only_for_lg_rhp_and_takes_a_long_horizon() {
    let mut long = EpisodeConfig::long(2, 3);
    long.rescue = Some(2);
    let e = long.validate().unwrap_err().to_string();
    assert!(e.contains("rescue: only LG-RHP"), "{e}");
    for k in [0, 1, 9] {
        let e = lg_rhp(3, Some(k)).validate().unwrap_err().to_string();
        assert!(e.contains(&format!("rescue: a {k}-step horizon")), "{e}");
    }
    assert!(lg_rhp(3, Some(3)).validate().is_ok());
}

/// lgrhp's LG-RHP is the default variant (`LgRhpVariant::default()`, what `--method lg-rhp`
/// and the server's requests get): terminal viability 0.28 s, the phase limits and the rescue
/// whose horizon the episode chooses by terrain (2 steps on moderate terrain, 3 on a slope
/// steeper than 15°); `authors` is the LG-RHP as published; 0 turns one option off; a long
/// horizon's configuration is never touched.
#[test]
fn lgrhps_lg_rhp_is_the_default_variant_and_its_rescue_horizon_follows_the_terrain() {
    use lgrhp_rhp::{default_rescue, LgRhpVariant, DEFAULT_VIABILITY_S};
    let bare = || EpisodeConfig {
        phase_limits: false,
        viability: None,
        rescue: None,
        ..lg_rhp(3, None)
    };
    let with = |v: LgRhpVariant| {
        let mut c = bare();
        v.apply(&mut c);
        (c.viability, c.phase_limits, c.rescue, c.rescue_auto)
    };
    assert_eq!(
        with(LgRhpVariant::default()),
        (Some(DEFAULT_VIABILITY_S), true, None, true)
    );
    let authors = LgRhpVariant {
        authors: true,
        ..Default::default()
    };
    assert_eq!(with(authors), (None, false, None, false));
    assert_eq!(
        with(LgRhpVariant {
            viability: Some(0.1),
            rescue: Some(4),
            ..authors
        }),
        (Some(0.1), false, Some(4), false)
    );
    assert_eq!(
        with(LgRhpVariant {
            viability: Some(0.0),
            phase_limits: Some(false),
            rescue: Some(0),
            ..Default::default()
        }),
        (None, false, None, false)
    );
    let mut long = EpisodeConfig::long(2, 3);
    let before = serde_json::to_string(&long).unwrap();
    LgRhpVariant::default().apply(&mut long);
    assert_eq!(serde_json::to_string(&long).unwrap(), before);

    // the episode names the horizon it chose in its own configuration (and so in its record)
    let oracle = load_default_oracle(&repo().join("oracles/default")).unwrap();
    let mut auto = bare();
    LgRhpVariant::default().apply(&mut auto);
    for (path, steps) in [
        ("terrains/cs1/validation/cs1-seed-74.json", 2),
        ("terrains/cs2/validation/cs2-seed-1004.json", 3),
    ] {
        let file = TerrainFile::read(&repo().join(path)).unwrap();
        let terrain = file.validate().unwrap();
        assert_eq!(default_rescue(&terrain), steps, "{path}");
        let ep = Episode::with_oracle(file, auto.clone(), Some(oracle.clone())).unwrap();
        assert_eq!(ep.config().rescue, Some(steps), "{path}");
        assert!(ep.config().rescue_auto);
    }
    // an explicit horizon wins over the choice
    let mut three = bare();
    LgRhpVariant {
        rescue: Some(3),
        ..Default::default()
    }
    .apply(&mut three);
    let file = TerrainFile::read(&repo().join("terrains/cs1/validation/cs1-seed-74.json")).unwrap();
    let ep = Episode::with_oracle(file, three, Some(oracle)).unwrap();
    assert_eq!(ep.config().rescue, Some(3));
    // the automatic rescue is LG-RHP's alone
    let long_auto = EpisodeConfig {
        rescue_auto: true,
        ..EpisodeConfig::long(2, 3)
    };
    let e = long_auto.validate().unwrap_err().to_string();
    assert!(e.contains("only LG-RHP"), "{e}");
}
