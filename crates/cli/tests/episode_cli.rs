//! `lgrhp episode` and `lgrhp eval` end to end: a short walk whose record passes the shared
//! `check_plan.py` on every cycle (through `tools/check_records.py`), an eval with its report, and
//! bad terrain files, each of which exits 2 with one line naming what is wrong.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{json, Value};

mod common;

use common::{root, run, text};

fn scratch(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lgrhp_episode_cli_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn demo(name: &str) -> String {
    root()
        .join("terrains/demo")
        .join(name)
        .display()
        .to_string()
}

fn checker_available() -> bool {
    let beside = root().join("../shared/tools/check_plan.py");
    let env = std::env::var("LGRHP_SHARED")
        .map(|s| PathBuf::from(s).join("tools/check_plan.py").is_file())
        .unwrap_or(false);
    let py = Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    (beside.is_file() || env) && py
}

/// `tools/check_records.py` over `path`; asserts every converged plan passes at 1e-6.
fn assert_records_pass(path: &Path) {
    if !checker_available() {
        println!("note: python3 or check_plan.py missing, skipping the independent check");
        return;
    }
    let out = Command::new("python3")
        .arg(root().join("tools/check_records.py"))
        .arg(path)
        .args(["--tol", "1e-6"])
        .output()
        .expect("run check_records.py");
    assert_eq!(
        out.status.code(),
        Some(0),
        "check_plan.py rejects plans of {}:\n{}{}",
        path.display(),
        text(&out.stdout),
        text(&out.stderr)
    );
    assert!(
        text(&out.stdout).contains("0 failing"),
        "{}",
        text(&out.stdout)
    );
}

#[test]
fn an_episode_writes_a_record_every_plan_of_which_passes_check_plan() {
    let dir = scratch("episode");
    let rec_path = dir.join("walk.json");
    let out = run(&[
        "episode",
        "--terrain",
        &demo("moderate.json"),
        "--lookahead",
        "2",
        "--cycles",
        "4",
        "--out",
        rec_path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("4/4 cycles converged"), "{stdout}");
    // a line per cycle on stderr
    assert_eq!(
        text(&out.stderr)
            .lines()
            .filter(|l| l.starts_with("cycle"))
            .count(),
        4
    );
    let rec: Value = serde_json::from_str(&std::fs::read_to_string(&rec_path).unwrap()).unwrap();
    for key in ["config", "config_hash", "terrain", "method", "cycles"] {
        assert!(rec.get(key).is_some(), "record lacks {key}");
    }
    let cycles = rec["cycles"].as_array().unwrap();
    assert_eq!(cycles.len(), 4);
    assert!(cycles[0]["budget_s"].is_null() && cycles[1]["budget_s"].is_null());
    assert!(cycles[2]["budget_s"].as_f64().unwrap() > 0.5);
    assert!(cycles[2]["online"].is_boolean());
    assert!(cycles[3]["result"]["solve_ms"].as_f64().unwrap() > 0.0);
    assert_eq!(rec["terrain"]["name"], "moderate-seed-1");
    assert_records_pass(&rec_path);
    // a cycle of the record feeds back to `lgrhp solve`
    let prob = dir.join("cycle2.problem.json");
    std::fs::write(&prob, serde_json::to_string(&cycles[2]["problem"]).unwrap()).unwrap();
    let out = run(&["solve", prob.to_str().unwrap(), "--compact"]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let res: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(res["status"], "converged");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_on_a_glob_writes_the_report() {
    let dir = scratch("eval");
    let glob = format!("{}/f*.json", root().join("terrains/demo").display());
    let out = run(&[
        "eval",
        "--terrains",
        &glob,
        "--method",
        "long:1,long:2",
        "--cycles",
        "3",
        "--jobs",
        "2",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("long-n1") && stdout.contains("long-n2"),
        "{stdout}"
    );
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| long-n2 |") && md.contains("Table V"));
    assert!(dir.join("time_per_cycle.svg").is_file());
    assert_records_pass(&dir.join("records"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_ground_truth_runs_the_data_generators_configuration() {
    let dir = scratch("eval-gt");
    let flat = demo("flat.json");
    let out = run(&[
        "eval",
        "--terrains",
        &flat,
        "--method",
        "ground-truth",
        "--cycles",
        "2",
        "--jobs",
        "1",
        "--quiet",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    assert!(text(&out.stdout).contains("long-n4"));
    let recs: Vec<_> = std::fs::read_dir(dir.join("records/long-n4"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(recs.len(), 1);
    let rec: Value = serde_json::from_str(&std::fs::read_to_string(&recs[0]).unwrap()).unwrap();
    // what `lgrhp dataset generate` rolls out, not a plain long:4
    assert_eq!(rec["config"]["preset"], "data");
    assert_eq!(rec["config"]["monotone_retry"], true);
    assert_eq!(rec["config"]["warm_max_iterations"], 50);
    assert_eq!(rec["config"]["method"]["lookahead"], 4);
    assert_records_pass(&dir.join("records"));
    // both would report as long-n4
    let out = run(&[
        "eval",
        "--terrains",
        &flat,
        "--method",
        "long:4,ground-truth",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("long-n4"),
        "{}",
        text(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Writes an edited copy of the flat demo terrain and asserts `episode` refuses it with one line
/// containing every needle.
fn assert_refused(tag: &str, edit: impl Fn(&mut Value), needles: &[&str], extra: &[&str]) {
    let dir = scratch(tag);
    let mut v: Value =
        serde_json::from_str(&std::fs::read_to_string(demo("flat.json")).unwrap()).unwrap();
    edit(&mut v);
    let p = dir.join("bad.json");
    std::fs::write(&p, serde_json::to_string(&v).unwrap()).unwrap();
    let mut args = vec!["episode", "--terrain", p.to_str().unwrap(), "--cycles", "3"];
    args.extend_from_slice(extra);
    let out = run(&args);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{tag}: {err}");
    assert_eq!(err.lines().count(), 1, "{tag}: not one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{tag}: `{err}` lacks `{n}`");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_terrain_files_are_refused_with_one_clear_line_each() {
    assert_refused(
        "missing",
        |v| {
            v.as_object_mut().unwrap().remove("goal");
        },
        &["goal"],
        &[],
    );
    assert_refused(
        "vertices",
        |v| {
            v["patches"][1].as_array_mut().unwrap().pop();
        },
        &["patches[1]", "3 vertices"],
        &[],
    );
    assert_refused(
        "planar",
        |v| {
            v["patches"][0][0][2] = Value::from(0.05);
        },
        &["patches[0]", "planar"],
        &[],
    );
    assert_refused(
        "short",
        |v| {
            v["patches"].as_array_mut().unwrap().truncate(3);
        },
        &["patches", "3"],
        &["--lookahead", "4"],
    );
}

/// `--settings FILE` lays solver settings over the preset: one SQP iteration is not enough for
/// the first cycle of the demo walk (an iteration limit, with the settings kept in the record's
/// config); a misspelt field or a bad value exits 2 naming it, before any cycle runs.
#[test]
fn solver_settings_over_the_preset_reach_the_solver_and_the_record() {
    let dir = scratch("settings");
    let one = dir.join("one.json");
    std::fs::write(&one, r#"{"max_iterations": 1}"#).unwrap();
    let rec = dir.join("rec.json");
    let args = [
        "episode",
        "--terrain",
        &demo("moderate.json"),
        "--method",
        "long",
        "--lookahead",
        "2",
        "--cycles",
        "2",
        "--no-fallback",
        "--quiet",
        "--settings",
        one.to_str().unwrap(),
        "--out",
        rec.to_str().unwrap(),
    ];
    let out = run(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&rec).unwrap()).unwrap();
    assert_eq!(r["config"]["settings"]["max_iterations"], 1);
    let last = &r["cycles"][0]["result"];
    assert_eq!(last["status"], "iteration_limit", "{last}");
    assert_eq!(last["iterations"], 1);
    for (tag, body, needle) in [
        ("unknown", r#"{"max_iteration": 1}"#, "max_iteration"),
        ("value", r#"{"tol_primal": -1.0}"#, "tol_primal"),
        ("json", "[1, 2]", "not a JSON object"),
    ] {
        let f = dir.join(format!("{tag}.json"));
        std::fs::write(&f, body).unwrap();
        let mut a = args.to_vec();
        a[12] = f.to_str().unwrap();
        let out = run(&a);
        let err = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{tag}: {err}");
        assert!(err.contains(needle), "{tag}: `{err}` lacks `{needle}`");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--deadline` reaches the record's config; `--rescue` on one long-horizon episode is refused
/// (eval drops it for its long methods, one episode says so), before any cycle runs.
#[test]
fn the_deadline_reaches_the_record_and_a_rescue_of_a_long_horizon_is_refused() {
    let dir = scratch("deadline");
    let rec = dir.join("rec.json");
    let moderate = demo("moderate.json");
    let mut args = vec![
        "episode",
        "--terrain",
        &moderate,
        "--method",
        "long",
        "--cycles",
        "3",
        "--preset",
        "data",
        "--budget-scale",
        "1e-6",
        "--deadline",
        "--quiet",
        "--out",
        rec.to_str().unwrap(),
    ];
    let out = run(&args);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&rec).unwrap()).unwrap();
    assert_eq!(r["config"]["deadline"], true);
    assert_eq!(r["cycles"].as_array().map(|c| c.len()), Some(3));
    assert_eq!(r["cycles"][2]["online"], false);

    args.extend(["--rescue", "2"]);
    let out = run(&args);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "not one line: {err}");
    assert!(
        err.contains("--rescue") && err.contains("only LG-RHP"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--method lg-rhp` is lgrhp's LG-RHP (viability 0.28 s, phase limits, the rescue with the
/// horizon the terrain gives: 2 on the moderate demo); `--authors` the LG-RHP as published,
/// with what is given on top of it; 0 turns an option off; a bad value is one line.
#[test]
fn lg_rhp_is_lgrhps_variant_unless_authors_is_given() {
    let dir = scratch("variant");
    let rec = dir.join("rec.json");
    let moderate = demo("moderate.json");
    let base = [
        "episode",
        "--terrain",
        &moderate,
        "--method",
        "lg-rhp",
        "--cycles",
        "1",
        "--preset",
        "data",
        "--quiet",
        "--out",
        rec.to_str().unwrap(),
    ];
    let cases: [(&[&str], Value); 4] = [
        (&[], json!([0.28, true, 2])),
        (&["--authors"], json!([null, null, null])),
        (
            &["--authors", "--viability", "0.1", "--phase-limits"],
            json!([0.1, true, null]),
        ),
        (
            &["--viability", "0", "--no-phase-limits", "--rescue", "0"],
            json!([null, null, null]),
        ),
    ];
    for (extra, want) in cases {
        let mut args = base.to_vec();
        args.extend(extra);
        let out = run(&args);
        assert!(out.status.success(), "{extra:?}: {}", text(&out.stderr));
        let r: Value = serde_json::from_str(&std::fs::read_to_string(&rec).unwrap()).unwrap();
        let c = &r["config"];
        assert_eq!(
            json!([c["viability"], c["phase_limits"], c["rescue"]]),
            want,
            "{extra:?}: {c}"
        );
    }
    let mut args = base.to_vec();
    args.extend(["--viability", "-1"]);
    let out = run(&args);
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.lines().count(), 1, "not one line: {err}");
    assert!(err.contains("--viability: `-1`"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_planning_mu_is_recorded_and_every_checker_uses_it() {
    let dir = scratch("mu");
    let rec_path = dir.join("walk.json");
    let out = run(&[
        "episode",
        "--terrain",
        &demo("moderate.json"),
        "--lookahead",
        "2",
        "--cycles",
        "3",
        "--preset",
        "data",
        "--friction",
        "cone",
        "--mu",
        "0.27",
        "--quiet",
        "--out",
        rec_path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let rec: Value = serde_json::from_str(&std::fs::read_to_string(&rec_path).unwrap()).unwrap();
    assert_eq!(rec["config"]["mu"], 0.27);
    assert_eq!(rec["config"]["friction"], "cone");
    for c in rec["cycles"].as_array().unwrap() {
        assert_eq!(c["result"]["solver"]["mu"], 0.27);
        assert_eq!(c["check"]["passes"], true, "cycle {}", c["index"]);
    }
    assert_records_pass(&rec_path);
    // `lgrhp check` reads the model and the coefficient from the result
    let c = &rec["cycles"][1];
    let (prob, res) = (dir.join("p.json"), dir.join("r.json"));
    let mut p = c["problem"].clone();
    p["warm_start"] = Value::Null;
    std::fs::write(&prob, p.to_string()).unwrap();
    std::fs::write(&res, c["result"].to_string()).unwrap();
    let ok = run(&["check", prob.to_str().unwrap(), res.to_str().unwrap()]);
    assert_eq!(ok.status.code(), Some(0), "{}", text(&ok.stderr));
    for bad in ["0", "1.5", "wet"] {
        let o = run(&["episode", "--terrain", &demo("moderate.json"), "--mu", bad]);
        assert_eq!(o.status.code(), Some(2), "--mu {bad}");
        assert!(
            text(&o.stderr).contains("friction coefficient"),
            "{}",
            text(&o.stderr)
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
