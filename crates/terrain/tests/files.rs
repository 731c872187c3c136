//! Terrain files: round trips, generators, error messages, suites and the shipped terrains.

use std::path::{Path, PathBuf};

use lgrhp_terrain::file::{Terrain, TerrainFile, TerrainFileError, TiltJson};
use lgrhp_terrain::generate::{
    large_slope, large_slope_at, large_slope_draw_at, moderate, LARGE_SLOPE_INDEX,
};
use lgrhp_terrain::suite::{generate_file_with_draw, resolve_spec, SpecItem};
use lgrhp_terrain::{
    generate_file, load_terrains, GeneratorKind, Manifest, Patch, Split, TiltKind, Vector3,
};
use serde_json::{json, Value};

fn terrains_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../terrains")
}

/// A fresh scratch directory for one test.
fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lgrhp_terrain_{}_{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Every number of a JSON value, in document order, as bits (so that -0.0 and 0.0 differ).
fn number_bits(v: &Value, out: &mut Vec<u64>) {
    match v {
        Value::Number(n) => out.push(n.as_f64().unwrap().to_bits()),
        Value::Array(a) => a.iter().for_each(|x| number_bits(x, out)),
        Value::Object(m) => m.values().for_each(|x| number_bits(x, out)),
        _ => {}
    }
}

fn bits_of(f: &TerrainFile) -> Vec<u64> {
    let mut out = Vec::new();
    number_bits(&serde_json::to_value(f).unwrap(), &mut out);
    out
}

/// A small valid terrain file as JSON.
fn good_json() -> Value {
    serde_json::from_str(&generate_file(GeneratorKind::Moderate, 3, 6).to_json_pretty()).unwrap()
}

/// The error of a JSON value (as text): parsing or validation.
fn error_of(v: &Value) -> TerrainFileError {
    error_of_text(&serde_json::to_string_pretty(v).unwrap())
}

fn error_of_text(text: &str) -> TerrainFileError {
    let e = match TerrainFile::from_json(text) {
        Ok(f) => f
            .validate()
            .expect_err("the file should have been rejected"),
        Err(e) => e,
    };
    let line = e.to_string();
    assert!(!line.contains('\n'), "error is not one line: {line}");
    assert!(
        line.starts_with(&format!("{}: ", e.field)),
        "error does not start with its field: {line}"
    );
    e
}

fn assert_error(e: &TerrainFileError, field: &str, words: &[&str]) {
    assert_eq!(e.field, field, "wrong field in: {e}");
    for w in words {
        assert!(e.message.contains(w), "'{w}' missing from: {e}");
    }
}

// ---------------------------------------------------------------------------------------------------
// Round trips and the generators

#[test]
fn generated_files_round_trip() {
    for kind in GeneratorKind::ALL {
        for seed in [0, 1, 17, u64::MAX] {
            let f = generate_file(kind, seed, kind.default_steps());
            let t = f.validate().unwrap();
            assert_eq!(t.patches.len(), kind.default_steps());
            // Terrain -> file -> terrain.
            assert_eq!(t.to_file().validate().unwrap(), t);
            // File -> JSON -> file, bit for bit.
            let text = f.to_json_pretty();
            let back = TerrainFile::from_json(&text).unwrap();
            assert_eq!(back, f);
            assert_eq!(bits_of(&back), bits_of(&f));
            assert_eq!(back.to_json_pretty(), text);
            // The patches are those of the generator.
            let mt = kind.terrain(seed, kind.default_steps());
            assert_eq!(t.patches, mt.patches);
            assert_eq!(t.left_start, mt.left_start);
            assert_eq!(t.right_start, mt.right_start);
        }
    }
}

#[test]
fn numbers_and_strings_read_exactly() {
    // Numbers that serde_json's default float parser reads one ulp off.
    let mut f = generate_file(GeneratorKind::Moderate, 4, 40);
    f.goal = vec![1.3499999999999999, -0.09460533066847121];
    f.description = Some("tab\t \"quoted\" back\\slash / é 😀 \u{1}".to_string());
    let text = f.to_json_pretty();
    let back = TerrainFile::from_json(&text).unwrap();
    assert_eq!(back, f);
    assert_eq!(bits_of(&back), bits_of(&f));
    assert_eq!(back.goal[0].to_bits(), 1.3499999999999999f64.to_bits());
    // Escapes, exponents and integers.
    let mut v = good_json();
    v["goal"] = json!(0);
    let text = v
        .to_string()
        .replace("\"goal\":0", "\"goal\":[3E1, -25e-1]")
        .replacen(
            "\"name\":\"moderate-seed-3\"",
            r#""name":"\u00e9\ud83d\ude00\n\/""#,
            1,
        );
    let f = TerrainFile::from_json(&text).unwrap();
    assert_eq!(f.name, "é😀\n/");
    assert_eq!(f.goal, [30.0, -2.5]);
}

#[test]
fn hand_made_terrain_round_trips() {
    let g = generate_file(GeneratorKind::Moderate, 5, 8)
        .validate()
        .unwrap();
    let t = Terrain {
        name: "custom".to_string(),
        left_start: g.patches[0].clone(),
        right_start: g.patches[1].clone(),
        patches: g.patches[2..].to_vec(),
        foot_left: g.patches[0].centre(),
        foot_right: g.patches[1].from_alpha([0.25, 0.75]),
        com: Vector3::new(0.5, -0.01, 0.8),
        com_vel: Vector3::new(0.3, -0.02, 0.01),
        ang_mom: Vector3::new(1.0, -2.0, 0.5),
        first_swing_left: false,
        goal: [-3.5, 1.25],
    };
    let f = t.to_file();
    assert_eq!(f.start.swing, "right");
    assert_eq!(f.validate().unwrap(), t);
    let back = TerrainFile::from_json(&f.to_json_pretty()).unwrap();
    assert_eq!(back.validate().unwrap(), t);
    // Optional fields default to zero.
    let mut f2 = f.clone();
    f2.start.com_vel = None;
    f2.start.ang_mom = None;
    let t2 = f2.validate().unwrap();
    assert_eq!(t2.com_vel, Vector3::zeros());
    assert_eq!(t2.ang_mom, Vector3::zeros());
}

#[test]
fn extra_fields_are_allowed() {
    let mut v = good_json();
    v["viewer"] = json!({"colour": "red"});
    v["start"]["note"] = json!(1);
    let f = TerrainFile::from_json(&v.to_string()).unwrap();
    f.validate().unwrap();
}

#[test]
fn start_state_is_the_null_initial_condition() {
    for kind in GeneratorKind::ALL {
        let t = generate_file(kind, 9, kind.default_steps())
            .validate()
            .unwrap();
        assert_eq!(t.com, Vector3::new(0.0, 0.0, 0.75));
        assert_eq!(t.com_vel, Vector3::zeros());
        assert_eq!(t.ang_mom, Vector3::zeros());
        assert_eq!(t.foot_left, Vector3::new(0.0, 0.1, 0.0));
        assert_eq!(t.foot_right, Vector3::new(0.0, -0.1, 0.0));
        assert!(t.first_swing_left);
        assert_eq!(t.goal, [30.0, 0.0]);
        assert_eq!(t.left_start.slope(), 0.0);
        assert_eq!(t.right_start.slope(), 0.0);
    }
}

#[test]
fn generator_and_tilts_fields() {
    let f = generate_file(GeneratorKind::LargeSlope, 42, 12);
    let g = f.generator.as_ref().unwrap();
    assert_eq!((g.kind.as_str(), g.seed, g.steps), ("large-slope", 42, 12));
    assert_eq!(f.name, "large-slope-seed-42");
    let mt = large_slope(42, 12);
    let tilts = f.tilts.as_ref().unwrap();
    assert_eq!(tilts.len(), 12);
    for (k, tilt) in tilts.iter().enumerate() {
        assert_eq!(TiltJson::parse_kind(&tilt.kind), Some(mt.kinds[k]));
        assert_eq!(tilt.angle, mt.angles[k]);
    }
    assert_eq!(generate_file(GeneratorKind::Flat, 0, 5).name, "flat");
    assert_eq!(
        generate_file(GeneratorKind::Moderate, 7, 5).name,
        "moderate-seed-7"
    );
    assert_eq!(
        "large-slope".parse::<GeneratorKind>(),
        Ok(GeneratorKind::LargeSlope)
    );
    assert!("Large-Slope".parse::<GeneratorKind>().is_err());
}

#[test]
fn deterministic_per_seed() {
    for kind in GeneratorKind::ALL {
        for seed in [0, 3, 12345, u64::MAX] {
            let a = generate_file(kind, seed, 40);
            let b = generate_file(kind, seed, 40);
            assert_eq!(a.to_json_pretty(), b.to_json_pretty());
            assert_eq!(bits_of(&a), bits_of(&b));
        }
    }
    // Different seeds give different terrains (flat ignores its seed).
    let p = |kind, seed| generate_file(kind, seed, 12).patches;
    for kind in [GeneratorKind::Moderate, GeneratorKind::LargeSlope] {
        assert_ne!(p(kind, 1), p(kind, 2));
    }
    assert_eq!(
        p(GeneratorKind::Flat, 1),
        p(GeneratorKind::Flat, 2),
        "flat terrains do not depend on the seed"
    );
}

#[test]
fn generated_values_are_pinned() {
    // Pins the streams: a change to the generators (or to SplitMix64) changes these numbers.
    let m = moderate(1, 3);
    assert_eq!(
        m.kinds,
        [
            TiltKind::YPositive,
            TiltKind::YNegative,
            TiltKind::XNegative
        ]
    );
    assert_eq!(m.angles, [0.169, 0.133, 0.172]);
    let l = large_slope(7, 12);
    assert_eq!(l.kinds[LARGE_SLOPE_INDEX], TiltKind::YPositive);
    assert_eq!(l.angles[LARGE_SLOPE_INDEX], 0.384);
}

#[test]
fn large_slope_is_moderate_but_patch_5() {
    for seed in 0..200 {
        let m = moderate(seed, 12);
        let l = large_slope(seed, 12);
        for k in 0..12 {
            if k == LARGE_SLOPE_INDEX {
                assert_ne!(l.patches[k], m.patches[k], "seed {seed}");
            } else {
                assert_eq!(l.patches[k], m.patches[k], "seed {seed} patch {k}");
                assert_eq!((l.kinds[k], l.angles[k]), (m.kinds[k], m.angles[k]));
            }
        }
        // The same footprint, centre at z = 0.
        let (a, b) = (l.patches[5].vertices(), m.patches[5].vertices());
        for i in 0..4 {
            assert_eq!((a[i].x, a[i].y), (b[i].x, b[i].y));
        }
        assert!(l.patches[5].centre().z.abs() < 1e-12);
        // A longer terrain is an extension.
        assert_eq!(large_slope(seed, 40).patches[..12], l.patches[..]);
    }
    // Too short for a slope: just moderate.
    assert_eq!(large_slope(3, 5), moderate(3, 5));
}

#[test]
fn large_slope_angles_and_kinds() {
    let n = 4000;
    let mut counts = [0usize; 4];
    let (mut lo, mut hi, mut sum) = (f64::INFINITY, f64::NEG_INFINITY, 0.0);
    for seed in 0..n {
        let l = large_slope(seed, 6);
        let (kind, angle) = (l.kinds[5], l.angles[5]);
        let deg = angle.to_degrees();
        assert!(
            (17.0..=25.0).contains(&deg),
            "seed {seed}: large slope of {deg} degrees"
        );
        assert!(
            ((angle * 1000.0) - (angle * 1000.0).round()).abs() < 1e-9,
            "seed {seed}: angle {angle} not rounded to 3 decimals"
        );
        assert!((l.patches[5].slope() - angle).abs() < 1e-12);
        counts[TiltKind::TILTED.iter().position(|&k| k == kind).unwrap()] += 1;
        lo = lo.min(deg);
        hi = hi.max(deg);
        sum += deg;
    }
    // Uniform over the 4 kinds: each 1000 ± 4.5 sigma (sigma = 27.4).
    for (k, c) in TiltKind::TILTED.iter().zip(counts) {
        assert!((877..=1123).contains(&c), "{k}: {c} of {n}: {counts:?}");
    }
    assert!(
        lo < 17.2 && hi > 24.8,
        "angles span only [{lo}, {hi}] degrees"
    );
    let mean = sum / n as f64;
    assert!((mean - 21.0).abs() < 0.15, "mean angle {mean} degrees");
}

// ---------------------------------------------------------------------------------------------------
// Errors: each names its field

#[test]
fn missing_field() {
    let mut v = good_json();
    v.as_object_mut().unwrap().remove("goal");
    assert_error(&error_of(&v), "goal", &["missing", "line"]);

    let mut v = good_json();
    v["start"]["feet"].as_object_mut().unwrap().remove("right");
    assert_error(&error_of(&v), "start.feet.right", &["missing"]);

    let mut v = good_json();
    v["start"].as_object_mut().unwrap().remove("swing");
    assert_error(&error_of(&v), "start.swing", &["missing"]);
}

#[test]
fn wrong_types() {
    let mut v = good_json();
    v["goal"] = json!("far away");
    assert_error(&error_of(&v), "goal", &["array", "a string"]);

    let mut v = good_json();
    v["patches"][2][1][0] = json!("0.2");
    assert_error(&error_of(&v), "patches[2][1][0]", &["number", "string"]);

    let mut v = good_json();
    v["start"]["com"] = json!(null);
    assert_error(&error_of(&v), "start.com", &["null"]);

    let mut v = good_json();
    v["generator"]["seed"] = json!(-1);
    assert_error(&error_of(&v), "generator.seed", &["non-negative integer"]);

    assert_error(&error_of(&json!([1, 2])), "json", &["object"]);
}

#[test]
fn wrong_vertex_count() {
    let mut v = good_json();
    v["patches"][3].as_array_mut().unwrap().pop();
    assert_error(&error_of(&v), "patches[3]", &["has 3 vertices, needs 4"]);

    let mut v = good_json();
    v["start"]["left_patch"]
        .as_array_mut()
        .unwrap()
        .push(json!([0.0, 0.5, 0.0]));
    assert_error(
        &error_of(&v),
        "start.left_patch",
        &["has 5 vertices, needs 4"],
    );

    let mut v = good_json();
    v["patches"][0][2] = json!([0.2, 0.0]);
    assert_error(
        &error_of(&v),
        "patches[0][2]",
        &["has 2 coordinates, needs 3"],
    );
}

#[test]
fn non_planar_patch() {
    let mut v = good_json();
    let z = v["patches"][2][3][2].as_f64().unwrap();
    v["patches"][2][3][2] = json!(z + 0.01);
    assert_error(&error_of(&v), "patches[2]", &["not planar"]);
}

#[test]
fn clockwise_and_degenerate_patches() {
    let mut v = good_json();
    v["patches"][1].as_array_mut().unwrap().reverse();
    assert_error(&error_of(&v), "patches[1]", &["clockwise"]);

    let mut v = good_json();
    v["start"]["right_patch"][1] = v["start"]["right_patch"][0].clone();
    assert_error(&error_of(&v), "start.right_patch", &["degenerate"]);
}

#[test]
fn nan_is_not_json() {
    let text = generate_file(GeneratorKind::Moderate, 3, 6)
        .to_json_pretty()
        .replacen("0.75", "NaN", 1);
    let e = error_of_text(&text);
    assert_error(
        &e,
        "json",
        &["line", "column", "NaN and Infinity are not JSON"],
    );

    let text = generate_file(GeneratorKind::Moderate, 3, 6)
        .to_json_pretty()
        .replacen("30.0", "Infinity", 1);
    assert_error(&error_of_text(&text), "json", &["not JSON numbers"]);

    // Other syntax errors give line and column but no hint.
    let e = error_of_text("{\"name\": \"x\",\n \"start\": }");
    assert_error(&e, "json", &["line 2"]);
    assert!(!e.message.contains("NaN"), "{e}");
}

#[test]
fn non_finite_numbers_built_in_rust() {
    let mut f = generate_file(GeneratorKind::Moderate, 3, 6);
    f.patches[4][1][2] = f64::NAN;
    assert_error(&f.validate().unwrap_err(), "patches[4][1]", &["finite"]);

    let mut f = generate_file(GeneratorKind::Moderate, 3, 6);
    f.start.com[2] = f64::INFINITY;
    assert_error(&f.validate().unwrap_err(), "start.com", &["finite"]);

    let mut f = generate_file(GeneratorKind::Moderate, 3, 6);
    f.goal[0] = f64::NAN;
    assert_error(&f.validate().unwrap_err(), "goal", &["finite"]);
}

#[test]
fn foot_off_its_patch() {
    let mut v = good_json();
    v["start"]["feet"]["left"] = json!([0.0, 0.1, 0.05]);
    assert_error(
        &error_of(&v),
        "start.feet.left",
        &["start.left_patch", "plane"],
    );

    // Inside the plane, outside the edges (the right foot put on the left patch's side).
    let mut v = good_json();
    v["start"]["feet"]["right"] = json!([0.0, 0.1, 0.0]);
    assert_error(
        &error_of(&v),
        "start.feet.right",
        &["start.right_patch", "outside"],
    );

    // On the edge is on the patch.
    let mut v = good_json();
    v["start"]["feet"]["right"] = json!([0.2, 0.0, 0.0]);
    TerrainFile::from_json(&v.to_string())
        .unwrap()
        .validate()
        .unwrap();

    let mut v = good_json();
    v["start"]["feet"]["left"] = json!([0.0, 0.1]);
    assert_error(&error_of(&v), "start.feet.left", &["has 2 coordinates"]);
}

#[test]
fn bad_swing() {
    let mut v = good_json();
    v["start"]["swing"] = json!("up");
    assert_error(
        &error_of(&v),
        "start.swing",
        &["\"left\" or \"right\"", "up"],
    );
}

#[test]
fn other_errors() {
    let mut v = good_json();
    v["name"] = json!("  ");
    assert_error(&error_of(&v), "name", &["empty"]);

    let mut v = good_json();
    v["patches"] = json!([]);
    assert_error(&error_of(&v), "patches", &["at least 1"]);

    let mut v = good_json();
    v["goal"] = json!([30.0, 0.0, 0.75]);
    assert_error(&error_of(&v), "goal", &["has 3 numbers, needs 2"]);

    let mut v = good_json();
    v["start"]["com_vel"] = json!([0.0, 0.0]);
    assert_error(&error_of(&v), "start.com_vel", &["has 2 coordinates"]);

    let mut v = good_json();
    v["generator"]["kind"] = json!("rubble");
    assert_error(&error_of(&v), "generator.kind", &["rubble"]);

    let mut v = good_json();
    v["tilts"][2]["kind"] = json!("x_positive");
    assert_error(&error_of(&v), "tilts[2].kind", &["X_positive"]);
}

#[test]
fn unreadable_file_names_its_path() {
    let path = Path::new("/nonexistent/lgrhp/terrain.json");
    let e = TerrainFile::read(path).unwrap_err();
    assert_error(&e, "file", &["/nonexistent/lgrhp/terrain.json"]);
}

#[test]
fn require_patches() {
    let t = generate_file(GeneratorKind::Moderate, 1, 40)
        .validate()
        .unwrap();
    t.require_patches(30, 4).unwrap();
    t.require_patches(37, 4).unwrap();
    let e = t.require_patches(38, 4).unwrap_err();
    assert_error(&e, "patches", &["has 40", "need 41"]);
    t.require_patches(0, 4).unwrap();

    let short = generate_file(GeneratorKind::LargeSlope, 1, 12)
        .validate()
        .unwrap();
    short.require_patches(8, 4).unwrap();
    let e = short.require_patches(30, 4).unwrap_err();
    assert_error(&e, "patches", &["has 12", "need 33", "30 cycles", "4-step"]);
    assert_eq!(Terrain::patches_needed(30, 4), 33);
    assert_eq!(Terrain::patches_needed(8, 4), 11);
    assert_eq!(Terrain::patches_needed(30, 1), 30);
    assert_eq!(short.horizon(10, 2).map(<[Patch]>::len), Some(2));
    assert!(short.horizon(11, 2).is_none());
}

// ---------------------------------------------------------------------------------------------------
// Suites, specs and the shipped terrains

fn read_manifest(suite: &str) -> Manifest {
    Manifest::read(&terrains_dir().join(suite).join("manifest.json")).unwrap()
}

#[test]
fn manifests() {
    for (suite, kind, steps, cycles) in [("cs1", "moderate", 40, 30), ("cs2", "large-slope", 12, 8)]
    {
        let m = read_manifest(suite);
        assert_eq!((m.suite.as_str(), m.kind.as_str()), (suite, kind));
        assert_eq!((m.steps, m.cycles), (steps, cycles));
        assert_eq!(
            (m.train.len(), m.validation.len(), m.test.len()),
            (80, 20, 100)
        );
        assert_eq!(m.default_split(), Split::Validation);
        let mut all = m.seeds(Split::All);
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), 200, "{suite}: the splits overlap");
        // The sealed test seeds are fresh: none below 90 000 (the seeds used before 2026-12-22 for
        // training, validation and generated training data are all below 10 000).
        assert!(m.test.iter().all(|&s| s >= 90_000), "{suite}");
        // Long enough for the suite's episodes with horizons of up to 4 steps.
        let t = m.generate(m.test[0]).unwrap().validate().unwrap();
        t.require_patches(m.cycles, 4).unwrap();
    }
    // The suites use disjoint seeds.
    let (a, b) = (read_manifest("cs1"), read_manifest("cs2"));
    assert!(a
        .seeds(Split::All)
        .iter()
        .all(|s| !b.seeds(Split::All).contains(s)));
}

