//! Model directories: save → load → predict, and clear errors for bad inputs and bad files.

mod common;

use std::fs;
use std::path::Path;

use lgrhp_oracle::{train, Oracle, OracleError, TrainConfig, TrainReport, INPUT_DIM};

fn trained(standardise: bool) -> (Oracle, TrainReport, lgrhp_oracle::Dataset) {
    let f = common::Function::new();
    let data = f.dataset(8, 40, 11);
    let cfg = TrainConfig {
        hidden: vec![32, 16],
        max_epochs: 4,
        batch_size: 32,
        standardise,
        ..TrainConfig::default()
    };
    let (oracle, report) = train(&data, &cfg, &mut |_| {}).expect("train");
    (oracle, report, data)
}

fn saved(name: &str) -> (Oracle, std::path::PathBuf) {
    let (oracle, report, _) = trained(true);
    let dir = common::temp_dir(name);
    oracle
        .save(&dir, &report, serde_json::json!({"data": "synthetic"}))
        .expect("save");
    (oracle, dir)
}

fn load_err(dir: &Path) -> String {
    match Oracle::load(dir) {
        Ok(_) => panic!("{} loaded", dir.display()),
        Err(e) => e.to_string(),
    }
}

#[test]
fn save_load_predict_round_trip() {
    for standardise in [true, false] {
        let (oracle, report, data) = trained(standardise);
        let dir = common::temp_dir(&format!("roundtrip-{standardise}"));
        oracle
            .save(
                &dir,
                &report,
                serde_json::json!({"data": "synthetic", "best_epoch": -1}),
            )
            .expect("save");
        for file in [
            "model.safetensors",
            "config.json",
            "normalisation.json",
            "training_curve.csv",
            "training_curve.svg",
            "manifest.json",
        ] {
            assert!(dir.join(file).is_file(), "{file} missing");
        }
        // No temporary file left behind.
        let names: Vec<String> = fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 6, "{names:?}");

        let loaded = Oracle::load(&dir).expect("load");
        assert_eq!(loaded.config(), oracle.config());
        assert_eq!(loaded.normalisation(), oracle.normalisation());
        assert_eq!(loaded.weights(), oracle.weights());
        assert_eq!(
            loaded.parameter_count(),
            85 * 32 + 32 + 32 * 16 + 16 + 16 * 14 + 14
        );

        let batch = loaded.predict_batch(&data.inputs).expect("predict_batch");
        assert_eq!(batch.len(), data.len() * 14);
        for r in (0..data.len()).step_by(7) {
            let mut x = [0.0f64; INPUT_DIM];
            for (dst, &v) in x.iter_mut().zip(data.input(r)) {
                *dst = v as f64;
            }
            let a = oracle.predict(&x).unwrap();
            let b = loaded.predict(&x).unwrap();
            for k in 0..14 {
                assert!(
                    (a[k] - b[k]).abs() <= 1e-6 * (1.0 + a[k].abs()),
                    "row {r} output {k}"
                );
                let c = batch[r * 14 + k] as f64;
                assert!(
                    (b[k] - c).abs() <= 1e-6 * (1.0 + b[k].abs()),
                    "row {r} output {k}: {} vs {c}",
                    b[k]
                );
            }
        }

        let manifest: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
        assert_eq!(manifest["data"], "synthetic");
        assert_eq!(manifest["best_epoch"], report.best_epoch);
        assert_eq!(manifest["best_val_loss"], report.best_val_loss);
        assert_eq!(manifest["train_rows"], report.train_rows);
        assert_eq!(manifest["val_rows"], report.val_rows);

        let config: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("config.json")).unwrap()).unwrap();
        assert_eq!(config["input_dim"], 85);
        assert_eq!(config["output_dim"], 14);
        assert_eq!(config["hidden"], serde_json::json!([32, 16]));
        assert_eq!(config["lgrhp_version"], lgrhp_oracle::LGRHP_VERSION);
        assert_eq!(config["train_config"]["max_epochs"], 4);

        let norm: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("normalisation.json")).unwrap())
                .unwrap();
        assert_eq!(norm["standardised"], standardise);
        assert_eq!(norm["input_std"].as_array().unwrap().len(), 85);
        assert_eq!(norm["output_mean"].as_array().unwrap().len(), 14);

        let csv = fs::read_to_string(dir.join("training_curve.csv")).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines[0], "epoch,train_loss,val_loss");
        assert_eq!(lines.len(), report.curve.len() + 1);
        let first: Vec<f64> = lines[1].split(',').map(|v| v.parse().unwrap()).collect();
        assert_eq!(
            first,
            vec![1.0, report.curve[0].train_loss, report.curve[0].val_loss]
        );

        let svg = fs::read_to_string(dir.join("training_curve.svg")).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert_eq!(svg.matches("<polyline").count(), 2);
        assert!(svg.contains("validation loss") && svg.contains("epoch"));

        // Saving again over the same directory works.
        loaded
            .save(&dir, &report, serde_json::Value::Null)
            .expect("save again");
        fs::remove_dir_all(&dir).unwrap();
    }
}

#[test]
fn non_finite_inputs_are_refused_with_their_index() {
    let (oracle, _, _) = trained(true);
    let mut x = [0.5f64; INPUT_DIM];
    x[17] = f64::NAN;
    let err = oracle.predict(&x).unwrap_err();
    assert!(matches!(err, OracleError::NonFiniteInput { index: 17, .. }));
    assert_eq!(err.to_string(), "input 17 is not finite (NaN)");
    x[17] = 0.0;
    x[84] = f64::NEG_INFINITY;
    assert_eq!(
        oracle.predict(&x).unwrap_err().to_string(),
        "input 84 is not finite (-inf)"
    );

    let mut batch = vec![0.1f32; 3 * INPUT_DIM];
    batch[INPUT_DIM + 3] = f32::INFINITY;
    let err = oracle.predict_batch(&batch).unwrap_err();
    assert_eq!(err.to_string(), "row 1: input 3 is not finite (inf)");
    let err = oracle.predict_batch(&batch[..100]).unwrap_err();
    assert!(err.to_string().contains("multiple of 85"), "{err}");
    assert!(oracle.predict_batch(&[]).unwrap().is_empty());
}

