//! The `lgrhp` binary end to end: `lgrhp solve` on an example problem from a path and from
//! stdin (its result checked by `shared/tools/check_plan.py` when Python is there), and bad
//! input, which must exit 2 with one `lgrhp: ...` line on stderr naming the problem.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use lgrhp_ocp::io::CycleResultJson;
use serde_json::{json, Value};

const BIN: &str = env!("CARGO_BIN_EXE_lgrhp");

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../examples")
        .join(name)
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// A fresh scratch directory for one test.
fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lgrhp_cli_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir)
        .unwrap_or_else(|e| panic!("cannot create {}: {e}", dir.display()));
    dir
}

/// Runs `lgrhp ARGS`, feeding `stdin` (or nothing) to its standard input.
fn run(args: &[&str], stdin: Option<&[u8]>) -> Output {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"));
    {
        let mut pipe = child.stdin.take().expect("stdin is piped");
        if let Some(bytes) = stdin {
            pipe.write_all(bytes).expect("write the problem to stdin");
        }
    }
    child.wait_with_output().expect("wait for lgrhp")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Asserts a successful solve whose stdout is a result with status "converged"; returns it.
fn assert_converged(tag: &str, out: &Output) -> CycleResultJson {
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{tag}: lgrhp solve failed; stderr: {stderr}"
    );
    let result: CycleResultJson = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("{tag}: stdout is not a result ({e}): {stdout}"));
    assert_eq!(result.status, "converged", "{tag}: stderr: {stderr}");
    assert!(
        result.objective.is_finite(),
        "{tag}: objective {}",
        result.objective
    );
    result
}

/// `shared/tools/check_plan.py`: beside the workspace, else under `$LGRHP_SHARED/tools`.
fn check_script() -> Option<PathBuf> {
    let mut tried =
        vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/tools/check_plan.py")];
    if let Ok(shared) = std::env::var("LGRHP_SHARED") {
        tried.push(PathBuf::from(shared).join("tools/check_plan.py"));
    }
    tried.into_iter().find(|p| p.is_file())
}

