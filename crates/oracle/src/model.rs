//! The trained network: model directories and inference with plain `f32` loops.

use std::fs;
use std::path::Path;

use safetensors::Dtype;
use serde::{Deserialize, Serialize};

use crate::st::{self, Named};
use crate::train::{EpochLog, TrainConfig, TrainReport};
use crate::{OracleError, INPUT_DIM, LGRHP_VERSION, OUTPUT_DIM, STD_FLOOR};

/// The `format` of `config.json`.
pub const MODEL_FORMAT: &str = "lgrhp-oracle";
/// The newest `format_version` of `config.json` this build reads. Plain (MSE) models are written
/// as version 1, which every build reads; mixture-density models
/// ([`ModelConfig::mixture_components`] > 0) as version 2, so that a build that does not know
/// the mixture head refuses them instead of misreading the output layer.
pub const MODEL_FORMAT_VERSION: u32 = 2;

/// Smallest standard deviation of a mixture component, in standardised output units: the
/// network's log σ is clamped to `ln(MIXTURE_SIGMA_MIN)` so that no component can collapse
/// onto a few training rows.
pub const MIXTURE_SIGMA_MIN: f64 = 0.05;

const WEIGHTS_FILE: &str = "model.safetensors";
const CONFIG_FILE: &str = "config.json";
const NORMALISATION_FILE: &str = "normalisation.json";

/// The content of `config.json`: the architecture and how it was trained.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ModelConfig {
    /// Always [`MODEL_FORMAT`].
    pub format: String,
    /// [`MODEL_FORMAT_VERSION`] when written.
    pub format_version: u32,
    /// The lgrhp version that trained the model.
    pub lgrhp_version: String,
    /// Number of inputs ([`INPUT_DIM`]).
    pub input_dim: usize,
    /// Number of outputs ([`OUTPUT_DIM`]).
    pub output_dim: usize,
    /// Widths of the hidden layers.
    pub hidden: Vec<usize>,
    /// Activation of the hidden layers: `"relu"`.
    pub activation: String,
    /// Number of components of a mixture-density head (0: the plain head, 14 outputs trained on
    /// the MSE). With K > 0 the last layer writes `K + 2·K·14` numbers: the K mixing logits,
    /// then the K component means (14 each), then their log standard deviations (14 each), all
    /// in standardised output units; [`Oracle::predict`] returns the mean of the most probable
    /// component.
    #[serde(default)]
    pub mixture_components: usize,
    /// The configuration it was trained with.
    #[serde(default)]
    pub train_config: TrainConfig,
}

impl ModelConfig {
    pub(crate) fn new(train_config: &TrainConfig) -> Self {
        ModelConfig {
            format: MODEL_FORMAT.into(),
            format_version: if train_config.mixture_components > 0 {
                2
            } else {
                1
            },
            lgrhp_version: LGRHP_VERSION.into(),
            input_dim: INPUT_DIM,
            output_dim: OUTPUT_DIM,
            hidden: train_config.hidden.clone(),
            activation: "relu".into(),
            mixture_components: train_config.mixture_components,
            train_config: train_config.clone(),
        }
    }

    /// Width of the network's last layer: `output_dim`, or `K + 2·K·output_dim` with a mixture
    /// head of K components.
    pub fn net_output_width(&self) -> usize {
        match self.mixture_components {
            0 => self.output_dim,
            k => k + 2 * k * self.output_dim,
        }
    }

    /// Layer widths from input to output: `[85, hidden.., 14]` (the last one
    /// [`ModelConfig::net_output_width`]).
    pub fn widths(&self) -> Vec<usize> {
        let mut w = Vec::with_capacity(self.hidden.len() + 2);
        w.push(self.input_dim);
        w.extend_from_slice(&self.hidden);
        w.push(self.net_output_width());
        w
    }
}

/// The content of `normalisation.json`: `x_net = (x - input_mean) / input_std` and
/// `y = y_net * output_std + output_mean`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Normalisation {
    /// Whether the maps are a standardisation (false: identity, means 0 and stds 1).
    pub standardised: bool,
    pub input_mean: Vec<f64>,
    pub input_std: Vec<f64>,
    pub output_mean: Vec<f64>,
    pub output_std: Vec<f64>,
}

impl Normalisation {
    /// The identity maps.
    pub fn identity() -> Self {
        Normalisation {
            standardised: false,
            input_mean: vec![0.0; INPUT_DIM],
            input_std: vec![1.0; INPUT_DIM],
            output_mean: vec![0.0; OUTPUT_DIM],
            output_std: vec![1.0; OUTPUT_DIM],
        }
    }

