//! Data sets: push / extend, safetensors round trip, and rejection of bad files.

use std::collections::HashMap;
use std::fs;
use std::path::{Path, PathBuf};

use lgrhp_oracle::{Dataset, INPUT_DIM, OUTPUT_DIM};
use safetensors::tensor::TensorView;
use safetensors::Dtype;

fn temp_path(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("oracle-dataset");
    fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn sample(n: usize) -> Dataset {
    let mut d = Dataset::new();
    for r in 0..n {
        let mut x = [0.0f64; INPUT_DIM];
        let mut y = [0.0f64; OUTPUT_DIM];
        for (j, v) in x.iter_mut().enumerate() {
            *v = (r * 100 + j) as f64 * 0.125 - 3.0;
        }
        for (k, v) in y.iter_mut().enumerate() {
            *v = -((r * 10 + k) as f64) / 3.0;
        }
        d.push(&x, &y, u64::MAX - (r % 3) as u64);
    }
    d
}

/// Writes a safetensors file from (name, dtype, shape, little-endian bytes).
fn write_raw(path: &Path, tensors: &[(&str, Dtype, Vec<usize>, Vec<u8>)]) {
    let views: HashMap<String, TensorView> = tensors
        .iter()
        .map(|(n, d, s, b)| (n.to_string(), TensorView::new(*d, s.clone(), b).unwrap()))
        .collect();
    fs::write(path, safetensors::serialize(views, None).unwrap()).unwrap();
}

fn f32s(n: usize, v: f32) -> Vec<u8> {
    (0..n).flat_map(|_| v.to_le_bytes()).collect()
}

fn i64s(values: &[i64]) -> Vec<u8> {
    values.iter().flat_map(|v| v.to_le_bytes()).collect()
}

fn load_err(path: &Path) -> String {
    Dataset::load(path)
        .expect_err("should be refused")
        .to_string()
}

#[test]
fn push_extend_and_round_trip() {
    let mut d = sample(5);
    assert_eq!(d.len(), 5);
    assert!(!d.is_empty() && Dataset::new().is_empty());
    assert_eq!(d.inputs.len(), 5 * INPUT_DIM);
    assert_eq!(d.input(1)[2], 100.0 * 0.125 + 2.0 * 0.125 - 3.0);
    assert_eq!(d.output(4)[13], -(53.0f32 / 3.0));
    d.extend(&sample(2));
    assert_eq!(d.len(), 7);
    assert_eq!(d.groups[5], u64::MAX);
    assert_eq!(d.subset(&[6, 0]).groups, vec![u64::MAX - 1, u64::MAX]);

    let path = temp_path("round.safetensors");
    d.save(&path).unwrap();
    assert_eq!(Dataset::load(&path).unwrap(), d);
    // No temporary file is left beside it.
    let leftovers = fs::read_dir(path.parent().unwrap())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .contains(".tmp")
        })
        .count();
    assert_eq!(leftovers, 0);

    let empty = temp_path("empty.safetensors");
    Dataset::new().save(&empty).unwrap();
    assert_eq!(Dataset::load(&empty).unwrap(), Dataset::new());
}

#[test]
fn i64_groups_are_accepted() {
    let path = temp_path("i64.safetensors");
    write_raw(
        &path,
        &[
            (
                "inputs",
                Dtype::F32,
                vec![2, INPUT_DIM],
                f32s(2 * INPUT_DIM, 1.5),
            ),
            (
                "outputs",
                Dtype::F32,
                vec![2, OUTPUT_DIM],
                f32s(2 * OUTPUT_DIM, -2.0),
            ),
            ("groups", Dtype::I64, vec![2], i64s(&[42, 7])),
        ],
    );
    let d = Dataset::load(&path).unwrap();
    assert_eq!(d.groups, vec![42, 7]);
    assert_eq!(d.inputs, vec![1.5; 2 * INPUT_DIM]);
}

