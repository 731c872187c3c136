//! `lgrhp dataset`, `lgrhp train` and `--method lg-rhp` end to end, on a tiny configuration:
//! shards run as separate processes and merged give the single run's data set byte for byte,
//! a resumed run changes nothing, the test split is refused, a model trains and guides an
//! episode, and a broken model directory is a clear error.

use std::path::{Path, PathBuf};
use std::process::Output;

use serde_json::Value;

mod common;

use common::{root, run};

fn ok(args: &[&str]) -> Output {
    let o = run(args);
    assert!(
        o.status.success(),
        "lgrhp {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lgrhp_oracle_cli_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// 3 flat terrains, 2 cycles of a 2-step horizon each: seconds, not minutes.
const TINY: [&str; 10] = [
    "--kind",
    "flat",
    "--episodes",
    "3",
    "--seed",
    "7",
    "--cycles",
    "2",
    "--lookahead",
    "2",
];

#[test]
fn shards_merge_to_the_single_run_and_a_model_guides_an_episode() {
    let d = scratch("pipeline");
    let single = d.join("single");
    let mut args: Vec<&str> = vec!["dataset", "generate"];
    args.extend(TINY);
    let single_s = s(&single);
    args.extend(["--out", &single_s, "--quiet", "--jobs", "2"]);
    ok(&args);
    let bytes = std::fs::read(single.join("data.safetensors")).unwrap();
    let manifest: Value =
        serde_json::from_str(&std::fs::read_to_string(single.join("manifest.json")).unwrap())
            .unwrap();
    assert_eq!(manifest["episodes"], 3);
    // where it comes from: the command, the commit, the date, the machine and the time it took
    assert!(manifest["command"]
        .as_str()
        .unwrap()
        .starts_with("lgrhp dataset generate --kind flat --episodes 3"));
    assert!(!manifest["commit"].as_str().unwrap().is_empty());
    assert!(manifest["date"].as_str().unwrap().ends_with(" UTC"));
    assert!(manifest["machine"].as_str().unwrap().contains("cores"));
    assert!(manifest["wall_time_s"].as_f64().unwrap() > 0.0);
    let points = manifest["points"].as_u64().unwrap();
    assert_eq!(points, 2 * manifest["episodes_kept"].as_u64().unwrap());
    assert!(points > 0, "no successful episode: {manifest}");

    // the two shards as separate processes, then merged
    let mut shard_dirs = Vec::new();
    for i in 0..2 {
        let out = d.join(format!("shard{i}"));
        let shard = format!("{i}/2");
        let out_s = s(&out);
        let mut a: Vec<&str> = vec!["dataset", "generate"];
        a.extend(TINY);
        a.extend(["--out", &out_s, "--shard", &shard, "--quiet"]);
        ok(&a);
        shard_dirs.push(out_s);
    }
    let merged = s(&d.join("merged"));
    let mut a = vec!["dataset", "merge", "--out", &merged];
    a.extend(shard_dirs.iter().map(String::as_str));
    ok(&a);
    let merged_bytes = std::fs::read(d.join("merged/data.safetensors")).unwrap();
    assert_eq!(
        bytes, merged_bytes,
        "merged shards differ from the single run"
    );

    // resuming a finished run rolls out nothing and writes the same data
    let o = ok(&args);
    assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("{points} points")));
    assert_eq!(
        std::fs::read(single.join("data.safetensors")).unwrap(),
        bytes
    );

    // train a small model for a few epochs; the directory holds what the docs promise
    let model = d.join("model");
    let model_s = s(&model);
    ok(&[
        "train",
        "--data",
        &single_s,
        "--out",
        &model_s,
        "--epochs",
        "3",
        "--hidden",
        "32,32",
        "--validation",
        "0.34",
        "--quiet",
    ]);
    for f in [
        "model.safetensors",
        "config.json",
        "normalisation.json",
        "training_curve.csv",
        "training_curve.svg",
        "manifest.json",
    ] {
        assert!(
            model.join(f).is_file(),
            "{f} missing from the model directory"
        );
    }
    let curve = std::fs::read_to_string(model.join("training_curve.csv")).unwrap();
    assert_eq!(
        curve.lines().count(),
        1 + 3,
        "header and 3 epochs:\n{curve}"
    );

    // LG-RHP with it: every cycle's problem carries the oracle's local objective
    let rec_path = d.join("lg.json");
    let terrain = s(&root().join("terrains/demo/flat.json"));
    ok(&[
        "episode",
        "--terrain",
        &terrain,
        "--method",
        "lg-rhp",
        "--oracle",
        &model_s,
        "--cycles",
        "2",
        "--out",
        &s(&rec_path),
        "--quiet",
    ]);
    let rec: Value = serde_json::from_str(&std::fs::read_to_string(&rec_path).unwrap()).unwrap();
    assert_eq!(rec["method"], "lg-rhp");
    let cycles = rec["cycles"].as_array().unwrap();
    assert!(!cycles.is_empty());
    for c in cycles {
        let lo = &c["problem"]["local_objective"];
        assert!(lo.is_object(), "no local objective: {c}");
        assert_eq!(lo["slack"], 0.6, "moderate-terrain default slack");
        assert_eq!(c["problem"]["horizon"].as_array().unwrap().len(), 1);
        let p = c["predict_s"].as_f64().unwrap();
        assert!(p > 0.0 && p <= c["compute_s"].as_f64().unwrap());
    }
}

