//! Training: the network learns a known function, training is deterministic for a seed, and
//! the validation split keeps groups whole.

mod common;

use std::collections::BTreeSet;

use lgrhp_oracle::{train, validation_split, OracleError, TrainConfig};

fn small_config() -> TrainConfig {
    TrainConfig {
        hidden: vec![64, 64],
        batch_size: 64,
        max_epochs: 100,
        patience: 20,
        ..TrainConfig::default()
    }
}

#[test]
fn learns_a_smooth_function() {
    let f = common::Function::new();
    let data = f.dataset(60, 100, 1);
    let cfg = small_config();
    let mut epochs_seen = 0;
    let (oracle, report) = train(&data, &cfg, &mut |log| {
        epochs_seen += 1;
        assert_eq!(log.epoch, epochs_seen);
    })
    .expect("train");
    assert_eq!(epochs_seen, report.curve.len());
    assert_eq!(report.train_rows + report.val_rows, data.len());

    let split = validation_split(&data.groups, cfg.validation_fraction, cfg.seed).unwrap();
    assert_eq!(split.val.len(), report.val_rows);
    assert_eq!(split.val_groups, report.val_groups);
    let variance = common::mean_output_variance(&data, &split.val);
    let first = report.curve[0].val_loss;
    println!(
        "output variance {variance:.4}, val loss: epoch 1 {first:.4}, best (epoch {}) {:.5}, {} epochs",
        report.best_epoch,
        report.best_val_loss,
        report.curve.len()
    );
    assert!(
        report.best_val_loss < 0.02 * variance,
        "best validation MSE {} is not far below the output variance {variance}",
        report.best_val_loss
    );
    // The kept weights are those of the best epoch, and the plain-loop inference agrees with
    // candle's forward pass that measured it.
    let best = &report.curve[report.best_epoch - 1];
    assert_eq!(best.val_loss, report.best_val_loss);
    assert!(report
        .curve
        .iter()
        .all(|e| e.val_loss >= report.best_val_loss));
    let mse = common::oracle_mse(&oracle, &data, &split.val);
    assert!(
        (mse - report.best_val_loss).abs() <= 1e-4 * report.best_val_loss,
        "oracle MSE {mse} vs reported {}",
        report.best_val_loss
    );
}

#[test]
fn losses_are_in_original_units_with_and_without_standardisation() {
    let f = common::Function::new();
    let data = f.dataset(10, 60, 2);
    let split = validation_split(&data.groups, 0.2, 0).unwrap();
    for standardise in [true, false] {
        let cfg = TrainConfig {
            hidden: vec![32],
            max_epochs: 3,
            standardise,
            learning_rate: 1e-4,
            ..TrainConfig::default()
        };
        let (oracle, report) = train(&data, &cfg, &mut |_| {}).expect("train");
        assert_eq!(oracle.normalisation().standardised, standardise);
        let mse = common::oracle_mse(&oracle, &data, &split.val);
        assert!(
            (mse - report.best_val_loss).abs() <= 1e-4 * report.best_val_loss,
            "standardise {standardise}: oracle MSE {mse} vs reported {}",
            report.best_val_loss
        );
    }
}

#[test]
fn training_is_deterministic_for_a_seed() {
    let f = common::Function::new();
    let data = f.dataset(10, 60, 3);
    // Wide layers, so that candle's matrix products are large enough to run multithreaded.
    let cfg = TrainConfig {
        hidden: vec![256, 256],
        batch_size: 128,
        max_epochs: 3,
        seed: 7,
        ..TrainConfig::default()
    };
    let (a, ra) = train(&data, &cfg, &mut |_| {}).unwrap();
    let (b, rb) = train(&data, &cfg, &mut |_| {}).unwrap();
    assert_eq!(ra, rb, "reports differ between two runs with the same seed");
    assert_eq!(a.weights(), b.weights(), "weights differ between two runs");
    let input = [0.25f64; 85];
    assert_eq!(a.predict(&input).unwrap(), b.predict(&input).unwrap());

    let other = TrainConfig { seed: 8, ..cfg };
    let (c, _) = train(&data, &other, &mut |_| {}).unwrap();
    assert_ne!(
        a.weights(),
        c.weights(),
        "another seed gives the same weights"
    );
}