fn python_available() -> bool {
    Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

/// Runs `check_plan.py PROBLEM RESULT --tol 1e-6` and asserts it passes (skipped, with a note,
/// without python3 or the script).
fn assert_python_check(tag: &str, problem: &Path, result_json: &str, dir: &Path) {
    let Some(script) = check_script() else {
        println!(
            "note: check_plan.py not found (beside the workspace or under $LGRHP_SHARED/tools), skipping the independent check of {tag}"
        );
        return;
    };
    if !python_available() {
        println!("note: python3 not found, skipping the independent check of {tag}");
        return;
    }
    let result_path = dir.join(format!("{tag}.result.json"));
    std::fs::write(&result_path, result_json).expect("write the result");
    let out = Command::new("python3")
        .arg(&script)
        .arg(problem)
        .arg(&result_path)
        .args(["--tol", "1e-6"])
        .output()
        .expect("run check_plan.py");
    assert_eq!(
        out.status.code(),
        Some(0),
        "{tag}: check_plan.py rejects the result at 1e-6:\n{}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
}

#[test]
fn solve_from_path_converges_and_passes_the_python_checker() {
    let dir = scratch("path");
    let problem = example("seed0_n1.problem.json");
    let p = problem.to_str().expect("UTF-8 path");
    let out = run(&["solve", p], None);
    assert_converged("path", &out);
    assert_python_check("path", &problem, &text(&out.stdout), &dir);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn solve_from_stdin_converges_and_passes_the_python_checker() {
    let dir = scratch("stdin");
    let problem = example("seed0_n1.problem.json");
    let bytes = std::fs::read(&problem).expect("read the example problem");
    let out = run(&["solve", "-", "--compact"], Some(&bytes));
    assert_converged("stdin", &out);
    assert_eq!(
        text(&out.stdout).trim_end().lines().count(),
        1,
        "--compact prints one line"
    );
    assert_python_check("stdin", &problem, &text(&out.stdout), &dir);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Asserts exit status 2, nothing on stdout and exactly one stderr line `lgrhp: ...` containing
/// every one of `needles`.
fn assert_bad_input(tag: &str, out: &Output, needles: &[&str]) {
    let (stdout, stderr) = (text(&out.stdout), text(&out.stderr));
    assert_eq!(
        out.status.code(),
        Some(2),
        "{tag}: expected exit status 2; stderr: {stderr}"
    );
    assert!(
        stdout.is_empty(),
        "{tag}: nothing belongs on stdout, got: {stdout}"
    );
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "{tag}: expected exactly one stderr line, got {}:\n{stderr}",
        lines.len()
    );
    let line = lines[0];
    assert!(line.starts_with("lgrhp: "), "{tag}: {line}");
    for needle in needles {
        assert!(
            line.contains(needle),
            "{tag}: {line:?} does not mention {needle:?}"
        );
    }
}

/// Writes `problem` to DIR/NAME and runs `lgrhp solve` on it.
fn solve_value(dir: &Path, name: &str, problem: &Value) -> Output {
    let path = dir.join(name);
    std::fs::write(
        &path,
        serde_json::to_string_pretty(problem).expect("serialise"),
    )
    .expect("write the problem");
    run(&["solve", path.to_str().expect("UTF-8 path")], None)
}

/// Writes `problem`'s JSON with the number `sentinel` replaced by `literal` and runs `lgrhp
/// solve` on it (for text JSON cannot express, such as NaN).
fn solve_with_literal(
    dir: &Path,
    name: &str,
    problem: &Value,
    sentinel: f64,
    literal: &str,
) -> Output {
    let json = serde_json::to_string(problem).expect("serialise");
    let needle = serde_json::to_string(&sentinel).expect("serialise");
    assert_eq!(
        json.matches(&needle).count(),
        1,
        "sentinel {needle} must occur once"
    );
    let path = dir.join(name);
    std::fs::write(&path, json.replacen(&needle, literal, 1)).expect("write the problem");
    run(&["solve", path.to_str().expect("UTF-8 path")], None)
}

fn n1() -> Value {
    read_json(&example("seed0_n1.problem.json"))
}

fn n2() -> Value {
    read_json(&example("seed0_n2.problem.json"))
}

#[test]
fn unreadable_file() {
    let dir = scratch("unreadable");
    let missing = dir.join("no_such_problem.json");
    let out = run(&["solve", missing.to_str().expect("UTF-8 path")], None);
    assert_bad_input("unreadable", &out, &["cannot read", "no_such_problem.json"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_json() {
    let dir = scratch("malformed");
    let path = dir.join("truncated.json");
    std::fs::write(&path, "{\"left_patch\": [[0.2, 1.0, 0.0],").expect("write");
    let out = run(&["solve", path.to_str().expect("UTF-8 path")], None);
    assert_bad_input("malformed", &out, &["truncated.json", "invalid JSON"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_json_from_stdin() {
    let out = run(&["solve", "-"], Some(b"{\"horizon\": "));
    assert_bad_input("malformed stdin", &out, &["invalid JSON"]);
}

#[test]
fn state_outside_the_variable_bounds() {
    // the formulation bounds the CoM's forward velocity to [0, 1.5] m/s: a backward start is
    // infeasible for every plan, so it is an input error (it used to run into the time limit)
    let dir = scratch("state_bounds");
    let mut p = n2();
    p["state"]["com_vel"][0] = serde_json::json!(-0.03);
    let out = solve_value(&dir, "backward.json", &p);
    assert_bad_input(
        "backward velocity",
        &out,
        &[
            "state.com_vel[0]",
            "-0.03",
            "[0, 1.5]",
            "no backward motion",
        ],
    );
    let mut p = n2();
    p["feet"]["left"][1] = serde_json::json!(2.5);
    let out = solve_value(&dir, "foot_far_out.json", &p);
    assert_bad_input("foot outside", &out, &["feet.left[1]", "2.5", "[-2, 2]"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wrong_vertex_count() {
    let dir = scratch("vertex_count");
    let mut p = n1();
    p["horizon"][0]
        .as_array_mut()
        .expect("horizon[0] is a list of vertices")
        .pop();
    let out = solve_value(&dir, "three_vertices.json", &p);
    assert_bad_input("vertex count", &out, &["horizon[0]", "4 vertices", "got 3"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn nan_is_not_json() {
    let dir = scratch("nan");
    let mut p = n1();
    let sentinel = 12345.678901;
    p["state"]["com_vel"][0] = json!(sentinel);
    let out = solve_with_literal(&dir, "nan.json", &p, sentinel, "NaN");
    assert_bad_input("NaN", &out, &["nan.json", "invalid JSON"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn number_too_large() {
    let dir = scratch("huge");
    let mut p = n1();
    let sentinel = 12345.678901;
    p["horizon"][0][0][0] = json!(sentinel);
    let out = solve_with_literal(&dir, "huge.json", &p, sentinel, "1e999");
    assert_bad_input("1e999", &out, &["huge.json", "out of range"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn non_planar_patch() {
    let dir = scratch("non_planar");
    let mut p = n1();
    let z = p["horizon"][0][2][2].as_f64().expect("a z coordinate");
    p["horizon"][0][2][2] = json!(z + 0.01);
    let out = solve_value(&dir, "non_planar.json", &p);
    assert_bad_input("non-planar", &out, &["horizon[0]", "planar"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn degenerate_patch() {
    let dir = scratch("degenerate");
    let mut p = n1();
    p["horizon"][0][1] = p["horizon"][0][0].clone();
    let out = solve_value(&dir, "degenerate.json", &p);
    assert_bad_input("degenerate", &out, &["horizon[0]", "degenerate"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_swing_foot() {
    let dir = scratch("swing");
    let mut p = n1();
    p["swing"] = json!("middle");
    let out = solve_value(&dir, "swing.json", &p);
    assert_bad_input("swing", &out, &["swing", "middle"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn local_objective_needs_a_one_step_horizon() {
    let dir = scratch("local_objective");
    let mut p = n2();
    let lo = n1()["local_objective"].clone();
    assert!(lo.is_object(), "seed0_n1 has a local objective");
    p["local_objective"] = lo;
    let out = solve_value(&dir, "local_objective.json", &p);
    assert_bad_input(
        "local objective",
        &out,
        &["local_objective", "1-step", "2 steps"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn empty_horizon() {
    let dir = scratch("empty_horizon");
    let mut p = n2();
    p["horizon"] = json!([]);
    let out = solve_value(&dir, "empty_horizon.json", &p);
    assert_bad_input("empty horizon", &out, &["horizon", "empty"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn negative_tolerance_in_settings() {
    let dir = scratch("settings");
    let settings = dir.join("settings.json");
    std::fs::write(&settings, r#"{ "tol_primal": -1e-6 }"#).expect("write the settings");
    let problem = example("seed0_n1.problem.json");
    let out = run(
        &[
            "solve",
            problem.to_str().expect("UTF-8 path"),
            "--settings",
            settings.to_str().expect("UTF-8 path"),
        ],
        None,
    );
    assert_bad_input("settings", &out, &["tol_primal"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unknown_option() {
    let problem = example("seed0_n1.problem.json");
    let out = run(
        &["solve", problem.to_str().expect("UTF-8 path"), "--bogus"],
        None,
    );
    assert_bad_input("unknown option", &out, &["--bogus"]);
}

#[test]
fn unknown_friction_model() {
    let problem = example("seed0_n1.problem.json");
    let out = run(
        &[
            "solve",
            problem.to_str().expect("UTF-8 path"),
            "--friction",
            "ice",
        ],
        None,
    );
    assert_bad_input("friction", &out, &["friction", "ice"]);
}