    /// Column means and population standard deviations (floored at [`STD_FLOOR`]) of the given
    /// rows of `inputs` (n × 85) and `outputs` (n × 14), computed in `f64`.
    pub(crate) fn fit(inputs: &[f32], outputs: &[f32], rows: &[usize]) -> Self {
        let (input_mean, input_std) = column_stats(inputs, INPUT_DIM, rows);
        let (output_mean, output_std) = column_stats(outputs, OUTPUT_DIM, rows);
        Normalisation {
            standardised: true,
            input_mean,
            input_std,
            output_mean,
            output_std,
        }
    }

    /// The standardised network input of one row.
    #[inline]
    pub(crate) fn input(&self, j: usize, x: f64) -> f32 {
        ((x - self.input_mean[j]) / self.input_std[j]) as f32
    }

    /// The standardised target of one output.
    #[inline]
    pub(crate) fn output_to_net(&self, j: usize, y: f64) -> f32 {
        ((y - self.output_mean[j]) / self.output_std[j]) as f32
    }

    /// An output in original units from the network's output.
    #[inline]
    pub(crate) fn output(&self, j: usize, y_net: f32) -> f64 {
        y_net as f64 * self.output_std[j] + self.output_mean[j]
    }

    fn check(&self) -> Result<(), String> {
        for (name, v, n, is_std) in [
            ("input_mean", &self.input_mean, INPUT_DIM, false),
            ("input_std", &self.input_std, INPUT_DIM, true),
            ("output_mean", &self.output_mean, OUTPUT_DIM, false),
            ("output_std", &self.output_std, OUTPUT_DIM, true),
        ] {
            if v.len() != n {
                return Err(format!("{name} has {} values, expected {n}", v.len()));
            }
            if let Some(k) = v.iter().position(|x| !x.is_finite()) {
                return Err(format!("{name}[{k}] is not finite"));
            }
            if is_std {
                if let Some(k) = v.iter().position(|&x| x <= 0.0) {
                    return Err(format!("{name}[{k}] is {}, expected > 0", v[k]));
                }
            }
        }
        Ok(())
    }
}

fn column_stats(values: &[f32], cols: usize, rows: &[usize]) -> (Vec<f64>, Vec<f64>) {
    let n = rows.len().max(1) as f64;
    let mut mean = vec![0.0f64; cols];
    for &r in rows {
        for (m, &v) in mean.iter_mut().zip(&values[r * cols..(r + 1) * cols]) {
            *m += v as f64;
        }
    }
    for m in &mut mean {
        *m /= n;
    }
    let mut var = vec![0.0f64; cols];
    for &r in rows {
        for ((s, &v), m) in var
            .iter_mut()
            .zip(&values[r * cols..(r + 1) * cols])
            .zip(&mean)
        {
            let d = v as f64 - m;
            *s += d * d;
        }
    }
    let std = var
        .into_iter()
        .map(|s| (s / n).sqrt().max(STD_FLOOR))
        .collect();
    (mean, std)
}

/// One dense layer, `y = W x + b`.
#[derive(Clone, Debug)]
struct Dense {
    inputs: usize,
    outputs: usize,
    /// `W`, `outputs × inputs` row-major (as saved).
    weight: Vec<f32>,
    /// `Wᵀ`, `inputs × outputs` row-major: row `i` is the contribution of input `i`.
    weight_t: Vec<f32>,
    bias: Vec<f32>,
}

impl Dense {
    fn new(inputs: usize, outputs: usize, weight: Vec<f32>, bias: Vec<f32>) -> Self {
        let mut weight_t = vec![0.0f32; inputs * outputs];
        for o in 0..outputs {
            for i in 0..inputs {
                weight_t[i * outputs + o] = weight[o * inputs + i];
            }
        }
        Dense {
            inputs,
            outputs,
            weight,
            weight_t,
            bias,
        }
    }

