//! `lgrhp terrain` end to end: generate -> validate round trips, suites, and bad files, each of which
//! must exit 2 with exactly one `lgrhp: ...` line on stderr naming the file and the field.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use lgrhp_terrain::{generate_file, GeneratorKind, TerrainFile};
use serde_json::{json, Value};

const BIN: &str = env!("CARGO_BIN_EXE_lgrhp");

fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {BIN}: {e}"))
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A fresh scratch directory for one test.
fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lgrhp_terrain_cli_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn terrains() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../terrains")
}

fn p(path: &Path) -> &str {
    path.to_str().unwrap()
}

fn assert_ok(tag: &str, out: &Output) -> String {
    assert_eq!(
        out.status.code(),
        Some(0),
        "{tag}: failed; stderr: {}",
        text(&out.stderr)
    );
    text(&out.stdout)
}

/// Exit status 2 and exactly one stderr line `lgrhp: ...` containing every needle.
fn assert_bad(tag: &str, out: &Output, needles: &[&str]) {
    let stderr = text(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{tag}: expected exit status 2; stderr: {stderr}"
    );
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{tag}: expected one stderr line:\n{stderr}");
    assert!(lines[0].starts_with("lgrhp: "), "{tag}: {stderr}");
    for n in needles {
        assert!(lines[0].contains(n), "{tag}: '{n}' missing from: {stderr}");
    }
}

#[test]
fn generate_then_validate() {
    let dir = scratch("round_trip");
    for (kind, seed, steps) in [
        ("moderate", "11", None),
        ("large-slope", "5", None),
        ("flat", "0", Some("7")),
    ] {
        let file = dir.join(format!("{kind}.json"));
        let mut args = vec![
            "terrain",
            "generate",
            "--kind",
            kind,
            "--seed",
            seed,
            "--out",
            p(&file),
        ];
        if let Some(s) = steps {
            args.extend(["--steps", s]);
        }
        assert_ok(kind, &run(&args));
        // The file is the library's generate_file, bit for bit.
        let k: GeneratorKind = kind.parse().unwrap();
        let n = steps.map_or(k.default_steps(), |s| s.parse().unwrap());
        let expected = generate_file(k, seed.parse().unwrap(), n).to_json_pretty() + "\n";
        assert_eq!(std::fs::read_to_string(&file).unwrap(), expected, "{kind}");
        // Validate prints one line naming the terrain and its size.
        let stdout = assert_ok(kind, &run(&["terrain", "validate", p(&file)]));
        let lines: Vec<&str> = stdout.lines().collect();
        assert_eq!(lines.len(), 1, "{stdout}");
        assert!(
            lines[0].contains(&format!("{n} contact patches")),
            "{stdout}"
        );
        assert!(lines[0].contains("max slope"), "{stdout}");
    }
    // Without --out the terrain goes to stdout, with --name and --description.
    let out = run(&[
        "terrain",
        "generate",
        "--kind",
        "large-slope",
        "--seed",
        "3",
        "--name",
        "my-slope",
        "--description",
        "a test",
    ]);
    let f = TerrainFile::from_json(&assert_ok("stdout", &out)).unwrap();
    assert_eq!(f.name, "my-slope");
    assert_eq!(f.description.as_deref(), Some("a test"));
    assert_eq!(f.patches.len(), 12);
    f.validate().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn validate_shipped_terrains() {
    let root = terrains();
    let out = run(&[
        "terrain",
        "validate",
        p(&root.join("demo")),
        p(&root.join("cs2/validation/cs2-seed-10*4.json")),
        &format!("{}#train", p(&root.join("cs1/manifest.json"))),
    ]);
    let stdout = assert_ok("shipped", &out);
    let lines: Vec<&str> = stdout.lines().collect();
    let demos = std::fs::read_dir(root.join("demo")).unwrap().count();
    // cs2-seed-10*4: 1004, 1014, ..., 1094.
    assert_eq!(lines.len(), demos + 10 + 80, "{stdout}");
    assert!(lines.iter().all(|l| l.contains(": ok: ")), "{stdout}");
}

#[test]
fn suite_writes_the_split() {
    let dir = scratch("suite");
    let manifest = terrains().join("cs2/manifest.json");
    let out = run(&[
        "terrain",
        "suite",
        p(&manifest),
        "--out",
        p(&dir),
        "--split",
        "validation",
    ]);
    assert_ok("suite", &out);
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names.len(), 20);
    // The same files as shipped.
    for n in &names {
        let shipped = terrains().join("cs2/validation").join(n);
        assert_eq!(
            std::fs::read_to_string(dir.join(n)).unwrap(),
            std::fs::read_to_string(&shipped).unwrap(),
            "{n}"
        );
    }
    let all = scratch("suite_all");
    assert_ok(
        "suite all",
        &run(&["terrain", "suite", p(&manifest), "--out", p(&all)]),
    );
    assert_eq!(std::fs::read_dir(&all).unwrap().count(), 200);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&all);
}