#[test]
fn the_held_out_splits_and_broken_models_are_refused() {
    let d = scratch("refuse");
    let out = s(&d.join("x"));
    for split in ["test", "validation", "all"] {
        let manifest = s(&root().join(format!("terrains/cs1/manifest.json#{split}")));
        let o = run(&[
            "dataset",
            "generate",
            "--terrains",
            &manifest,
            "--out",
            &out,
        ]);
        assert_eq!(o.status.code(), Some(2), "{split}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("held out"),
            "{split}"
        );
    }

    // generated terrains whose seeds are test terrains of a shipped suite of the same kind
    for (kind, seed, test_seed, split) in [
        ("large-slope", "1000", "1004", "validation"),
        ("moderate", "7", "9", "validation"),
        ("moderate", "89998", "90000", "test"),
        ("large-slope", "91050", "91050", "test"),
    ] {
        let o = run(&[
            "dataset",
            "generate",
            "--kind",
            kind,
            "--episodes",
            "5",
            "--seed",
            seed,
            "--out",
            &out,
        ]);
        assert_eq!(o.status.code(), Some(2), "{kind} {seed}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains(&format!("held-out {split} terrains")) && err.contains(test_seed),
            "{err}"
        );
        assert!(!d.join("x").exists(), "nothing written for a refused run");
    }

    // the rollouts' friction model, checked up front
    let o = run(&[
        "dataset",
        "generate",
        "--kind",
        "flat",
        "--episodes",
        "2",
        "--out",
        &out,
        "--friction",
        "cone",
        "--dry-run",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("(cone friction)"));
    let o = run(&[
        "dataset",
        "generate",
        "--kind",
        "flat",
        "--episodes",
        "2",
        "--out",
        &out,
        "--friction",
        "wet",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--friction"));
    assert!(
        !d.join("x").exists(),
        "nothing written for a dry or refused run"
    );

    let bad_shard = run(&[
        "dataset",
        "generate",
        "--kind",
        "flat",
        "--episodes",
        "1",
        "--out",
        &out,
        "--shard",
        "2/2",
    ]);
    assert_eq!(bad_shard.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad_shard.stderr).contains("below the count"));

    // an empty model directory: the message names the missing file
    let empty = d.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let terrain = s(&root().join("terrains/demo/flat.json"));
    let o = run(&[
        "episode",
        "--terrain",
        &terrain,
        "--method",
        "lg-rhp",
        "--oracle",
        &s(&empty),
        "--cycles",
        "1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--oracle") && (err.contains(".json") || err.contains("safetensors")),
        "{err}"
    );
}

#[test]
fn the_shipped_default_oracle_guides_a_cycle() {
    let d = scratch("default");
    let rec_path = d.join("rec.json");
    let terrain = s(&root().join("terrains/demo/moderate.json"));
    ok(&[
        "episode",
        "--terrain",
        &terrain,
        "--method",
        "lg-rhp",
        "--cycles",
        "1",
        "--out",
        &s(&rec_path),
        "--quiet",
    ]);
    let rec: Value = serde_json::from_str(&std::fs::read_to_string(&rec_path).unwrap()).unwrap();
    assert_eq!(rec["config"]["method"]["oracle"], "default");
    let c = &rec["cycles"][0];
    assert_eq!(
        c["result"]["status"], "converged",
        "{}",
        c["result"]["status"]
    );
    // the prediction is a plausible step: durations near the authors' (0.5 / 0.9 / 0.5 s) and
    // a landing point ahead of the start
    let lo = &c["problem"]["local_objective"];
    for d in lo["durations"].as_array().unwrap() {
        let d = d.as_f64().unwrap();
        assert!((0.2..1.6).contains(&d), "duration {d}");
    }
    let start_x = rec["terrain"]["start"]["com"][0].as_f64().unwrap();
    assert!(lo["landing"][0].as_f64().unwrap() > start_x - 0.3);
}

/// `train incremental --members 2 --score-members` on a tiny flat suite: each iteration trains
/// two oracles with consecutive seeds, runs LG-RHP with their ensemble (the records name both
/// directories) and with each alone, and the table carries the members' successes; a second run
/// reuses everything.
#[test]
fn incremental_training_with_an_ensemble_per_iteration() {
    let d = scratch("incremental");
    let manifest = d.join("suite.json");
    std::fs::write(
        &manifest,
        r#"{"suite": "tiny", "kind": "flat", "steps": 12, "cycles": 2, "train": [7, 8], "test": [9]}"#,
    )
    .unwrap();
    let manifest_s = s(&manifest);
    let data = s(&d.join("gt"));
    ok(&[
        "dataset",
        "generate",
        "--terrains",
        &manifest_s,
        "--cycles",
        "2",
        "--lookahead",
        "2",
        "--out",
        &data,
        "--quiet",
        "--jobs",
        "2",
    ]);
    let out = d.join("inc");
    let out_s = s(&out);
    let args = [
        "train",
        "incremental",
        "--data",
        &data,
        "--terrains",
        &manifest_s,
        "--out",
        &out_s,
        "--iterations",
        "1",
        "--cycles",
        "2",
        "--members",
        "2",
        "--score-members",
        "--seed",
        "3",
        "--epochs",
        "3",
        "--hidden",
        "32,32",
        "--validation",
        "0.5",
        "--quiet",
    ];
    ok(&args);
    let iter = out.join("iter-1");
    let member_seed = |dir: &str| -> u64 {
        let v: Value = serde_json::from_str(
            &std::fs::read_to_string(iter.join(dir).join("config.json")).unwrap(),
        )
        .unwrap();
        v["train_config"]["seed"]
            .as_u64()
            .unwrap_or_else(|| panic!("no seed in {dir}/config.json: {v}"))
    };
    assert_eq!(member_seed("oracle"), 3);
    assert_eq!(member_seed("oracle-2"), 4);
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("incremental.json")).unwrap())
            .unwrap();
    let row = &summary["iterations"][0];
    assert_eq!(row["members"], 2);
    let alone: Vec<f64> = row["member_success_pct"]
        .as_array()
        .expect("members scored")
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert_eq!(alone.len(), 2);
    assert_eq!(row["episodes"], 2);
    // the ensemble's rollouts name both members; each member's its own directory
    let records = |dir: &Path| {
        std::fs::read_dir(dir.join("records/lg-rhp"))
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
    };
    let oracle_of = |dir: &Path| -> Vec<String> {
        let mut v: Vec<String> = records(dir)
            .filter_map(|e| {
                let p = e.ok()?.path();
                let r: Value = serde_json::from_str(&std::fs::read_to_string(&p).ok()?).ok()?;
                r["config"]["method"]["oracle"].as_str().map(str::to_string)
            })
            .collect();
        v.sort();
        v.dedup();
        v
    };
    let ens = oracle_of(&iter.join("rollouts"));
    assert_eq!(ens.len(), 1, "{ens:?}");
    assert_eq!(
        ens[0],
        format!("{},{}", s(&iter.join("oracle")), s(&iter.join("oracle-2")))
    );
    for (m, dir) in [(1, "oracle"), (2, "oracle-2")] {
        let got = oracle_of(&iter.join(format!("rollouts-member-{m}")));
        assert_eq!(got, vec![s(&iter.join(dir))]);
        let done = records(&iter.join(format!("rollouts-member-{m}")))
            .filter_map(|e| {
                let r: Value =
                    serde_json::from_str(&std::fs::read_to_string(e.ok()?.path()).ok()?).ok()?;
                r["summary"]["completed"].as_bool()
            })
            .filter(|c| *c)
            .count();
        assert_eq!(alone[m - 1], 100.0 * done as f64 / 2.0, "member {m}");
    }
    let md = std::fs::read_to_string(out.join("table6.md")).unwrap();
    assert!(
        md.contains("ensemble (predictions averaged) of 2 oracles"),
        "{md}"
    );
    assert!(md.contains("members alone"), "{md}");

    // resumed: nothing trained or rolled out again
    let o = ok(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("training member"), "{err}");
    assert_eq!(err.matches("exists, reused").count(), 2, "{err}");

    // resuming with another seed would reuse oracles of the old one: refused, nothing lost
    let mut other = args.to_vec();
    let k = other.iter().position(|a| *a == "--seed").unwrap();
    other[k + 1] = "4";
    let o = run(&other);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("trained with seed 3") && err.contains("--seed"),
        "{err}"
    );
    assert_eq!(member_seed("oracle"), 3);

    // the option's limits
    for (bad, what) in [
        (vec!["--members", "0"], "--members"),
        (vec!["--score-members"], "--score-members"),
    ] {
        // the command up to `--iterations 1`, without --members and --score-members
        let mut a: Vec<&str> = args[..10].to_vec();
        a.extend(bad);
        let o = run(&a);
        assert_eq!(o.status.code(), Some(2), "{a:?}");
        assert!(String::from_utf8_lossy(&o.stderr).contains(what));
    }
}
