//! Data sets of (input, output, group) rows and their safetensors files.

use std::path::Path;

use safetensors::Dtype;

use crate::st::{self, Named};
use crate::{OracleError, INPUT_DIM, OUTPUT_DIM};

/// A data set: row-major arrays, one row per data point.
///
/// The group of a row is the seed of the terrain it comes from; the validation split of
/// [`crate::train`] puts whole groups on one side, so that validation measures generalisation
/// to unseen terrains.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Dataset {
    /// `n × 85`, row-major.
    pub inputs: Vec<f32>,
    /// `n × 14`, row-major.
    pub outputs: Vec<f32>,
    /// `n`: the terrain seed of each row.
    pub groups: Vec<u64>,
}

impl Dataset {
    /// An empty data set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    /// Whether there is no row.
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// Appends one row (values are stored as `f32`).
    pub fn push(&mut self, input: &[f64; INPUT_DIM], output: &[f64; OUTPUT_DIM], group: u64) {
        self.inputs.extend(input.iter().map(|&v| v as f32));
        self.outputs.extend(output.iter().map(|&v| v as f32));
        self.groups.push(group);
    }

    /// Appends all rows of `other`.
    pub fn extend(&mut self, other: &Dataset) {
        self.inputs.extend_from_slice(&other.inputs);
        self.outputs.extend_from_slice(&other.outputs);
        self.groups.extend_from_slice(&other.groups);
    }

    /// The inputs of row `i` (panics if `i >= len()`, like slice indexing).
    pub fn input(&self, i: usize) -> &[f32] {
        &self.inputs[i * INPUT_DIM..(i + 1) * INPUT_DIM]
    }

    /// The outputs of row `i` (panics if `i >= len()`, like slice indexing).
    pub fn output(&self, i: usize) -> &[f32] {
        &self.outputs[i * OUTPUT_DIM..(i + 1) * OUTPUT_DIM]
    }

    /// The rows `rows` (in that order) as a new data set. Indices must be `< len()`.
    pub fn subset(&self, rows: &[usize]) -> Dataset {
        let mut out = Dataset {
            inputs: Vec::with_capacity(rows.len() * INPUT_DIM),
            outputs: Vec::with_capacity(rows.len() * OUTPUT_DIM),
            groups: Vec::with_capacity(rows.len()),
        };
        for &i in rows {
            out.inputs.extend_from_slice(self.input(i));
            out.outputs.extend_from_slice(self.output(i));
            out.groups.push(self.groups[i]);
        }
        out
    }

    /// Checks that the three arrays agree in length and that every value is finite.
    pub fn validate(&self) -> Result<(), OracleError> {
        let n = self.groups.len();
        if self.inputs.len() != n * INPUT_DIM {
            return Err(OracleError::InvalidData(format!(
                "{} groups but {} input values (expected {n} × {INPUT_DIM} = {})",
                n,
                self.inputs.len(),
                n * INPUT_DIM
            )));
        }
        if self.outputs.len() != n * OUTPUT_DIM {
            return Err(OracleError::InvalidData(format!(
                "{} groups but {} output values (expected {n} × {OUTPUT_DIM} = {})",
                n,
                self.outputs.len(),
                n * OUTPUT_DIM
            )));
        }
        check_finite("inputs", &self.inputs, INPUT_DIM).map_err(OracleError::InvalidData)?;
        check_finite("outputs", &self.outputs, OUTPUT_DIM).map_err(OracleError::InvalidData)?;
        Ok(())
    }

    /// Writes a safetensors file with tensors `inputs` (F32 `[n, 85]`), `outputs`
    /// (F32 `[n, 14]`) and `groups` (U64 `[n]`): first to a temporary file beside `path`,
    /// then renamed to `path`. The data set is validated first.
    pub fn save(&self, path: &Path) -> Result<(), OracleError> {
        self.validate()?;
        let n = self.len();
        let tensors = [
            Named {
                name: "inputs".into(),
                dtype: Dtype::F32,
                shape: vec![n, INPUT_DIM],
                bytes: st::f32_bytes(&self.inputs),
            },
            Named {
                name: "outputs".into(),
                dtype: Dtype::F32,
                shape: vec![n, OUTPUT_DIM],
                bytes: st::f32_bytes(&self.outputs),
            },
            Named {
                name: "groups".into(),
                dtype: Dtype::U64,
                shape: vec![n],
                bytes: st::u64_bytes(&self.groups),
            },
        ];
        let bytes = st::serialize(path, &tensors)?;
        st::write_atomic(path, &bytes)
    }

    /// Reads a file written by [`Dataset::save`] (or by another tool in the same layout;
    /// `groups` may also be I64, reinterpreted bit for bit as u64). Checks the tensors' names,
    /// dtypes and shapes, that the row counts agree, and that every value is finite; the error
    /// names the file and what is wrong.
    pub fn load(path: &Path) -> Result<Dataset, OracleError> {
        let bytes = st::read(path)?;
        let file = st::parse(path, &bytes)?;
        let get = |name: &str| {
            file.tensor(name).map_err(|_| {
                let mut names = file.names();
                names.sort();
                OracleError::file(
                    path,
                    format!("has no tensor \"{name}\" (it has {names:?}; a data set needs \"inputs\", \"outputs\" and \"groups\")"),
                )
            })
        };
        let inputs = get("inputs")?;
        let outputs = get("outputs")?;
        let groups = get("groups")?;
        let bad = |message: String| OracleError::file(path, message);

        for (name, view, cols) in [
            ("inputs", &inputs, INPUT_DIM),
            ("outputs", &outputs, OUTPUT_DIM),
        ] {
            if view.dtype() != Dtype::F32 {
                return Err(bad(format!(
                    "tensor \"{name}\" has dtype {:?}, expected F32",
                    view.dtype()
                )));
            }
            if view.shape().len() != 2 || view.shape()[1] != cols {
                return Err(bad(format!(
                    "tensor \"{name}\" has shape {:?}, expected [n, {cols}]",
                    view.shape()
                )));
            }
        }
        if !matches!(groups.dtype(), Dtype::U64 | Dtype::I64) {
            return Err(bad(format!(
                "tensor \"groups\" has dtype {:?}, expected U64 or I64",
                groups.dtype()
            )));
        }
        if groups.shape().len() != 1 {
            return Err(bad(format!(
                "tensor \"groups\" has shape {:?}, expected [n]",
                groups.shape()
            )));
        }
        let n = inputs.shape()[0];
        if outputs.shape()[0] != n || groups.shape()[0] != n {
            return Err(bad(format!(
                "row counts disagree: inputs {n}, outputs {}, groups {}",
                outputs.shape()[0],
                groups.shape()[0]
            )));
        }
        let data = Dataset {
            inputs: st::bytes_f32(inputs.data()),
            outputs: st::bytes_f32(outputs.data()),
            groups: st::bytes_u64(groups.data()),
        };
        check_finite("inputs", &data.inputs, INPUT_DIM).map_err(bad)?;
        check_finite("outputs", &data.outputs, OUTPUT_DIM).map_err(bad)?;
        Ok(data)
    }
}

/// The first non-finite value of a row-major array, as a message.
fn check_finite(name: &str, values: &[f32], cols: usize) -> Result<(), String> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(k) => Err(format!(
            "{name} row {} column {} is not finite ({})",
            k / cols,
            k % cols,
            values[k]
        )),
    }
}
