//! Incremental training's pieces (formulation §6): the unseen states of a failed episode, an
//! episode started from one of them, and the trimming of a recovery against the ground truth.

use std::path::Path;

use lgrhp_rhp::dataset::{record_points, record_states, Part};
use lgrhp_rhp::incremental::{recover, trimmed_length, unseen_states, REJOIN_THRESHOLD};
use lgrhp_rhp::{Episode, EpisodeConfig, WarmStart};
use lgrhp_terrain::file::TerrainFile;

fn terrain(name: &str) -> TerrainFile {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../terrains/demo")
        .join(name);
    TerrainFile::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The ground-truth-like planner of the test: n = 2, cold starts, no wall-clock limit, so that
/// two runs over the same cycle are identical.
fn config(cycles: usize) -> EpisodeConfig {
    let mut c = EpisodeConfig::long(2, cycles);
    c.warm_start = WarmStart::Cold;
    c.preset = "data".into();
    c
}

#[test]
fn trimming_keeps_the_cycles_before_the_recovery_rejoins() {
    let t = REJOIN_THRESHOLD;
    // rejoins at cycle 2: cycles 0 and 1 are the recovery
    assert_eq!(trimmed_length(&[0.3, 0.1, 0.05, 0.01], 4, t), 2);
    // already on the ground truth: at least one point
    assert_eq!(trimmed_length(&[0.01, 0.3], 2, t), 1);
    // never rejoins: everything
    assert_eq!(trimmed_length(&[0.3, 0.2, 0.1], 3, t), 3);
    // the ground truth ended before the recovery did: all its cycles
    assert_eq!(trimmed_length(&[0.3], 4, t), 4);
    // the threshold is inclusive
    assert_eq!(trimmed_length(&[0.2, t], 2, t), 1);
}

#[test]
fn a_recovery_from_a_state_of_the_ground_truth_retraces_it() {
    let file = terrain("moderate.json");
    let mut ep = Episode::new(file.clone(), config(4)).expect("valid episode");
    ep.run(None, |_| {}).expect("no malformed cycle");
    let rec = ep.record();
    assert!(rec.summary.completed, "{:?}", rec.summary);
    let points = record_points(&rec).unwrap();
    let states = record_states(&rec).unwrap();
    assert_eq!(states.len(), 5);
    let gt = Part {
        seed: 3,
        terrain: file.name.clone(),
        completed: true,
        converged_cycles: 4,
        config_hash: String::new(),
        inputs: points.iter().map(|(x, _)| x.to_vec()).collect(),
        outputs: points.iter().map(|(_, y)| y.to_vec()).collect(),
    };

    // pretend the episode failed at cycle 3: the unseen states are those of cycles 2 and 1
    let mut failed = rec.clone();
    failed.cycles.truncate(3);
    failed.summary.completed = false;
    failed.summary.converged_cycles = 3;
    let unseen = unseen_states(&failed, 3, &[1, 2, 5], 1).unwrap();
    let at: Vec<usize> = unseen.iter().map(|u| u.state.cycle).collect();
    assert_eq!(
        at,
        vec![2, 1],
        "N = 5 reaches before the start and is skipped"
    );
    assert_eq!(unseen[0].state, states[2]);
    assert_eq!(unseen[1].key(), "3-f3-b2");
    // start_index bounds how early a recovery may start
    assert_eq!(unseen_states(&failed, 3, &[2], 2).unwrap().len(), 0);
    // a completed episode has no unseen state
    assert!(unseen_states(&rec, 3, &[1, 2], 1).unwrap().is_empty());

    // from cycle 1, the same planner retraces the ground truth: distance 0, one point kept
    let r = recover(&unseen[1], &config(2), &gt, REJOIN_THRESHOLD, false, None).unwrap();
    assert!(r.completed);
    assert_eq!((r.start_cycle, r.converged_cycles), (1, 2));
    assert_eq!(r.distances.len(), 2);
    assert!(r.distances.iter().all(|d| *d < 1e-12), "{:?}", r.distances);
    assert_eq!(r.inputs.len(), 1);
    assert_eq!(r.inputs[0], gt.inputs[1]);
    assert_eq!(r.outputs[0], gt.outputs[1]);
    // stopping at the rejoin plans one cycle only and keeps the same point
    let quick = recover(&unseen[1], &config(2), &gt, REJOIN_THRESHOLD, true, None).unwrap();
    assert!(quick.completed);
    assert_eq!(quick.converged_cycles, 1);
    assert_eq!(
        (quick.inputs.clone(), quick.outputs.clone()),
        (r.inputs.clone(), r.outputs.clone())
    );

    // the episode's own cycles carry the terrain's cycle indices and the plans of the original
    let mut from = Episode::from_state(file, config(2), None, states[1].clone()).unwrap();
    from.run(None, |_| {}).unwrap();
    let indices: Vec<usize> = from.cycles().iter().map(|c| c.index).collect();
    assert_eq!(indices, vec![1, 2]);
    assert_eq!(from.cycles()[1].result.plan, rec.cycles[2].result.plan);
    assert!(from.record().summary.completed);
    // budgets start with the second cycle of the episode
    assert!(from.cycles()[0].budget_s.is_none());
    assert_eq!(
        from.cycles()[1].budget_s,
        Some(from.cycles()[0].motion_s),
        "the budget of cycle 2 is the motion of cycle 1"
    );
}

/// An oracle whose every prediction has the same swing duration.
struct FixedSwing(f64);

impl lgrhp_rhp::Predictor for FixedSwing {
    fn predict(&self, _x: &[f64; 85]) -> Result<[f64; 14], String> {
        let mut y = [0.0; 14];
        y[2] = 0.85; // CoM height in the stance frame
        y[9] = 0.5;
        y[10] = 0.5;
        y[11] = 0.3;
        y[12] = self.0;
        y[13] = 0.3;
        Ok(y)
    }
}

/// A negative swing duration, and a positive one so short that even (1 + ε) d lies below the
/// formulation's 0.005 s minimum phase (seen in a CS2 incremental run, 0.00155 s; it used to
/// abort the whole run with "bounds of duration[2] are inconsistent"), and one above the
/// formulation's 3.3 s maximum (3.8 s, seen on a CS1 terrain with the inscribed friction
/// pyramid; the problem's validation used to abort the whole evaluation).
#[test]
fn an_unusable_prediction_is_a_failed_cycle_not_an_aborted_episode() {
    for swing in [-0.1, 0.0015, 3.8] {
        let mut cfg = EpisodeConfig::long(1, 3);
        cfg.method = lgrhp_rhp::Method::LgRhp {
            oracle: "fixed-swing".into(),
            slack: None,
        };
        let mut ep = Episode::with_oracle(
            terrain("flat.json"),
            cfg,
            Some(std::sync::Arc::new(FixedSwing(swing))),
        )
        .unwrap();
        ep.run(None, |_| {})
            .unwrap_or_else(|e| panic!("swing {swing}: the episode ends, it does not error: {e}"));
        let rec = ep.record();
        assert_eq!(rec.cycles.len(), 1, "swing {swing}");
        assert_eq!(
            rec.cycles[0].result.status, "invalid_prediction",
            "swing {swing}"
        );
        assert!(rec.cycles[0].predict_s.is_some());
        assert!(!rec.summary.completed);
        assert_eq!(rec.summary.failed_at, Some(0));
        assert_eq!(
            rec.summary.failure_status.map(|s| s.as_str()),
            Some("invalid_prediction")
        );
        // the record reads back
        let text = serde_json::to_string(&rec).unwrap();
        let back: lgrhp_rhp::EpisodeRecord = serde_json::from_str(&text).unwrap();
        assert_eq!(back.cycles[0].result.status, "invalid_prediction");
    }
}

/// With the phase limits the same too-short prediction is usable, and so are a zero and a
/// negative one (the oracle's output for 1014 in a CS2 evaluation, −0.136 s): their bounds fall
/// back to the phase's limits, so the cycle is planned. A NaN is never usable.
#[test]
fn a_too_short_prediction_is_clamped_by_the_phase_limits() {
    for swing in [0.0015, 0.0, -0.1] {
        let mut cfg = EpisodeConfig::long(1, 1);
        cfg.method = lgrhp_rhp::Method::LgRhp {
            oracle: "fixed-swing".into(),
            slack: None,
        };
        cfg.phase_limits = true;
        let mut ep = Episode::with_oracle(
            terrain("flat.json"),
            cfg,
            Some(std::sync::Arc::new(FixedSwing(swing))),
        )
        .unwrap();
        ep.run(None, |_| {}).unwrap();
        let rec = ep.record();
        assert_eq!(rec.cycles.len(), 1);
        assert_ne!(
            rec.cycles[0].result.status, "invalid_prediction",
            "swing {swing}"
        );
        let d = &rec.cycles[0].result.plan.durations;
        assert!(
            (0.7 - 1e-9..=1.2 + 1e-9).contains(&d[1]),
            "swing {swing}: {}",
            d[1]
        );
    }
    for phase_limits in [false, true] {
        assert!(!lgrhp_ocp::robot::lg_duration_usable(
            1,
            f64::NAN,
            0.15,
            phase_limits
        ));
        assert!(!lgrhp_ocp::robot::lg_duration_usable(
            1,
            f64::INFINITY,
            0.15,
            phase_limits
        ));
        // longer than the problem's bound (the oracle predicted 3.8 s on a CS1 terrain with the
        // inscribed pyramid; the problem's validation then aborted the whole evaluation)
        assert!(!lgrhp_ocp::robot::lg_duration_usable(
            1,
            3.8,
            0.15,
            phase_limits
        ));
        assert!(lgrhp_ocp::robot::lg_duration_usable(
            1,
            1.0,
            0.15,
            phase_limits
        ));
    }
}

/// An LG-RHP episode of `cycles` cycles with `oracle` (named "default") on the demo moderate
/// terrain, its configuration adjusted by `adjust`; the record.
fn shipped_oracle_episode(
    oracle: &lgrhp_oracle::Oracle,
    cycles: usize,
    adjust: impl FnOnce(&mut EpisodeConfig),
) -> lgrhp_rhp::EpisodeRecord {
    let mut cfg = EpisodeConfig::long(1, cycles);
    cfg.method = lgrhp_rhp::Method::LgRhp {
        oracle: "default".into(),
        slack: None,
    };
    adjust(&mut cfg);
    let mut ep = Episode::with_oracle(
        terrain("moderate.json"),
        cfg,
        Some(std::sync::Arc::new(oracle.clone())),
    )
    .unwrap();
    ep.run(None, |_| {}).unwrap();
    ep.record()
}

#[test]
fn phase_limits_keep_lg_rhp_durations_within_the_long_horizons_limits() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../oracles/default");
    let oracle = lgrhp_oracle::Oracle::load(&dir).expect("the shipped oracle");
    let run = |limits: bool| {
        shipped_oracle_episode(&oracle, 3, |cfg| {
            cfg.preset = "data".into();
            cfg.phase_limits = limits;
        })
    };
    let within = |d: &[f64]| {
        (0.05 - 1e-9..=0.5 + 1e-9).contains(&d[0])
            && (0.7 - 1e-9..=1.2 + 1e-9).contains(&d[1])
            && (0.05 - 1e-9..=0.5 + 1e-9).contains(&d[2])
    };
    let limited = run(true);
    assert!(limited.summary.completed, "{:?}", limited.summary);
    for c in &limited.cycles {
        assert_eq!(
            c.problem.local_objective.as_ref().unwrap().phase_limits,
            Some(true)
        );
        let d = &c.result.plan.durations;
        assert!(within(d), "cycle {}: durations {d:?}", c.index);
        assert!(c.check.as_ref().unwrap().passes, "{:?}", c.check);
    }
    // without them (the authors'), the 1-step TO stretches the phases beyond the limits
    let free = run(false);
    assert!(free
        .cycles
        .iter()
        .filter(|c| c.converged())
        .any(|c| !within(&c.result.plan.durations)));
}