#[test]
fn validation_split_keeps_groups_whole() {
    // 25 groups of uneven sizes, rows interleaved.
    let mut groups = Vec::new();
    for r in 0..2000u64 {
        groups.push(77 + (r * r + 3 * r) % 25);
    }
    for seed in 0..5 {
        let split = validation_split(&groups, 0.2, seed).unwrap();
        assert_eq!(split.train.len() + split.val.len(), groups.len());
        let train_groups: BTreeSet<u64> = split.train.iter().map(|&i| groups[i]).collect();
        let val_groups: BTreeSet<u64> = split.val.iter().map(|&i| groups[i]).collect();
        assert!(
            train_groups.is_disjoint(&val_groups),
            "a group on both sides"
        );
        assert_eq!(val_groups.into_iter().collect::<Vec<_>>(), split.val_groups);
        assert!(!train_groups.is_empty() && !split.val_groups.is_empty());
        // The requested share to within half the largest group.
        let mut sizes = std::collections::BTreeMap::new();
        for g in &groups {
            *sizes.entry(*g).or_insert(0usize) += 1;
        }
        let largest = *sizes.values().max().unwrap() as f64;
        let target = 0.2 * groups.len() as f64;
        let off = (split.val.len() as f64 - target).abs();
        assert!(
            off <= largest / 2.0,
            "{} validation rows for a target of {target}",
            split.val.len()
        );
        // Every index once, ascending.
        assert!(split.train.windows(2).all(|w| w[0] < w[1]));
        assert!(split.val.windows(2).all(|w| w[0] < w[1]));
        // Deterministic.
        assert_eq!(split, validation_split(&groups, 0.2, seed).unwrap());
    }
    assert_ne!(
        validation_split(&groups, 0.2, 0).unwrap().val_groups,
        validation_split(&groups, 0.2, 1).unwrap().val_groups
    );
    // Two groups: one on each side, whatever the fraction.
    let two = [5u64, 5, 6, 6, 6];
    for fraction in [0.01, 0.5, 0.99] {
        let s = validation_split(&two, fraction, 0).unwrap();
        assert_eq!(s.val_groups.len(), 1);
        assert!(!s.train.is_empty());
    }
    // One group cannot be split.
    let err = validation_split(&[4, 4, 4], 0.2, 0).unwrap_err();
    assert!(
        err.to_string().contains("at least 2 distinct groups"),
        "{err}"
    );
}

fn train_err(data: &lgrhp_oracle::Dataset, cfg: &TrainConfig) -> OracleError {
    match train(data, cfg, &mut |_| {}) {
        Ok(_) => panic!("training was accepted"),
        Err(e) => e,
    }
}

#[test]
fn bad_configurations_and_data_are_refused() {
    let f = common::Function::new();
    let data = f.dataset(4, 10, 4);
    let cases = [
        (
            TrainConfig {
                hidden: vec![8, 0],
                ..TrainConfig::default()
            },
            "hidden[1] is 0",
        ),
        (
            TrainConfig {
                learning_rate: f64::NAN,
                ..TrainConfig::default()
            },
            "learning_rate",
        ),
        (
            TrainConfig {
                batch_size: 0,
                ..TrainConfig::default()
            },
            "batch_size",
        ),
        (
            TrainConfig {
                max_epochs: 0,
                ..TrainConfig::default()
            },
            "max_epochs",
        ),
        (
            TrainConfig {
                validation_fraction: 1.0,
                ..TrainConfig::default()
            },
            "validation_fraction",
        ),
    ];
    for (cfg, needle) in cases {
        let err = train_err(&data, &cfg);
        assert!(matches!(err, OracleError::InvalidConfig(_)), "{err}");
        assert!(err.to_string().contains(needle), "{err}");
    }
    let mut bad = data.clone();
    bad.outputs[3 * 14 + 2] = f32::NAN;
    let err = train_err(&bad, &TrainConfig::default());
    assert!(
        err.to_string()
            .contains("outputs row 3 column 2 is not finite"),
        "{err}"
    );
    let mut bad = data.clone();
    bad.groups.pop();
    let err = train_err(&bad, &TrainConfig::default());
    assert!(err.to_string().contains("groups"), "{err}");
    let err = train_err(
        &data,
        &TrainConfig {
            learning_rate: 1e30,
            hidden: vec![8],
            ..TrainConfig::default()
        },
    );
    assert!(matches!(err, OracleError::Diverged { .. }), "{err}");
}

