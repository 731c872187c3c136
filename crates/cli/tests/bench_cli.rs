//! `lgrhp bench ground-truth`: a tiny run writes its summary, cycles and records (every plan
//! passing the shared `check_plan.py`), and bad arguments exit 2 with one line saying what is
//! wrong.

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{root, run_in_root as run, text};
use serde_json::Value;

#[test]
fn bad_arguments_exit_2_naming_the_problem() {
    for (args, says) in [
        (&["bench", "nope"][..], "unrecognized subcommand 'nope'"),
        (
            &["bench", "ground-truth", "--cs1", "x"],
            "--cs1: `x` is not a whole number",
        ),
        (
            &["bench", "ground-truth", "--warm", "sideways"],
            "--warm: unknown warm start",
        ),
        (
            &["bench", "ground-truth", "--cs1", "0", "--cs2", "0"],
            "no terrains",
        ),
        (
            &["bench", "ground-truth", "--lookahead", "0"],
            "--lookahead: 0 steps",
        ),
        (
            &["bench", "ground-truth", "--cs1", "1000"],
            "training terrains, 1000 asked for",
        ),
        (
            &["bench", "ground-truth", "--frobnicate"],
            "unexpected argument '--frobnicate'",
        ),
    ] {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", text(&o.stderr));
        let err = text(&o.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
}

#[test]
fn a_tiny_bench_writes_its_figures_and_records() {
    let out = std::env::temp_dir().join(format!("lgrhp_bench_cli_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let out_s = out.display().to_string();
    let o = run(&[
        "bench",
        "ground-truth",
        "--cs1",
        "1",
        "--cs2",
        "0",
        "--cs1-cycles",
        "2",
        "--lookahead",
        "2",
        "--out",
        &out_s,
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let table = text(&o.stdout);
    assert!(
        table.contains("cycles/s") && table.contains("cs1"),
        "{table}"
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let cs1 = &summary["suites"]["cs1"];
    assert_eq!(cs1["cycles"], 2, "{summary}");
    assert_eq!(cs1["succeeded"], 2, "{summary}");
    assert_eq!(cs1["check_failures"], 0, "{summary}");
    assert!(cs1["cycles_per_s"].as_f64().unwrap() > 0.0);
    assert!(cs1["max_s"].as_f64().unwrap() >= cs1["median_s"].as_f64().unwrap());
    assert_eq!(summary["lookahead"], 2);
    let cycles: Vec<Value> =
        serde_json::from_str(&std::fs::read_to_string(out.join("cycles.json")).unwrap()).unwrap();
    assert_eq!(cycles.len(), 2);
    assert!(cycles
        .iter()
        .all(|c| c["sqp_iterations"].as_u64().unwrap() > 0));
    let records: Vec<PathBuf> = std::fs::read_dir(out.join("records"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(records.len(), 1, "{records:?}");
    let rec: Value = serde_json::from_str(&std::fs::read_to_string(&records[0]).unwrap()).unwrap();
    // the rollout is the data generator's: its configuration carries the ground truth's window
    assert_eq!(
        rec["config"]["settings"]["nonmonotone_window"],
        lgrhp_rhp::dataset::GROUND_TRUTH_WINDOW
    );
    assert_eq!(rec["config"]["preset"], "data");
    // the shared checker agrees on every plan
    let shared = root().join("../shared/tools/check_plan.py");
    if shared.is_file() || std::env::var_os("LGRHP_SHARED").is_some() {
        let o = Command::new("python3")
            .arg(root().join("tools/check_records.py"))
            .arg(out.join("records"))
            .args(["--tol", "1e-6"])
            .output()
            .expect("run check_records.py");
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}{}",
            text(&o.stdout),
            text(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}