/// A predictor that answers `v` everywhere.
struct Constant(f64);

impl lgrhp_rhp::Predictor for Constant {
    fn predict(&self, _x: &[f64; 85]) -> Result<[f64; 14], String> {
        Ok([self.0; 14])
    }
}

#[test]
fn an_ensemble_averages_its_members_and_passes_errors_on() {
    use lgrhp_rhp::{Ensemble, Predictor};
    use std::sync::Arc;
    let e = Ensemble(vec![
        Arc::new(Constant(1.0)),
        Arc::new(Constant(2.0)),
        Arc::new(Constant(6.0)),
    ]);
    assert_eq!(e.predict(&[0.0; 85]).unwrap(), [3.0; 14]);
    assert!(Ensemble(Vec::new()).predict(&[0.0; 85]).is_err());
    struct Failing;
    impl Predictor for Failing {
        fn predict(&self, _x: &[f64; 85]) -> Result<[f64; 14], String> {
            Err("broken".into())
        }
    }
    let e = Ensemble(vec![Arc::new(Constant(1.0)), Arc::new(Failing)]);
    assert_eq!(e.predict(&[0.0; 85]).unwrap_err(), "broken");
}

/// The guided warm start (LG-RHP's default): from cycle 2 on, the first attempt starts from the
/// two-back plan bent onto the state and the local objective — its knot 0 is the cycle's
/// initial state, its knot 24 the objective's state, its durations and landing the predicted
/// ones — and the episode plans the same steps as with the plain two-back start.
#[test]
fn the_guided_warm_start_begins_at_the_state_and_ends_at_the_objective() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../oracles/default");
    let oracle = lgrhp_oracle::Oracle::load(&dir).expect("the shipped oracle");
    let method = lgrhp_rhp::Method::LgRhp {
        oracle: "default".into(),
        slack: None,
    };
    assert_eq!(
        lgrhp_rhp::WarmStart::default_for(&method),
        lgrhp_rhp::WarmStart::Guided
    );
    let run = |warm: lgrhp_rhp::WarmStart| {
        shipped_oracle_episode(&oracle, 5, |cfg| cfg.warm_start = warm)
    };
    let guided = run(lgrhp_rhp::WarmStart::Guided);
    let plain = run(lgrhp_rhp::WarmStart::TwoBack);
    assert!(guided.summary.completed && plain.summary.completed);
    for (g, p) in guided.cycles.iter().zip(&plain.cycles).skip(2) {
        assert_eq!(g.attempts[0].start, "guided", "cycle {}", g.index);
        assert_eq!(p.attempts[0].start, "two-back", "cycle {}", p.index);
        let w = g.problem.warm_start.as_ref().expect("a warm start");
        let lo = g.problem.local_objective.as_ref().unwrap();
        let s = &g.problem.state;
        let close = |a: [f64; 3], b: [f64; 3]| (0..3).all(|i| (a[i] - b[i]).abs() < 1e-9);
        assert!(close(w.knots[0].com, s.com) && close(w.knots[0].com_vel, s.com_vel));
        assert!(close(w.knots[24].com, lo.com) && close(w.knots[24].ang_mom, lo.ang_mom));
        assert_eq!(w.durations, lo.durations.to_vec());
        assert_eq!(w.landings, vec![lo.landing]);
        assert!(g.check.as_ref().unwrap().passes, "{:?}", g.check);
        // the same step, whichever start (a local solver may end in another local optimum;
        // on this terrain it does not)
        let (a, b) = (&g.result.plan.landings[0], &p.result.plan.landings[0]);
        assert!(
            (0..3).all(|i| (a[i] - b[i]).abs() < 1e-4),
            "cycle {}: landing {a:?} vs {b:?}",
            g.index
        );
    }
}