    /// `y = W x + b`, then ReLU if `relu`. Sums over the inputs in index order, four at a
    /// time, skipping inputs that are exactly zero (which changes no result: the skipped terms
    /// are `0 · w` with finite `w`).
    #[inline]
    fn forward(&self, x: &[f32], y: &mut [f32], relu: bool) {
        let out = self.outputs;
        let y = &mut y[..out];
        y.copy_from_slice(&self.bias);
        let x = &x[..self.inputs];
        let mut nz = [0usize; 4];
        let mut k = 0;
        for (i, &xi) in x.iter().enumerate() {
            if xi != 0.0 {
                nz[k] = i;
                k += 1;
                if k == 4 {
                    let w0 = &self.weight_t[nz[0] * out..nz[0] * out + out];
                    let w1 = &self.weight_t[nz[1] * out..nz[1] * out + out];
                    let w2 = &self.weight_t[nz[2] * out..nz[2] * out + out];
                    let w3 = &self.weight_t[nz[3] * out..nz[3] * out + out];
                    let (a, b, c, d) = (x[nz[0]], x[nz[1]], x[nz[2]], x[nz[3]]);
                    for ((((yj, &p), &q), &r), &s) in y.iter_mut().zip(w0).zip(w1).zip(w2).zip(w3) {
                        *yj += a * p + b * q + c * r + d * s;
                    }
                    k = 0;
                }
            }
        }
        for &i in &nz[..k] {
            let w = &self.weight_t[i * out..i * out + out];
            let a = x[i];
            for (yj, &p) in y.iter_mut().zip(w) {
                *yj += a * p;
            }
        }
        if relu {
            for v in y.iter_mut() {
                *v = v.max(0.0);
            }
        }
    }
}

/// A trained network, ready for inference.
#[derive(Clone, Debug)]
pub struct Oracle {
    config: ModelConfig,
    normalisation: Normalisation,
    layers: Vec<Dense>,
    max_width: usize,
}

impl Oracle {
    /// Builds an oracle from weights in the saved layout (`W` as `out × in` row-major), checking
    /// everything; `source` names where the weights come from in error messages.
    pub(crate) fn from_parts(
        config: ModelConfig,
        normalisation: Normalisation,
        weights: Vec<(Vec<f32>, Vec<f32>)>,
    ) -> Result<Self, String> {
        let widths = config.widths();
        if weights.len() != widths.len() - 1 {
            return Err(format!(
                "{} layers of weights, but the architecture has {}",
                weights.len(),
                widths.len() - 1
            ));
        }
        normalisation.check()?;
        let mut layers = Vec::with_capacity(weights.len());
        for (l, (w, b)) in weights.into_iter().enumerate() {
            let (i, o) = (widths[l], widths[l + 1]);
            if w.len() != i * o || b.len() != o {
                return Err(format!(
                    "layer {l} has {} weights and {} biases, expected {o} × {i} and {o}",
                    w.len(),
                    b.len()
                ));
            }
            layers.push(Dense::new(i, o, w, b));
        }
        let max_width = widths.iter().copied().max().unwrap_or(0);
        Ok(Oracle {
            config,
            normalisation,
            layers,
            max_width,
        })
    }

    /// The architecture and training configuration (`config.json`).
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The input and output maps (`normalisation.json`).
    pub fn normalisation(&self) -> &Normalisation {
        &self.normalisation
    }

    /// Number of weights and biases.
    pub fn parameter_count(&self) -> usize {
        self.layers
            .iter()
            .map(|l| l.weight.len() + l.bias.len())
            .sum()
    }

    /// Weights and biases of every layer, `W` as `out × in` row-major (the saved layout).
    pub fn weights(&self) -> Vec<(&[f32], &[f32])> {
        self.layers
            .iter()
            .map(|l| (l.weight.as_slice(), l.bias.as_slice()))
            .collect()
    }

    /// The network on standardised inputs `x` (length 85); the raw last layer
    /// ([`ModelConfig::net_output_width`] numbers) is written into `buf_a`. Both buffers have
    /// length `max_width`.
    #[inline]
    fn run(&self, buf_a: &mut [f32], buf_b: &mut [f32]) {
        let last = self.layers.len() - 1;
        let width = self.config.net_output_width();
        let (mut cur, mut next) = (buf_a, buf_b);
        for (l, layer) in self.layers.iter().enumerate() {
            layer.forward(cur, next, l < last);
            std::mem::swap(&mut cur, &mut next);
        }
        // After an odd number of layers the result is in what was `buf_b`; copy it back.
        if self.layers.len() % 2 == 1 {
            next[..width].copy_from_slice(&cur[..width]);
        }
    }

