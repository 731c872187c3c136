//! A cancel flag stops an episode inside the solve in progress, not after its cycle.

use lgrhp_rhp::dataset::ground_truth_config;
use lgrhp_sqp::Cancel;

fn moderate() -> lgrhp_terrain::file::TerrainFile {
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../terrains/demo/moderate.json");
    serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
}

/// The first cycle of a long n = 4 rollout from a cold start takes many SQP iterations (more
/// than a second on one core); the flag is set 50 ms in. Were it only checked between cycles,
/// that cycle would be recorded.
#[test]
fn a_cancel_during_a_solve_ends_the_episode_without_its_cycle() {
    let mut ep = lgrhp_rhp::Episode::new(moderate(), ground_truth_config(4, 3)).unwrap();
    let cancel = Cancel::new();
    let setter = cancel.clone();
    let t = std::thread::spawn(move || {
        std::thread::sleep(std::time::Duration::from_millis(50));
        setter.set();
    });
    ep.run(Some(&cancel), |_| {}).expect("the episode runs");
    t.join().unwrap();
    let rec = ep.record();
    assert!(rec.summary.cancelled, "{:?}", rec.summary);
    assert!(!rec.summary.completed, "{:?}", rec.summary);
    assert!(
        rec.cycles.is_empty(),
        "{} cycles recorded",
        rec.cycles.len()
    );
}

#[test]
fn an_unset_flag_changes_nothing() {
    let cancel = Cancel::new();
    let mut a = lgrhp_rhp::Episode::new(moderate(), ground_truth_config(2, 2)).unwrap();
    a.run(Some(&cancel), |_| {}).unwrap();
    let mut b = lgrhp_rhp::Episode::new(moderate(), ground_truth_config(2, 2)).unwrap();
    b.run(None, |_| {}).unwrap();
    let (ra, rb) = (a.record(), b.record());
    assert!(ra.summary.completed && !ra.summary.cancelled);
    assert_eq!(ra.cycles.len(), rb.cycles.len());
    for (x, y) in ra.cycles.iter().zip(&rb.cycles) {
        assert_eq!(x.result.objective.to_bits(), y.result.objective.to_bits());
    }
}
