//! The oracle's features and targets (formulation §5): the targets of a real plan, turned back
//! into a local objective, give the plan's own end state, landing point and durations; the
//! features do not change when the whole world is translated; bad predictions are errors.

use lgrhp_rhp::dataset::{record_points, record_states};
use lgrhp_rhp::features::{features, local_objective, targets, PredictionError, OUTPUT_DIM};
use lgrhp_rhp::{Episode, EpisodeConfig};
use lgrhp_terrain::file::TerrainFile;
use serde_json::Value;

fn demo(name: &str) -> TerrainFile {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../terrains/demo")
        .join(name);
    TerrainFile::read(&p).unwrap()
}

fn close(a: &[f64], b: &[f64], tol: f64, what: &str) {
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol, "{what}: {a:?} vs {b:?}");
    }
}

#[test]
fn targets_of_a_plan_map_back_to_the_plan() {
    let file = demo("moderate.json");
    let mut ep = Episode::new(file, EpisodeConfig::long(2, 3)).unwrap();
    ep.run(None, |_| {}).unwrap();
    let rec = ep.record();
    assert!(rec.summary.converged_cycles >= 2, "{:?}", rec.summary);
    let t = rec.terrain.validate().unwrap();
    let states = record_states(&rec).unwrap();
    let points = record_points(&rec).unwrap();
    assert_eq!(points.len(), rec.summary.converged_cycles);
    for (c, (state, (x, y))) in rec.cycles.iter().zip(states.iter().zip(&points)) {
        let plan = &c.result.plan;
        assert_eq!(&features(state, &t).unwrap(), x);
        assert_eq!(&targets(state, &t, plan).unwrap(), y);
        // the stance foot is the origin of W_Σ: the swing flag and foot positions agree
        assert_eq!(x[12], if state.swing_left { 1.0 } else { 0.0 });
        let lo = local_objective(state, &t, y, 0.6, false).unwrap();
        let k = &plan.knots[24];
        close(&lo.com, &k.com, 1e-9, "com");
        close(&lo.com_vel, &k.com_vel, 1e-9, "com_vel");
        close(&lo.ang_mom, &k.ang_mom, 1e-9, "ang_mom");
        close(&lo.landing, &plan.landings[0], 1e-9, "landing");
        close(&lo.durations, &plan.durations[..3], 0.0, "durations");
        // α of a landing inside its patch lies in [0, 1]
        assert!(
            (0.0..=1.0).contains(&y[9]) && (0.0..=1.0).contains(&y[10]),
            "α {y:?}"
        );
    }
}

fn shift(v: &mut Value, d: [f64; 3]) {
    let arr = v.as_array_mut().unwrap();
    for (i, x) in arr.iter_mut().enumerate() {
        *x = Value::from(x.as_f64().unwrap() + d[i]);
    }
}

#[test]
fn features_do_not_depend_on_where_the_world_is() {
    let file = demo("moderate.json");
    let mut v = serde_json::to_value(&file).unwrap();
    let d = [1.5, -2.0, 0.25];
    for key in ["left_patch", "right_patch"] {
        for p in v["start"][key].as_array_mut().unwrap() {
            shift(p, d);
        }
    }
    for key in ["left", "right"] {
        shift(&mut v["start"]["feet"][key], d);
    }
    shift(&mut v["start"]["com"], d);
    for patch in v["patches"].as_array_mut().unwrap() {
        for p in patch.as_array_mut().unwrap() {
            shift(p, d);
        }
    }
    let moved: TerrainFile = serde_json::from_value(v).unwrap();
    let (a, b) = (file.validate().unwrap(), moved.validate().unwrap());
    let sa = lgrhp_rhp::state::RobotState::initial(&a);
    let sb = lgrhp_rhp::state::RobotState::initial(&b);
    close(
        &features(&sa, &a).unwrap(),
        &features(&sb, &b).unwrap(),
        1e-12,
        "features",
    );
}

#[test]
fn bad_predictions_are_errors() {
    let t = demo("moderate.json").validate().unwrap();
    let s = lgrhp_rhp::state::RobotState::initial(&t);
    let mut y = [0.5; OUTPUT_DIM];
    y[4] = f64::NAN;
    assert!(matches!(
        local_objective(&s, &t, &y, 0.6, false),
        Err(PredictionError::NotFinite { index: 4, .. })
    ));
    let mut y = [0.5; OUTPUT_DIM];
    y[12] = -0.1;
    let e = local_objective(&s, &t, &y, 0.6, false).unwrap_err();
    assert!(e.to_string().contains("phase 1"), "{e}");
}