    /// The standardised prediction of the raw last layer `net`: the plain head's 14 outputs, or
    /// the mean of the mixture component with the largest logit.
    #[inline]
    fn head<'a>(&self, net: &'a [f32]) -> &'a [f32] {
        crate::train::head_prediction(net, self.config.mixture_components)
    }

    /// Runs the network on one row of original inputs (refusing non-finite ones) and leaves the
    /// raw last layer in `a`.
    fn run_row(
        &self,
        input: &[f64; INPUT_DIM],
        a: &mut [f32],
        b: &mut [f32],
    ) -> Result<(), OracleError> {
        if let Some(index) = input.iter().position(|v| !v.is_finite()) {
            return Err(OracleError::NonFiniteInput {
                index,
                value: input[index],
            });
        }
        for (j, (dst, &x)) in a.iter_mut().zip(input).enumerate() {
            *dst = self.normalisation.input(j, x);
        }
        self.run(a, b);
        Ok(())
    }

    /// One standardised 14-vector in original units, refusing non-finite results.
    fn to_original(&self, net: &[f32]) -> Result<[f64; OUTPUT_DIM], OracleError> {
        let mut out = [0.0f64; OUTPUT_DIM];
        for (j, o) in out.iter_mut().enumerate() {
            *o = self.normalisation.output(j, net[j]);
            if !o.is_finite() {
                return Err(OracleError::NonFiniteOutput {
                    index: j,
                    value: *o,
                });
            }
        }
        Ok(out)
    }

    /// One prediction in original units (with a mixture head: the mean of the most probable
    /// component). Errors if an input is NaN or infinite (naming the first such index) or if
    /// the result is not finite.
    pub fn predict(&self, input: &[f64; INPUT_DIM]) -> Result<[f64; OUTPUT_DIM], OracleError> {
        let mut a = vec![0.0f32; self.max_width];
        let mut b = vec![0.0f32; self.max_width];
        self.run_row(input, &mut a, &mut b)?;
        self.to_original(self.head(&a))
    }

    /// Every component of a mixture head, most probable first: `(weight, mean)` with the
    /// weights the softmax of the logits (summing to 1) and the means in original units. A
    /// plain head gives its one prediction with weight 1.
    pub fn predict_components(
        &self,
        input: &[f64; INPUT_DIM],
    ) -> Result<Vec<(f64, [f64; OUTPUT_DIM])>, OracleError> {
        let mut a = vec![0.0f32; self.max_width];
        let mut b = vec![0.0f32; self.max_width];
        self.run_row(input, &mut a, &mut b)?;
        let k = self.config.mixture_components;
        if k == 0 {
            return Ok(vec![(1.0, self.to_original(&a[..OUTPUT_DIM])?)]);
        }
        let max = a[..k].iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v)) as f64;
        let exp: Vec<f64> = a[..k].iter().map(|&v| (v as f64 - max).exp()).collect();
        let total: f64 = exp.iter().sum();
        let mut out = Vec::with_capacity(k);
        for (c, e) in exp.iter().enumerate() {
            let mean = self.to_original(&a[k + c * OUTPUT_DIM..k + (c + 1) * OUTPUT_DIM])?;
            out.push((e / total, mean));
        }
        // Stable: equal weights keep the component order, as `predict` does.
        out.sort_by(|x, y| y.0.total_cmp(&x.0));
        Ok(out)
    }

    /// Predictions for `n` rows of inputs (`n × 85`, row-major) as `n × 14`, row-major. Each row
    /// gives exactly what [`Oracle::predict`] gives for it (rounded to `f32`).
    pub fn predict_batch(&self, inputs: &[f32]) -> Result<Vec<f32>, OracleError> {
        if !inputs.len().is_multiple_of(INPUT_DIM) {
            return Err(OracleError::InvalidData(format!(
                "a batch of inputs has a multiple of {INPUT_DIM} values, not {}",
                inputs.len()
            )));
        }
        let n = inputs.len() / INPUT_DIM;
        let mut out = Vec::with_capacity(n * OUTPUT_DIM);
        let mut a = vec![0.0f32; self.max_width];
        let mut b = vec![0.0f32; self.max_width];
        for (row, x) in inputs.chunks_exact(INPUT_DIM).enumerate() {
            if let Some(index) = x.iter().position(|v| !v.is_finite()) {
                return Err(OracleError::NonFiniteBatchInput {
                    row,
                    index,
                    value: x[index],
                });
            }
            for (j, (dst, &v)) in a.iter_mut().zip(x).enumerate() {
                *dst = self.normalisation.input(j, v as f64);
            }
            self.run(&mut a, &mut b);
            for v in self.to_original(self.head(&a))? {
                out.push(v as f32);
            }
        }
        Ok(out)
    }

    /// Writes the model directory `dir` (created if needed); see the crate documentation for
    /// its files. `manifest` must be a JSON object or null; `best_epoch`, `best_val_loss`,
    /// `train_rows` and `val_rows` of `report` are added to it (replacing keys of those names).
    pub fn save(
        &self,
        dir: &Path,
        report: &TrainReport,
        manifest: serde_json::Value,
    ) -> Result<(), OracleError> {
        let mut manifest = match manifest {
            serde_json::Value::Object(map) => map,
            serde_json::Value::Null => serde_json::Map::new(),
            other => {
                let kind = match other {
                    serde_json::Value::Bool(_) => "a boolean",
                    serde_json::Value::Number(_) => "a number",
                    serde_json::Value::String(_) => "a string",
                    _ => "an array",
                };
                return Err(OracleError::BadManifest(kind.into()));
            }
        };
        manifest.insert("best_epoch".into(), report.best_epoch.into());
        manifest.insert("best_val_loss".into(), json_f64(report.best_val_loss));
        manifest.insert("train_rows".into(), report.train_rows.into());
        manifest.insert("val_rows".into(), report.val_rows.into());

        fs::create_dir_all(dir).map_err(|e| OracleError::io(dir, e))?;

        let path = dir.join(WEIGHTS_FILE);
        let mut tensors = Vec::with_capacity(2 * self.layers.len());
        for (l, layer) in self.layers.iter().enumerate() {
            tensors.push(Named {
                name: format!("layers.{l}.weight"),
                dtype: Dtype::F32,
                shape: vec![layer.outputs, layer.inputs],
                bytes: st::f32_bytes(&layer.weight),
            });
            tensors.push(Named {
                name: format!("layers.{l}.bias"),
                dtype: Dtype::F32,
                shape: vec![layer.outputs],
                bytes: st::f32_bytes(&layer.bias),
            });
        }
        st::write_atomic(&path, &st::serialize(&path, &tensors)?)?;

        write_json(&dir.join(CONFIG_FILE), &self.config)?;
        write_json(&dir.join(NORMALISATION_FILE), &self.normalisation)?;
        st::write_atomic(
            &dir.join("training_curve.csv"),
            curve_csv(&report.curve).as_bytes(),
        )?;
        st::write_atomic(
            &dir.join("training_curve.svg"),
            crate::plot::training_curve_svg(&report.curve, report.best_epoch).as_bytes(),
        )?;
        write_json(
            &dir.join("manifest.json"),
            &serde_json::Value::Object(manifest),
        )
    }

    /// Loads a model directory written by [`Oracle::save`] (`model.safetensors`, `config.json`
    /// and `normalisation.json`). Every problem is an [`OracleError`] naming the file and what
    /// is wrong: a missing file, a config for another input or output size, weights whose
    /// names or shapes disagree with the config, non-finite weights, bad normalisation.
    pub fn load(dir: &Path) -> Result<Oracle, OracleError> {
        if !dir.is_dir() {
            return Err(OracleError::file(
                dir,
                "is not a model directory (no such directory)",
            ));
        }
        let config_path = dir.join(CONFIG_FILE);
        let config: ModelConfig = read_json(&config_path)?;
        check_config(&config).map_err(|m| OracleError::file(&config_path, m))?;

        let norm_path = dir.join(NORMALISATION_FILE);
        let normalisation: Normalisation = read_json(&norm_path)?;
        normalisation
            .check()
            .map_err(|m| OracleError::file(&norm_path, m))?;

        let path = dir.join(WEIGHTS_FILE);
        let bytes = st::read(&path)?;
        let file = st::parse(&path, &bytes)?;
        let widths = config.widths();
        let n_layers = widths.len() - 1;
        let mut expected = Vec::with_capacity(2 * n_layers);
        let mut weights = Vec::with_capacity(n_layers);
        for l in 0..n_layers {
            let (i, o) = (widths[l], widths[l + 1]);
            let mut pair = Vec::with_capacity(2);
            for (suffix, shape) in [("weight", vec![o, i]), ("bias", vec![o])] {
                let name = format!("layers.{l}.{suffix}");
                let view = file.tensor(&name).map_err(|_| {
                    OracleError::file(
                        &path,
                        format!(
                            "has no tensor {name}, but {CONFIG_FILE} describes {n_layers} layers \
                             (widths {widths:?})"
                        ),
                    )
                })?;
                if view.dtype() != Dtype::F32 {
                    return Err(OracleError::file(
                        &path,
                        format!("tensor {name} has dtype {:?}, expected F32", view.dtype()),
                    ));
                }
                if view.shape() != shape.as_slice() {
                    return Err(OracleError::file(
                        &path,
                        format!(
                            "tensor {name} has shape {:?}, but {CONFIG_FILE} (input_dim {}, \
                             hidden {:?}, output_dim {}) implies {shape:?}",
                            view.shape(),
                            config.input_dim,
                            config.hidden,
                            config.output_dim
                        ),
                    ));
                }
                let values = st::bytes_f32(view.data());
                if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                    return Err(OracleError::file(
                        &path,
                        format!(
                            "tensor {name} has a non-finite value ({}) at index {k}",
                            values[k]
                        ),
                    ));
                }
                pair.push(values);
                expected.push(name);
            }
            let b = pair.pop().unwrap_or_default();
            let w = pair.pop().unwrap_or_default();
            weights.push((w, b));
        }
        let mut extra: Vec<&str> = file
            .names()
            .into_iter()
            .filter(|n| !expected.iter().any(|e| e == n))
            .collect();
        if !extra.is_empty() {
            extra.sort();
            return Err(OracleError::file(
                &path,
                format!(
                    "has tensors {extra:?} that {CONFIG_FILE} does not describe ({n_layers} layers, widths {widths:?})"
                ),
            ));
        }
        Oracle::from_parts(config, normalisation, weights).map_err(|m| OracleError::file(dir, m))
    }
}