#[test]
fn shipped_split_files_are_what_the_seeds_generate() {
    for (suite, split) in [
        ("cs1", Split::Validation),
        ("cs1", Split::Test),
        ("cs2", Split::Validation),
        ("cs2", Split::Test),
    ] {
        let m = read_manifest(suite);
        let seeds = m.seeds(split);
        let dir = terrains_dir().join(suite).join(split.name());
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        let mut expected: Vec<String> = seeds
            .iter()
            .map(|s| format!("{suite}-seed-{s}.json"))
            .collect();
        expected.sort();
        assert_eq!(
            names, expected,
            "{suite}: files in {split}/ differ from the {split} seeds"
        );
        for &seed in &seeds {
            let path = dir.join(format!("{suite}-seed-{seed}.json"));
            let text = std::fs::read_to_string(&path).unwrap();
            let generated = m.generate(seed).unwrap();
            let shipped = TerrainFile::from_json(&text).unwrap();
            assert_eq!(shipped, generated, "{}", path.display());
            assert_eq!(bits_of(&shipped), bits_of(&generated), "{}", path.display());
            assert_eq!(
                text,
                generated.to_json_pretty() + "\n",
                "{}: regenerate with lgrhp terrain suite",
                path.display()
            );
            assert_eq!(shipped.name, format!("{suite}-seed-{seed}"));
            shipped.validate().unwrap();
        }
        // The manifest's split reads those files; train is generated.
        assert_eq!(
            m.terrains(split).unwrap(),
            seeds
                .iter()
                .map(|&s| m.generate(s).unwrap())
                .collect::<Vec<_>>()
        );
        let train = m.terrains(Split::Train).unwrap();
        assert_eq!(train.len(), 80);
        assert_eq!(train[0], m.generate(m.train[0]).unwrap());
        assert_eq!(m.terrains(Split::All).unwrap().len(), 200);
    }
}

