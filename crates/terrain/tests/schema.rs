//! `schemas/terrain.schema.json`: a valid draft 2020-12 schema that accepts every shipped terrain
//! file and generated terrain, and rejects malformed files (which the Rust validator rejects too).

use std::path::{Path, PathBuf};

use lgrhp_terrain::{generate_file, GeneratorKind, TerrainFile};
use serde_json::{json, Value};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn schema() -> Value {
    read_json(&root().join("schemas/terrain.schema.json"))
}

fn validator() -> jsonschema::Validator {
    let s = schema();
    jsonschema::meta::validate(&s).expect("the schema is a valid JSON Schema");
    jsonschema::draft202012::new(&s).expect("the schema compiles as draft 2020-12")
}

fn errors(v: &jsonschema::Validator, instance: &Value) -> Vec<String> {
    v.iter_errors(instance)
        .map(|e| format!("{}: {e}", e.instance_path))
        .collect()
}

/// Every `*.json` under `dir` (recursively) but manifests.
fn terrain_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            terrain_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "json")
            && path.file_name().is_some_and(|n| n != "manifest.json")
        {
            out.push(path);
        }
    }
}

#[test]
fn schema_declares_draft_2020_12() {
    assert_eq!(
        schema()["$schema"],
        json!("https://json-schema.org/draft/2020-12/schema")
    );
    // Descriptions for the fields, and the vertex order spelled out.
    let s = schema();
    for field in ["name", "start", "patches", "goal", "generator", "tilts"] {
        assert!(
            s["properties"][field]["description"].is_string(),
            "no description of {field}"
        );
    }
    let patch = s["$defs"]["patch"]["description"].as_str().unwrap();
    assert!(patch
        .contains("p1 (x_max, y_max), p2 (x_min, y_max), p3 (x_min, y_min), p4 (x_max, y_min)"));
}

#[test]
fn every_shipped_terrain_validates() {
    let v = validator();
    let mut files = Vec::new();
    terrain_files(&root().join("terrains"), &mut files);
    files.sort();
    assert!(
        files.len() >= 43,
        "only {} shipped terrain files",
        files.len()
    );
    for path in &files {
        let instance = read_json(path);
        let errs = errors(&v, &instance);
        assert!(errs.is_empty(), "{}: {errs:?}", path.display());
    }
    // Generated ones too, with and without the optional fields.
    for kind in GeneratorKind::ALL {
        for seed in [0, 5, u64::MAX] {
            let f = generate_file(kind, seed, kind.default_steps());
            let instance: Value = serde_json::from_str(&f.to_json_pretty()).unwrap();
            assert!(errors(&v, &instance).is_empty(), "{kind} seed {seed}");
            let bare = f.validate().unwrap().to_file();
            let instance: Value = serde_json::from_str(&bare.to_json_pretty()).unwrap();
            assert!(errors(&v, &instance).is_empty(), "{kind} seed {seed} bare");
        }
    }
}

#[test]
fn bad_files_are_rejected_by_the_schema_and_the_validator() {
    let v = validator();
    let good: Value =
        serde_json::from_str(&generate_file(GeneratorKind::Moderate, 2, 6).to_json_pretty())
            .unwrap();
    assert!(v.is_valid(&good));
    type Edit = fn(&mut Value);
    let cases: [(&str, Edit); 12] = [
        ("no goal", |v| {
            v.as_object_mut().unwrap().remove("goal");
        }),
        ("no start.feet", |v| {
            v["start"].as_object_mut().unwrap().remove("feet");
        }),
        ("3 vertices", |v| {
            v["patches"][3].as_array_mut().unwrap().pop();
        }),
        ("2 coordinates", |v| v["patches"][0][1] = json!([0.2, 1.0])),
        ("string coordinate", |v| {
            v["start"]["com"][2] = json!("0.75")
        }),
        ("bad swing", |v| v["start"]["swing"] = json!("up")),
        ("empty name", |v| v["name"] = json!("")),
        ("3-number goal", |v| v["goal"] = json!([30.0, 0.0, 0.75])),
        ("no patches", |v| v["patches"] = json!([])),
        ("unknown generator", |v| {
            v["generator"]["kind"] = json!("rubble")
        }),
        ("negative seed", |v| v["generator"]["seed"] = json!(-3)),
        ("unknown tilt kind", |v| {
            v["tilts"][0]["kind"] = json!("sideways")
        }),
    ];
    for (what, edit) in cases {
        let mut bad = good.clone();
        edit(&mut bad);
        assert!(!v.is_valid(&bad), "the schema accepts a file with {what}");
        let rust = TerrainFile::from_json(&bad.to_string()).and_then(|f| f.validate());
        assert!(rust.is_err(), "the validator accepts a file with {what}");
    }
    // What only the validator sees: geometry.
    let mut not_planar = good.clone();
    not_planar["patches"][2][3][2] = json!(0.5);
    assert!(v.is_valid(&not_planar));
    assert!(TerrainFile::from_json(&not_planar.to_string())
        .unwrap()
        .validate()
        .is_err());
    // Extra fields are allowed by both.
    let mut extra = good.clone();
    extra["colour"] = json!("green");
    assert!(v.is_valid(&extra));
    TerrainFile::from_json(&extra.to_string())
        .unwrap()
        .validate()
        .unwrap();
}