fn check_config(c: &ModelConfig) -> Result<(), String> {
    if c.format != MODEL_FORMAT {
        return Err(format!(
            "format is \"{}\", expected \"{MODEL_FORMAT}\"",
            c.format
        ));
    }
    if c.format_version > MODEL_FORMAT_VERSION {
        return Err(format!(
            "format_version {} is newer than this build reads ({MODEL_FORMAT_VERSION}); update lgrhp",
            c.format_version
        ));
    }
    if c.input_dim != INPUT_DIM {
        return Err(format!(
            "input_dim is {}, but the oracle of this build takes {INPUT_DIM} input features",
            c.input_dim
        ));
    }
    if c.output_dim != OUTPUT_DIM {
        return Err(format!(
            "output_dim is {}, but the oracle of this build gives {OUTPUT_DIM} outputs",
            c.output_dim
        ));
    }
    if let Some(k) = c.hidden.iter().position(|&h| h == 0) {
        return Err(format!("hidden[{k}] is 0; layer widths must be positive"));
    }
    if c.mixture_components > crate::train::MAX_MIXTURE_COMPONENTS {
        return Err(format!(
            "mixture_components is {}, at most {} are supported",
            c.mixture_components,
            crate::train::MAX_MIXTURE_COMPONENTS
        ));
    }
    if c.activation != "relu" {
        return Err(format!(
            "activation is \"{}\", but only \"relu\" is supported",
            c.activation
        ));
    }
    Ok(())
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, OracleError> {
    let bytes = st::read(path)?;
    serde_json::from_slice(&bytes)
        .map_err(|e| OracleError::file(path, format!("invalid JSON content: {e}")))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), OracleError> {
    let mut text = serde_json::to_string_pretty(value)
        .map_err(|e| OracleError::file(path, format!("cannot encode JSON: {e}")))?;
    text.push('\n');
    st::write_atomic(path, text.as_bytes())
}

/// JSON has no NaN or infinity: those become null.
fn json_f64(v: f64) -> serde_json::Value {
    serde_json::Number::from_f64(v)
        .map(serde_json::Value::Number)
        .unwrap_or(serde_json::Value::Null)
}

fn curve_csv(curve: &[EpochLog]) -> String {
    let nll = curve.iter().any(|e| e.val_nll.is_some());
    let mut s = String::from(if nll {
        "epoch,train_loss,val_loss,train_nll,val_nll\n"
    } else {
        "epoch,train_loss,val_loss\n"
    });
    for e in curve {
        s.push_str(&format!("{},{},{}", e.epoch, e.train_loss, e.val_loss));
        if nll {
            let f = |v: Option<f64>| v.map_or(String::new(), |v| v.to_string());
            s.push_str(&format!(",{},{}", f(e.train_nll), f(e.val_nll)));
        }
        s.push('\n');
    }
    s
}