#[test]
fn demo_files_regenerate_from_their_generator_field() {
    let dir = terrains_dir().join("demo");
    let list = load_terrains(dir.to_str().unwrap()).unwrap();
    let names: Vec<String> = list
        .iter()
        .map(|(s, _)| {
            Path::new(s)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    for wanted in ["flat.json", "moderate.json", "large-slope.json"] {
        assert!(
            names.iter().any(|n| n == wanted),
            "no demo {wanted}: {names:?}"
        );
    }
    for (source, f) in &list {
        let t = f.validate().unwrap();
        assert!(
            f.description.as_deref().is_some_and(|d| !d.is_empty()),
            "{source} has no description"
        );
        let g = f
            .generator
            .as_ref()
            .expect("demo files say how they were made");
        let mut again = generate_file(g.kind.parse().unwrap(), g.seed, g.steps);
        again.name = f.name.clone();
        again.description = f.description.clone();
        let text = std::fs::read_to_string(source).unwrap();
        assert_eq!(text, again.to_json_pretty() + "\n", "{source}");
        if source.ends_with("large-slope.json") {
            let kind = &f.tilts.as_ref().unwrap()[LARGE_SLOPE_INDEX].kind;
            assert!(
                ["Y_positive", "X_positive", "X_negative"].contains(&kind.as_str()),
                "{kind}"
            );
            assert!(t.patches[LARGE_SLOPE_INDEX].slope().to_degrees() >= 17.0);
        }
    }
    let moderate = list
        .iter()
        .find(|(s, _)| s.ends_with("/moderate.json"))
        .unwrap();
    assert_eq!(moderate.1.generator.as_ref().unwrap().seed, 1);
}

#[test]
fn load_terrains_specs() {
    let root = terrains_dir();
    let cs1 = root.join("cs1");
    let s = |p: &Path| p.to_str().unwrap().to_string();

    // A directory: its files, sorted by name.
    let dir = load_terrains(&s(&cs1.join("validation"))).unwrap();
    assert_eq!(dir.len(), 20);
    let sources: Vec<&String> = dir.iter().map(|(s, _)| s).collect();
    let mut sorted = sources.clone();
    sorted.sort();
    assert_eq!(sources, sorted);

    // A glob.
    let glob = load_terrains(&s(&cs1.join("validation").join("cs1-seed-?4.json"))).unwrap();
    let names: Vec<&str> = glob.iter().map(|(_, f)| f.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "cs1-seed-14",
            "cs1-seed-24",
            "cs1-seed-34",
            "cs1-seed-44",
            "cs1-seed-54",
            "cs1-seed-64",
            "cs1-seed-74",
            "cs1-seed-84",
            "cs1-seed-94"
        ]
    );
    assert_eq!(
        load_terrains(&s(&cs1.join("validation").join("*.json")))
            .unwrap()
            .len(),
        20
    );

    // A single file.
    let one = load_terrains(&s(&root.join("demo").join("flat.json"))).unwrap();
    assert_eq!(one.len(), 1);
    assert_eq!(one[0].1.name, "flat");

    // A manifest: the validation split by default, the sealed test split only by name.
    let manifest = s(&cs1.join("manifest.json"));
    let validation = load_terrains(&manifest).unwrap();
    assert_eq!(validation.len(), 20);
    assert_eq!(
        validation,
        load_terrains(&format!("{manifest}#validation")).unwrap()
    );
    assert_eq!(
        validation,
        load_terrains(&format!("{manifest}#val")).unwrap()
    );
    let test = load_terrains(&format!("{manifest}#test")).unwrap();
    assert_eq!(test.len(), 100);
    assert_eq!(test[0].1.name, "cs1-seed-90000");
    let train = load_terrains(&format!("{manifest}#train")).unwrap();
    assert_eq!(train.len(), 80);
    assert_eq!(train[0].1.name, "cs1-seed-0");
    assert!(train[0].0.contains("cs1#train"), "{}", train[0].0);
    assert_eq!(
        load_terrains(&format!("{manifest}#all")).unwrap().len(),
        200
    );

    // Errors name the spec.
    let e = load_terrains(&format!("{manifest}#dev")).unwrap_err();
    assert!(e.to_string().contains("dev"), "{e}");
    let e = load_terrains(&s(&cs1.join("validation").join("nothing-*.json"))).unwrap_err();
    assert!(e.to_string().contains("no terrain files match"), "{e}");
    let e = load_terrains(&s(&cs1)).unwrap_err();
    assert!(e.to_string().contains("manifest"), "{e}");
    let e = load_terrains("/nonexistent/lgrhp/x.json").unwrap_err();
    assert!(e.to_string().contains("/nonexistent/lgrhp/x.json"), "{e}");
    assert!(matches!(
        resolve_spec(&manifest).unwrap()[..],
        [SpecItem::Manifest(_, None)]
    ));
}

#[test]
fn load_terrains_reports_the_bad_file() {
    let dir = scratch("bad_in_dir");
    generate_file(GeneratorKind::Flat, 0, 3)
        .write(&dir.join("a.json"))
        .unwrap();
    std::fs::write(dir.join("b.json"), "{\"name\": \"b\"").unwrap();
    std::fs::write(dir.join("notes.txt"), "not a terrain").unwrap();
    let e = load_terrains(dir.to_str().unwrap()).unwrap_err();
    assert!(e.field.ends_with("b.json: json"), "{e}");
    std::fs::remove_file(dir.join("b.json")).unwrap();
    assert_eq!(load_terrains(dir.to_str().unwrap()).unwrap().len(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn manifest_errors() {
    let good = json!({"suite": "x", "kind": "moderate", "steps": 40, "cycles": 30,
                      "train": [1, 2], "test": [3]});
    Manifest::from_json(&good.to_string()).unwrap();
    let bad = |patch: Value, field: &str, word: &str| {
        let mut v = good.clone();
        for (k, x) in patch.as_object().unwrap() {
            v[k] = x.clone();
        }
        let e = Manifest::from_json(&v.to_string()).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.message.contains(word), "{e}");
    };
    bad(json!({"test": [2]}), "test", "twice");
    bad(json!({"validation": [1]}), "validation", "twice");
    bad(json!({"validation": [3]}), "test", "twice");
    bad(json!({"kind": "rubble"}), "kind", "rubble");
    bad(json!({"steps": 20}), "steps", "at least 30");
    bad(
        json!({"kind": "large-slope", "steps": 5, "cycles": 2}),
        "steps",
        "at least 6",
    );
    bad(json!({"suite": "a/b"}), "suite", "a/b");
    bad(json!({"cycles": 0}), "cycles", "at least 1");
    // Without a validation split, a bare manifest names its test split (older manifests).
    let m = Manifest::from_json(&good.to_string()).unwrap();
    assert_eq!(m.default_split(), Split::Test);
    assert_eq!(m.seeds(Split::Validation), Vec::<u64>::new());
    let mut v = good.clone();
    v["validation"] = json!([7, 8]);
    let m = Manifest::from_json(&v.to_string()).unwrap();
    assert_eq!(m.default_split(), Split::Validation);
    assert_eq!(m.seeds(Split::All), [1, 2, 7, 8, 3]);
    let e = Manifest::from_json("{\"suite\": \"x\"}").unwrap_err();
    assert!(e.message.contains("missing field"), "{e}");

    // A stored split whose file is missing.
    let dir = scratch("manifest_missing");
    let mut v = good.clone();
    v["files"] = json!({"test": "test/"});
    std::fs::write(dir.join("manifest.json"), v.to_string()).unwrap();
    let m = Manifest::read(&dir.join("manifest.json")).unwrap();
    let e = m.terrains(Split::Test).unwrap_err();
    assert!(e.message.contains("x-seed-3.json is missing"), "{e}");
    assert_eq!(m.terrains(Split::Train).unwrap().len(), 2);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn later_slope_draws_change_only_the_slope() {
    for seed in [0u64, 7, 1039, 1064] {
        assert_eq!(large_slope_at(seed, 12, 0), large_slope(seed, 12));
        let first = large_slope(seed, 12);
        let mut seen = vec![(first.kinds[5], first.angles[5])];
        for draw in 1..6 {
            let l = large_slope_at(seed, 12, draw);
            for k in (0..12).filter(|&k| k != LARGE_SLOPE_INDEX) {
                assert_eq!(
                    l.patches[k], first.patches[k],
                    "seed {seed} draw {draw} patch {k}"
                );
            }
            let d = large_slope_draw_at(seed, draw);
            assert_eq!((l.kinds[5], l.angles[5]), d);
            assert!((17.0..=25.0).contains(&d.1.to_degrees()));
            seen.push(d);
        }
        // a stream, not one value repeated
        seen.dedup();
        assert!(seen.len() > 3, "seed {seed}: {seen:?}");
    }
}

#[test]
fn slope_draws_of_a_file_and_a_manifest() {
    // the draw is recorded in the file and regenerates it
    let f = generate_file_with_draw(GeneratorKind::LargeSlope, 1039, 12, 2);
    let g = f.generator.as_ref().unwrap();
    assert_eq!(g.slope_draw, Some(2));
    let text = f.to_json_pretty();
    assert!(text.contains("\"slope_draw\": 2"), "{text}");
    let back = TerrainFile::from_json(&text).unwrap();
    assert_eq!(bits_of(&back), bits_of(&f));
    assert_eq!(
        back.tilts.as_ref().unwrap()[5].angle,
        large_slope_draw_at(1039, 2).1
    );
    // draw 0 is not written; moderate terrains ignore draws
    let f0 = generate_file_with_draw(GeneratorKind::LargeSlope, 1039, 12, 0);
    assert!(!f0.to_json_pretty().contains("slope_draw"));
    assert_eq!(
        bits_of(&generate_file_with_draw(GeneratorKind::Moderate, 5, 12, 3)),
        bits_of(&generate_file(GeneratorKind::Moderate, 5, 12))
    );
    // a bad draw is a clear error
    let mut v: Value = serde_json::from_str(&text).unwrap();
    v["generator"]["slope_draw"] = json!(-1);
    assert_error(&error_of(&v), "generator.slope_draw", &[]);
    // manifests: the map is used, and checked
    let m = Manifest::from_json(
        r#"{"suite": "s", "kind": "large-slope", "steps": 12, "cycles": 8,
            "train": [1039], "test": [4], "slope_draws": {"1039": 2}}"#,
    )
    .unwrap();
    assert_eq!(
        bits_of(&m.generate(1039).unwrap())[..],
        {
            let mut f = generate_file_with_draw(GeneratorKind::LargeSlope, 1039, 12, 2);
            f.name = "s-seed-1039".to_string();
            bits_of(&f)
        }[..]
    );
    assert!(m.to_json_pretty().contains("\"slope_draws\""));
    for (bad, words) in [
        (
            r#"{"suite": "s", "kind": "large-slope", "steps": 12, "cycles": 8, "train": [1], "test": [2], "slope_draws": {"3": 1}}"#,
            "seed 3 is in neither split",
        ),
        (
            r#"{"suite": "s", "kind": "moderate", "steps": 12, "cycles": 8, "train": [1], "test": [2], "slope_draws": {"1": 1}}"#,
            "only large-slope suites",
        ),
    ] {
        let e = Manifest::from_json(bad).unwrap_err();
        assert_eq!(e.field, "slope_draws", "{e}");
        assert!(e.to_string().contains(words), "{e}");
    }
}

#[test]
fn a_manifest_names_the_seeds_the_ground_truth_fails_on_and_they_are_checked() {
    let m = Manifest::from_json(
        r#"{"suite": "s", "kind": "large-slope", "steps": 12, "cycles": 8, "train": [1], "test": [2, 4],
            "ground_truth_fails": {"seeds": [4], "command": "lgrhp eval ..."}}"#,
    )
    .unwrap();
    assert_eq!(m.ground_truth_fails.as_ref().unwrap().seeds, vec![4]);
    let back = Manifest::from_json(&m.to_json_pretty()).unwrap();
    assert_eq!(back, m);
    for (bad, field, words) in [
        (
            r#"{"suite": "s", "kind": "moderate", "steps": 12, "cycles": 8, "train": [1], "test": [2], "ground_truth_fails": {"seeds": [3], "command": "x"}}"#,
            "ground_truth_fails",
            "seed 3 is in neither split",
        ),
        (
            r#"{"suite": "s", "kind": "moderate", "steps": 12, "cycles": 8, "train": [1], "test": [2], "ground_truth_fails": {"seeds": [2]}}"#,
            "manifest",
            "missing field `command`",
        ),
    ] {
        let e = Manifest::from_json(bad).unwrap_err();
        assert_eq!(e.field, field, "{e}");
        assert!(e.to_string().contains(words), "{e}");
    }
    // the shipped CS2 manifest's list is checked against its splits on reading
    let cs2 = read_manifest("cs2");
    let g = cs2
        .ground_truth_fails
        .as_ref()
        .expect("the CS2 manifest names them");
    // three validation terrains no horizon crosses, and the test terrains the ground truth's
    // one run on the sealed test did not complete
    let (val, test): (Vec<u64>, Vec<u64>) =
        g.seeds.iter().partition(|s| cs2.validation.contains(s));
    assert_eq!(val, vec![1004, 1049, 1099]);
    assert_eq!(test.len(), 21);
    assert!(test.iter().all(|s| cs2.test.contains(s)), "{test:?}");
    assert!(g.command.contains("long:3,long:4"), "{}", g.command);
    assert!(g.command.contains("--method ground-truth"), "{}", g.command);
    assert!(read_manifest("cs1").ground_truth_fails.is_none());
}
