//! `lgrhp tables` on a small sample: the report carries the paper's rows beside the measured
//! ones, and the measured ones are those of the suites' metrics.json.
#![allow(clippy::too_many_lines)] // a run of the command reads top to bottom

use std::path::Path;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_lgrhp");

/// `lgrhp tables` again on the evaluations of `out` (one terrain each), with a `train incremental`
/// directory for Table VI (`--incremental-cs1` or `--incremental-cs2`); its stderr.
fn rerun(out: &Path, option: &str, dir: &Path) -> String {
    let o = Command::new(BIN)
        .args([
            "tables",
            "--out",
            &out.display().to_string(),
            "--limit",
            "1",
            "--track",
            "0",
            option,
            &dir.display().to_string(),
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    err
}

/// The first episode record in a records directory, as JSON.
fn first_record(dir: &Path) -> serde_json::Value {
    let f = std::fs::read_dir(dir)
        .unwrap()
        .next()
        .expect("a record")
        .unwrap()
        .path();
    serde_json::from_str(&std::fs::read_to_string(f).unwrap()).unwrap()
}

/// The start of the Table I row, under `label`, of the one method evaluated in `out/dir`.
fn variant_row(out: &Path, dir: &str, label: &str) -> String {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(dir).join("metrics.json")).unwrap())
            .unwrap();
    let m = &m.as_array().unwrap()[0];
    format!(
        "| {label} | {} | {:.2} | {:.2} |",
        m["attempted"],
        m["offline_pct"].as_f64().unwrap(),
        m["online_pct"].as_f64().unwrap()
    )
}