#[test]
fn wrong_files_are_refused() {
    let path = temp_path("bad.safetensors");
    let good_in = (
        "inputs",
        Dtype::F32,
        vec![3, INPUT_DIM],
        f32s(3 * INPUT_DIM, 0.0),
    );
    let good_out = (
        "outputs",
        Dtype::F32,
        vec![3, OUTPUT_DIM],
        f32s(3 * OUTPUT_DIM, 0.0),
    );
    let good_groups = ("groups", Dtype::I64, vec![3], i64s(&[1, 2, 3]));

    write_raw(
        &path,
        &[
            ("inputs", Dtype::F32, vec![3, 84], f32s(3 * 84, 0.0)),
            good_out.clone(),
            good_groups.clone(),
        ],
    );
    let msg = load_err(&path);
    assert!(
        msg.contains("bad.safetensors")
            && msg.contains("\"inputs\" has shape [3, 84], expected [n, 85]"),
        "{msg}"
    );

    write_raw(
        &path,
        &[
            good_in.clone(),
            (
                "outputs",
                Dtype::F32,
                vec![3 * OUTPUT_DIM],
                f32s(3 * OUTPUT_DIM, 0.0),
            ),
            good_groups.clone(),
        ],
    );
    let msg = load_err(&path);
    assert!(
        msg.contains("\"outputs\" has shape [42], expected [n, 14]"),
        "{msg}"
    );

    write_raw(
        &path,
        &[
            good_in.clone(),
            good_out.clone(),
            ("groups", Dtype::I64, vec![2], i64s(&[1, 2])),
        ],
    );
    let msg = load_err(&path);
    assert!(
        msg.contains("row counts disagree: inputs 3, outputs 3, groups 2"),
        "{msg}"
    );

    write_raw(
        &path,
        &[
            good_in.clone(),
            good_out.clone(),
            ("groups", Dtype::F32, vec![3], f32s(3, 1.0)),
        ],
    );
    let msg = load_err(&path);
    assert!(
        msg.contains("\"groups\" has dtype F32, expected U64 or I64"),
        "{msg}"
    );

    let f64_in: Vec<u8> = (0..3 * INPUT_DIM)
        .flat_map(|_| 0f64.to_le_bytes())
        .collect();
    write_raw(
        &path,
        &[
            ("inputs", Dtype::F64, vec![3, INPUT_DIM], f64_in),
            good_out.clone(),
            good_groups.clone(),
        ],
    );
    let msg = load_err(&path);
    assert!(
        msg.contains("\"inputs\" has dtype F64, expected F32"),
        "{msg}"
    );

    write_raw(&path, &[good_in.clone(), good_groups.clone()]);
    let msg = load_err(&path);
    assert!(msg.contains("has no tensor \"outputs\""), "{msg}");

    let mut nan_out = f32s(3 * OUTPUT_DIM, 0.0);
    nan_out[(OUTPUT_DIM + 5) * 4..(OUTPUT_DIM + 6) * 4].copy_from_slice(&f32::NAN.to_le_bytes());
    write_raw(
        &path,
        &[
            good_in.clone(),
            ("outputs", Dtype::F32, vec![3, OUTPUT_DIM], nan_out),
            good_groups.clone(),
        ],
    );
    let msg = load_err(&path);
    assert!(
        msg.contains("outputs row 1 column 5 is not finite"),
        "{msg}"
    );

    write_raw(&path, &[good_in, good_out, good_groups]);
    let bytes = fs::read(&path).unwrap();
    fs::write(&path, &bytes[..bytes.len() - 10]).unwrap();
    let msg = load_err(&path);
    assert!(msg.contains("not a valid safetensors file"), "{msg}");

    let msg = load_err(&temp_path("absent.safetensors"));
    assert!(
        msg.contains("absent.safetensors") && msg.contains("missing"),
        "{msg}"
    );
}

#[test]
fn inconsistent_data_sets_are_not_saved() {
    let path = temp_path("inconsistent.safetensors");
    let mut d = sample(2);
    d.inputs.pop();
    let msg = d.save(&path).unwrap_err().to_string();
    assert!(msg.contains("input values"), "{msg}");
    let mut d = sample(2);
    d.inputs[INPUT_DIM + 4] = f32::INFINITY;
    let msg = d.save(&path).unwrap_err().to_string();
    assert!(msg.contains("inputs row 1 column 4 is not finite"), "{msg}");
    assert!(!path.exists());
}