#[test]
fn bad_files_exit_2_naming_the_field() {
    let dir = scratch("bad");
    let good: Value =
        serde_json::from_str(&generate_file(GeneratorKind::Moderate, 8, 6).to_json_pretty())
            .unwrap();
    type Edit = fn(&mut Value);
    let cases: [(&str, Edit, &[&str]); 8] = [
        (
            "no_goal",
            |v| {
                v.as_object_mut().unwrap().remove("goal");
            },
            &["goal", "missing"],
        ),
        (
            "three_vertices",
            |v| {
                v["patches"][3].as_array_mut().unwrap().pop();
            },
            &["patches[3]", "has 3 vertices, needs 4"],
        ),
        (
            "not_planar",
            |v| {
                let z = v["patches"][2][3][2].as_f64().unwrap();
                v["patches"][2][3][2] = json!(z + 0.01);
            },
            &["patches[2]", "not planar"],
        ),
        (
            "foot_off",
            |v| v["start"]["feet"]["right"] = json!([0.0, -0.1, 0.2]),
            &["start.feet.right", "not on start.right_patch"],
        ),
        (
            "bad_swing",
            |v| v["start"]["swing"] = json!("both"),
            &["start.swing", "\"left\" or \"right\""],
        ),
        (
            "goal_3",
            |v| v["goal"] = json!([1, 2, 3]),
            &["goal", "needs 2"],
        ),
        ("empty_name", |v| v["name"] = json!(""), &["name", "empty"]),
        (
            "string_coordinate",
            |v| v["start"]["com"][0] = json!("zero"),
            &["start.com[0]", "number"],
        ),
    ];
    for (name, edit, needles) in cases {
        let mut v = good.clone();
        edit(&mut v);
        let file = dir.join(format!("{name}.json"));
        std::fs::write(&file, serde_json::to_string_pretty(&v).unwrap()).unwrap();
        let out = run(&["terrain", "validate", p(&file)]);
        let mut all = vec![p(&file)];
        all.extend_from_slice(needles);
        assert_bad(name, &out, &all);
        assert!(out.stdout.is_empty(), "{name}: {}", text(&out.stdout));
    }
    // NaN is not JSON.
    let file = dir.join("nan.json");
    let t = generate_file(GeneratorKind::Moderate, 8, 6)
        .to_json_pretty()
        .replacen("0.75", "NaN", 1);
    std::fs::write(&file, t).unwrap();
    assert_bad(
        "nan",
        &run(&["terrain", "validate", p(&file)]),
        &[p(&file), "json", "line", "NaN and Infinity are not JSON"],
    );
    // A missing file.
    let missing = dir.join("missing.json");
    assert_bad(
        "missing",
        &run(&["terrain", "validate", p(&missing)]),
        &[p(&missing), "cannot read"],
    );
    // A good file and two bad ones: the good one is reported on stdout, one line per bad file, exit 2.
    let ok = dir.join("ok.json");
    std::fs::write(&ok, serde_json::to_string(&good).unwrap()).unwrap();
    let out = run(&[
        "terrain",
        "validate",
        p(&dir.join("bad_swing.json")),
        p(&ok),
        p(&dir.join("goal_3.json")),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(text(&out.stdout).lines().count(), 1);
    let stderr = text(&out.stderr);
    let lines: Vec<&str> = stderr.lines().collect();
    assert_eq!(lines.len(), 2, "{stderr}");
    assert!(lines[0].contains("bad_swing.json: start.swing"), "{stderr}");
    assert!(lines[1].contains("goal_3.json: goal"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arguments_exit_2() {
    assert_bad(
        "no command",
        &run(&["terrain"]),
        &["generate, validate, stances or suite"],
    );
    assert_bad(
        "unknown command",
        &run(&["terrain", "make"]),
        &["unrecognized subcommand 'make'", "lgrhp terrain --help"],
    );
    assert_bad(
        "no kind",
        &run(&["terrain", "generate", "--seed", "1"]),
        &["--kind"],
    );
    assert_bad(
        "bad kind",
        &run(&["terrain", "generate", "--kind", "steep", "--seed", "1"]),
        &["steep"],
    );
    assert_bad(
        "no seed",
        &run(&["terrain", "generate", "--kind", "moderate"]),
        &["--seed"],
    );
    assert_bad(
        "bad seed",
        &run(&["terrain", "generate", "--kind", "moderate", "--seed", "-1"]),
        &["--seed", "-1"],
    );
    assert_bad(
        "short slope",
        &run(&[
            "terrain",
            "generate",
            "--kind",
            "large-slope",
            "--seed",
            "1",
            "--steps",
            "4",
        ]),
        &["at least 6"],
    );
    assert_bad(
        "unknown option",
        &run(&["terrain", "generate", "--kind", "flat", "--sed", "1"]),
        &["--sed"],
    );
    assert_bad(
        "nothing to validate",
        &run(&["terrain", "validate"]),
        &["at least one"],
    );
    let manifest = terrains().join("cs1/manifest.json");
    assert_bad(
        "suite without --out",
        &run(&["terrain", "suite", p(&manifest)]),
        &["--out"],
    );
    assert_bad(
        "bad split",
        &run(&[
            "terrain",
            "suite",
            p(&manifest),
            "--out",
            "/tmp/unused",
            "--split",
            "dev",
        ]),
        &["dev"],
    );
    assert_bad(
        "bad split suffix",
        &run(&["terrain", "validate", &format!("{}#dev", p(&manifest))]),
        &["dev"],
    );
    assert_bad(
        "empty glob",
        &run(&[
            "terrain",
            "validate",
            p(&terrains().join("cs1/validation/*.yaml")),
        ]),
        &["no terrain files match"],
    );
}

#[test]
fn help_mentions_terrain() {
    let out = run(&["--help"]);
    assert!(text(&out.stdout).contains("\n  terrain "));
    let out = run(&["terrain", "--help"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(text(&out.stdout).contains("\n  suite "));
    let out = run(&["terrain", "suite", "--help"]);
    assert_eq!(out.status.code(), Some(0));
    assert!(
        text(&out.stdout).contains("Usage: lgrhp terrain suite [OPTIONS] --out <DIR> <MANIFEST>")
    );
}

/// `terrain stances` certifies impossible steps (exit 1), and `terrain generate --kind large-slope`
/// skips slope draws that have one, recording the draw it took.
#[test]
fn stances_and_slope_draws() {
    let dir = scratch("stances");
    // the shipped demos are all possible
    let out = run(&["terrain", "stances", p(&terrains().join("demo"))]);
    let stdout = assert_ok("stances demo", &out);
    assert_eq!(
        stdout
            .lines()
            .filter(|l| l.contains(": ok: least margin +"))
            .count(),
        4,
        "{stdout}"
    );
    // seed 1039's first draw is not: step 5 has no double support
    let first = dir.join("first.json");
    let out = run(&[
        "terrain",
        "generate",
        "--kind",
        "large-slope",
        "--seed",
        "1039",
        "--slope-draw",
        "0",
        "--out",
        p(&first),
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", text(&out.stderr));
    let out = run(&["terrain", "stances", p(&first), "--each"]);
    assert_eq!(out.status.code(), Some(1), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("IMPOSSIBLE: no double support at step 5 (left on patches[4], right on patches[5]; best margin -0.01"), "{stdout}");
    assert_eq!(
        stdout.lines().filter(|l| !l.contains("IMPOSSIBLE")).count(),
        13,
        "{stdout}"
    );
    assert!(text(&out.stderr).contains("1 of 1 terrains have a step with no double support"));
    // without --slope-draw the generator takes draw 2, the validation split's terrain
    let out = run(&[
        "terrain",
        "generate",
        "--kind",
        "large-slope",
        "--seed",
        "1039",
    ]);
    let stdout = assert_ok("generate 1039", &out);
    assert!(
        text(&out.stderr).contains("using draw 2"),
        "{}",
        text(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(v["generator"]["slope_draw"], 2);
    let shipped: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(terrains().join("cs2/validation/cs2-seed-1039.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(v["patches"], shipped["patches"]);
    // bad draws
    let out = run(&[
        "terrain",
        "generate",
        "--kind",
        "moderate",
        "--seed",
        "1",
        "--slope-draw",
        "1",
    ]);
    assert_bad("moderate draw", &out, &["--slope-draw", "no large slope"]);
    let out = run(&[
        "terrain",
        "generate",
        "--kind",
        "large-slope",
        "--seed",
        "1",
        "--slope-draw",
        "x",
    ]);
    assert_bad("bad draw", &out, &["--slope-draw", "'x'"]);
}