#[test]
fn tables_put_measured_rows_beside_the_papers() {
    let out = std::env::temp_dir().join(format!("lgrhp_tables_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(BIN)
        .args([
            "tables",
            "--out",
            &out.display().to_string(),
            "--cs1-methods",
            "long:2,lg-rhp",
            "--cs2-methods",
            "long:1",
            "--limit",
            "1",
            "--cycles",
            "4",
            "--jobs",
            "2",
            "--viability",
            "0.1",
            "--rescue",
            "2",
            "--rescue-cs2",
            "3",
            "--track",
            "0",
        ])
        .output()
        .expect("run lgrhp");
    assert!(
        o.status.success(),
        "lgrhp tables failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    for t in [
        "Table I:",
        "Table II:",
        "Table III:",
        "Table IV:",
        "Table V:",
        "Table VI:",
        "Budget sweep",
    ] {
        assert!(report.contains(t), "{t} missing from the report");
    }
    assert!(report.contains("| paper: LG-RHP | | 99.05 | 98.63 | 0.42 | 0.95 |"));
    // the lg-rhp row of Table I is the suite's own metrics
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cs1/metrics.json")).unwrap())
            .unwrap();
    let lg = m
        .as_array()
        .unwrap()
        .iter()
        .find(|x| x["method"] == "lg-rhp")
        .expect("lg-rhp evaluated");
    let row = format!(
        "| lg-rhp | {} | {:.2} | {:.2} |",
        lg["attempted"],
        lg["offline_pct"].as_f64().unwrap(),
        lg["online_pct"].as_f64().unwrap()
    );
    assert!(report.contains(&row), "no row `{row}` in\n{report}");
    // that is lgrhp's LG-RHP; the authors' is beside it, from its own evaluation
    let rec = first_record(&out.join("cs1/records/lg-rhp"));
    assert_eq!(rec["config"]["viability"], 0.28);
    assert_eq!(rec["config"]["rescue"], 2);
    let row = variant_row(&out, "cs1-authors", "lg-rhp, as published");
    assert!(report.contains(&row), "no row `{row}` in\n{report}");
    let rec = first_record(&out.join("cs1-authors/records/lg-rhp"));
    for k in ["viability", "phase_limits", "rescue"] {
        assert!(rec["config"].get(k).is_none(), "{k} in {}", rec["config"]);
    }
    // the viability variant is extra rows of the same tables, from its own evaluation
    let row = variant_row(
        &out,
        "cs1-viability",
        "lg-rhp, as published + viability 0.1 s",
    );
    assert!(report.contains(&row), "no row `{row}` in\n{report}");
    let rec = first_record(&out.join("cs1-viability/records/lg-rhp"));
    assert_eq!(rec["config"]["viability"], 0.1);
    assert!(rec["config"].get("rescue").is_none(), "{}", rec["config"]);
    assert_eq!(
        rec["cycles"][0]["problem"]["local_objective"]["terminal_viability"],
        0.1
    );
    assert!(Path::new(&out.join("cs2/report.md")).exists());
    // the rescue variant: n = 2 on CS1, n = 3 on CS2 (`--rescue-cs2`), rows of both
    for (suite, k) in [("cs1", 2), ("cs2", 3)] {
        let rec = first_record(&out.join(format!("{suite}-rescue/records/lg-rhp")));
        assert_eq!(rec["config"]["rescue"], k, "{suite}");
        assert!(
            report.contains(&format!(
                "lg-rhp, as published + viability 0.1 s + rescue n{k}"
            )),
            "{suite}: no rescue n{k} row in\n{report}"
        );
    }
    // a second run reuses the evaluations (no episode is run again); with a `train incremental`
    // directory (the committed one of docs/journal/eval) Table VI has its rows beside the paper's and
    // its plot
    let inc = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../docs/journal/eval/incremental-cs1-shard0");
    let again = rerun(&out, "--incremental-cs1", &inc);
    assert!(again.contains("reusing"), "{again}");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let iters: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(inc.join("incremental.json")).unwrap())
            .unwrap();
    let first = &iters["iterations"][0];
    let row = format!(
        "| 1 | {} | {}/{} | {:.1} | 67.2 |",
        first["points"],
        first["completed"],
        first["episodes"],
        first["success_pct"].as_f64().unwrap()
    );
    assert!(report.contains(&row), "no row `{row}` in\n{report}");
    assert!(
        report.contains("![Table VI, CS1](table6-cs1.svg)"),
        "{report}"
    );
    assert_eq!(
        std::fs::read(out.join("table6-cs1.svg")).unwrap(),
        std::fs::read(inc.join("table6.svg")).unwrap()
    );

    // a run with an ensemble per iteration whose members were scored alone (`--members 3
    // --score-members`): the report says so and gives the members' mean and range
    let ens = out.join("inc-ensemble");
    std::fs::create_dir_all(&ens).unwrap();
    let mut v = iters.clone();
    for r in v["iterations"].as_array_mut().unwrap() {
        r["members"] = 3.into();
    }
    v["iterations"][0]["member_success_pct"] = serde_json::json!([35.0, 40.0, 50.0]);
    std::fs::write(ens.join("incremental.json"), v.to_string()).unwrap();
    rerun(&out, "--incremental-cs2", &ens);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("the ensemble of 3 oracles trained on the same points"),
        "{report}"
    );
    assert!(
        report.contains("members alone: mean % (min–max) |"),
        "{report}"
    );
    let row = format!(
        "| 1 | {} | {}/{} | {:.1} |",
        first["points"],
        first["completed"],
        first["episodes"],
        first["success_pct"].as_f64().unwrap()
    );
    let line = report
        .lines()
        .find(|l| l.starts_with(&row) && l.contains("(35–50)"))
        .unwrap_or_else(|| panic!("no ensemble row `{row}` in\n{report}"));
    assert!(line.ends_with("| 41.7 (35–50) |"), "{line}");
    assert!(
        report
            .lines()
            .any(|l| l.starts_with("| 2 |") && l.ends_with("| – |")),
        "an unscored iteration has a dash: {report}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// Tracking is asked for by default, so a missing viewer Python is an error before any evaluation
/// (the tracking itself is tested with the viewer: viewer/tests/test_track.py).
#[test]
fn tables_refuse_to_start_without_the_trackers_python() {
    let out = std::env::temp_dir().join(format!("lgrhp_tables_nopy_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(BIN)
        .args([
            "tables",
            "--out",
            &out.display().to_string(),
            "--viewer-python",
            "/nonexistent/python3",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("/nonexistent/python3") && err.contains("--track 0"),
        "{err}"
    );
    assert!(!out.join("cs1").exists(), "nothing evaluated");
    let o = Command::new(BIN)
        .args([
            "tables",
            "--out",
            &out.display().to_string(),
            "--split",
            "dev",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("unknown split 'dev'"));
}