#[test]
fn train_config_json_defaults_missing_fields() {
    let cfg: TrainConfig = serde_json::from_str(r#"{"hidden": [16], "seed": 3}"#).unwrap();
    assert_eq!(
        cfg,
        TrainConfig {
            hidden: vec![16],
            seed: 3,
            ..TrainConfig::default()
        }
    );
    let d = TrainConfig::default();
    assert_eq!(d.hidden, vec![256; 4]);
    assert_eq!(
        (d.learning_rate, d.batch_size, d.max_epochs, d.patience),
        (1e-3, 256, 400, 30)
    );
    assert_eq!(
        (d.validation_fraction, d.standardise, d.seed),
        (0.2, true, 0)
    );
}

/// Bimodal targets: output 13 is `0.5 u₁` plus `+D` or `−D`, drawn at random with
/// probability 0.85 for `+D` where `u₀ > 0` and 0.15 elsewhere. The MSE head predicts the
/// conditional mean (about ±0.7 D), a value no target has; a mixture head predicts the more
/// probable mode.
#[test]
fn a_mixture_head_predicts_a_mode_where_the_mse_head_averages() {
    use rand::{Rng, SeedableRng};
    const D: f64 = 3.0;
    let f = common::Function::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut data = lgrhp_oracle::Dataset::new();
    let mut us = Vec::new();
    for g in 0..40 {
        for _ in 0..60 {
            let mut u = [0.0; lgrhp_oracle::INPUT_DIM];
            for v in u.iter_mut() {
                *v = rng.gen_range(-1.0..1.0);
            }
            let (x, mut y) = f.row(&u);
            let p_plus = if u[0] > 0.0 { 0.85 } else { 0.15 };
            y[13] = 0.5 * u[1] + if rng.gen_bool(p_plus) { D } else { -D };
            data.push(&x, &y, 1000 + g);
            us.push(u);
        }
    }
    let plain = small_config();
    let mixture = TrainConfig {
        mixture_components: 2,
        max_epochs: 300,
        patience: 60,
        ..small_config()
    };
    let (mse_oracle, _) = train(&data, &plain, &mut |_| {}).expect("train plain");
    let (mix_oracle, report) = train(&data, &mixture, &mut |_| {}).expect("train mixture");
    assert!(report.curve.iter().all(|e| e.val_nll.is_some()));
    // Fresh points away from the boundary u₀ = 0: the distance of the prediction of output 13
    // to the nearer mode, relative to D.
    let (mut mse_gap, mut mix_gap, mut right_mode, n) = (0.0, 0.0, 0, 200);
    for i in 0..n {
        let mut u = [0.0; lgrhp_oracle::INPUT_DIM];
        for v in u.iter_mut() {
            *v = rng.gen_range(-1.0..1.0);
        }
        u[0] = if i % 2 == 0 { 0.6 } else { -0.6 };
        let (x, _) = f.row(&u);
        let base = 0.5 * u[1];
        let gap = |p: f64| ((p - base - D).abs().min((p - base + D).abs())) / D;
        let pm = mse_oracle.predict(&x).unwrap()[13];
        let px = mix_oracle.predict(&x).unwrap()[13];
        mse_gap += gap(pm) / n as f64;
        mix_gap += gap(px) / n as f64;
        if (px - base).signum() == u[0].signum() {
            right_mode += 1;
        }
        let comps = mix_oracle.predict_components(&x).unwrap();
        assert_eq!(comps.len(), 2);
        assert!((comps.iter().map(|c| c.0).sum::<f64>() - 1.0).abs() < 1e-9);
        assert!(comps[0].0 >= comps[1].0);
        assert_eq!(comps[0].1, mix_oracle.predict(&x).unwrap());
    }
    println!("mean distance to the nearer mode / D: MSE head {mse_gap:.3}, mixture {mix_gap:.3}; right mode {right_mode}/{n}");
    assert!(
        mse_gap > 0.2,
        "the MSE head should average the modes ({mse_gap})"
    );
    assert!(
        mix_gap < 0.5 * mse_gap,
        "the mixture should sit on a mode ({mix_gap} vs {mse_gap})"
    );
    assert!(
        right_mode >= 170,
        "the more probable mode in {right_mode}/{n}"
    );

    // A learned σ lets one component turn into a broad catch-all that sits between the modes:
    // the reason the default σ is fixed.
    let learned = TrainConfig {
        mixture_sigma: None,
        ..mixture
    };
    let (learned_oracle, _) = train(&data, &learned, &mut |_| {}).expect("train learned σ");
    let x = f.row(&[0.6; lgrhp_oracle::INPUT_DIM]).0;
    let comps = learned_oracle.predict_components(&x).unwrap();
    println!(
        "learned σ, components at u = 0.6: {:?}",
        comps.iter().map(|c| (c.0, c.1[13])).collect::<Vec<_>>()
    );
    let mode = 0.5 * 0.6 + D;
    assert!(
        (comps[0].1[13] - mode).abs() > 0.2 * D,
        "with a learned σ the most probable component was expected off the mode {mode}: {}",
        comps[0].1[13]
    );

    // A mixture model directory round-trips, as format version 2 (a plain one stays 1).
    let dir = common::temp_dir("mixture-roundtrip");
    mix_oracle
        .save(&dir, &report, serde_json::Value::Null)
        .unwrap();
    let back = lgrhp_oracle::Oracle::load(&dir).unwrap();
    assert_eq!(back.config().mixture_components, 2);
    assert_eq!(back.config().format_version, 2);
    assert_eq!(back.predict(&x).unwrap(), mix_oracle.predict(&x).unwrap());
    assert_eq!(mse_oracle.config().format_version, 1);
    let csv = std::fs::read_to_string(dir.join("training_curve.csv")).unwrap();
    assert!(
        csv.starts_with("epoch,train_loss,val_loss,train_nll,val_nll\n"),
        "{csv:.80}"
    );
}