#[test]
fn missing_files_are_named() {
    let (_, dir) = saved("missing");
    fs::remove_file(dir.join("model.safetensors")).unwrap();
    let msg = load_err(&dir);
    assert!(
        msg.contains("model.safetensors") && msg.contains("missing"),
        "{msg}"
    );

    let (_, dir) = saved("missing-norm");
    fs::remove_file(dir.join("normalisation.json")).unwrap();
    let msg = load_err(&dir);
    assert!(
        msg.contains("normalisation.json") && msg.contains("missing"),
        "{msg}"
    );

    let msg = load_err(&dir.join("no-such-dir"));
    assert!(
        msg.contains("no-such-dir") && msg.contains("not a model directory"),
        "{msg}"
    );
}

fn edit_config(dir: &Path, edit: impl FnOnce(&mut serde_json::Value)) {
    let path = dir.join("config.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut v);
    fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
}

#[test]
fn config_that_disagrees_is_refused() {
    let (_, dir) = saved("input84");
    edit_config(&dir, |v| v["input_dim"] = 84.into());
    let msg = load_err(&dir);
    assert!(
        msg.contains("config.json") && msg.contains("input_dim is 84"),
        "{msg}"
    );
    assert!(msg.contains("85"), "{msg}");

    let (_, dir) = saved("output13");
    edit_config(&dir, |v| v["output_dim"] = 13.into());
    let msg = load_err(&dir);
    assert!(
        msg.contains("config.json") && msg.contains("output_dim is 13"),
        "{msg}"
    );

    let (_, dir) = saved("hidden");
    edit_config(&dir, |v| v["hidden"] = serde_json::json!([32, 17]));
    let msg = load_err(&dir);
    assert!(
        msg.contains("model.safetensors") && msg.contains("layers.1.weight has shape [16, 32]"),
        "{msg}"
    );
    assert!(msg.contains("[17, 32]"), "{msg}");

    let (_, dir) = saved("layers");
    edit_config(&dir, |v| v["hidden"] = serde_json::json!([32]));
    let msg = load_err(&dir);
    assert!(
        msg.contains("model.safetensors") && msg.contains("layers.1.weight has shape"),
        "{msg}"
    );

    let (_, dir) = saved("json");
    fs::write(dir.join("config.json"), "{ not json").unwrap();
    let msg = load_err(&dir);
    assert!(
        msg.contains("config.json") && msg.contains("invalid JSON"),
        "{msg}"
    );

    let (_, dir) = saved("field");
    edit_config(&dir, |v| {
        v.as_object_mut().unwrap().remove("hidden");
    });
    let msg = load_err(&dir);
    assert!(
        msg.contains("config.json") && msg.contains("hidden"),
        "{msg}"
    );
}

#[test]
fn bad_weight_files_are_refused() {
    let (_, dir) = saved("truncated");
    let path = dir.join("model.safetensors");
    let bytes = fs::read(&path).unwrap();
    for len in [0, 5, 100, bytes.len() / 2, bytes.len() - 1] {
        fs::write(&path, &bytes[..len]).unwrap();
        let msg = load_err(&dir);
        assert!(
            msg.contains("model.safetensors") && msg.contains("not a valid safetensors file"),
            "{len}: {msg}"
        );
    }

    // The last 4 bytes are the last value of the last tensor: make it NaN.
    let mut nan = bytes.clone();
    let n = nan.len();
    nan[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
    fs::write(&path, &nan).unwrap();
    let msg = load_err(&dir);
    assert!(
        msg.contains("model.safetensors") && msg.contains("non-finite value (NaN)"),
        "{msg}"
    );

    // Bad normalisation.
    fs::write(&path, &bytes).unwrap();
    Oracle::load(&dir).expect("the restored file loads");
    let norm_path = dir.join("normalisation.json");
    let mut norm: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(&norm_path).unwrap()).unwrap();
    norm["output_std"][3] = 0.0.into();
    fs::write(&norm_path, norm.to_string()).unwrap();
    let msg = load_err(&dir);
    assert!(
        msg.contains("normalisation.json") && msg.contains("output_std[3]"),
        "{msg}"
    );
}

#[test]
fn a_manifest_must_be_an_object() {
    let (oracle, report, _) = trained(true);
    let dir = common::temp_dir("manifest");
    let err = oracle
        .save(&dir, &report, serde_json::json!([1, 2]))
        .unwrap_err();
    assert!(matches!(err, OracleError::BadManifest(_)));
    assert!(err.to_string().contains("JSON object"), "{err}");
}

#[test]
fn curve_plot_handles_edge_cases() {
    use lgrhp_oracle::{training_curve_svg, EpochLog};
    let empty = training_curve_svg(&[], 0);
    assert!(empty.contains("no data") && empty.ends_with("</svg>\n"));
    let one = training_curve_svg(
        &[EpochLog {
            epoch: 1,
            train_loss: 0.5,
            val_loss: 0.0,
            train_nll: None,
            val_nll: None,
        }],
        1,
    );
    assert!(one.contains("<circle") && !one.contains("NaN") && !one.contains("inf"));
}
