//! Training with candle on the CPU.

use std::collections::BTreeMap;

use candle_core::{DType, Device, Tensor};
use candle_nn::{Linear, Module, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::model::{ModelConfig, Normalisation, Oracle, MIXTURE_SIGMA_MIN};
use crate::{Dataset, OracleError, INPUT_DIM, OUTPUT_DIM};

/// RNG streams derived from [`TrainConfig::seed`], one per use, so that changing one use (say
/// the architecture) leaves the others (the split) alone.
const STREAM_SPLIT: u64 = 1;
const STREAM_INIT: u64 = 2;
const STREAM_SHUFFLE: u64 = 3;

/// Rows per forward pass when evaluating the validation loss.
const EVAL_CHUNK: usize = 4096;

/// Weights (`out × in`, row-major) and biases of every layer.
type LayerWeights = Vec<(Vec<f32>, Vec<f32>)>;

/// How to train an oracle. Missing fields of a JSON object take their default.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct TrainConfig {
    /// Widths of the hidden layers; default `[256, 256, 256, 256]` (the authors').
    pub hidden: Vec<usize>,
    /// Adam's learning rate; default `1e-3`.
    pub learning_rate: f64,
    /// Rows per mini-batch; default 256. The last batch of an epoch may be smaller.
    pub batch_size: usize,
    /// Most epochs; default 400.
    pub max_epochs: usize,
    /// Stop after this many epochs without a new best validation loss; default 30.
    pub patience: usize,
    /// Share of rows for validation, drawn as whole groups (terrains); default 0.2.
    pub validation_fraction: f64,
    /// Standardise inputs and outputs (mean and std per column of the training rows, std
    /// floored at `1e-6`); default true.
    pub standardise: bool,
    /// Seed of the split, the initial weights and the batch order; default 0.
    pub seed: u64,
    /// Components of a mixture-density head; default 0 (the plain head, trained on the MSE).
    /// With K > 0 the network predicts K weighted Gaussians (diagonal, σ ≥
    /// [`crate::MIXTURE_SIGMA_MIN`] in standardised units) and is trained on their negative
    /// log-likelihood; early stopping follows the validation negative log-likelihood, and
    /// the prediction is the mean of the most probable component (see [`crate::ModelConfig`]).
    pub mixture_components: usize,
    /// The standard deviation (standardised units) of every mixture component: fixed, default
    /// 0.3; `None` learns one per component and output (floored at
    /// [`crate::MIXTURE_SIGMA_MIN`]). A learned σ lets a component grow into a broad
    /// catch-all between the modes, whose mean is then as averaged as the MSE head's (a test
    /// shows it on synthetic bimodal data); a fixed one makes every component fit a mode.
    pub mixture_sigma: Option<f64>,
}

/// Most components of a mixture head.
pub const MAX_MIXTURE_COMPONENTS: usize = 16;

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            hidden: vec![256, 256, 256, 256],
            learning_rate: 1e-3,
            batch_size: 256,
            max_epochs: 400,
            patience: 30,
            validation_fraction: 0.2,
            standardise: true,
            seed: 0,
            mixture_components: 0,
            mixture_sigma: Some(0.3),
        }
    }
}

impl TrainConfig {
    /// Checks that every field is usable.
    pub fn validate(&self) -> Result<(), OracleError> {
        let bad = |m: String| Err(OracleError::InvalidConfig(m));
        if let Some(k) = self.hidden.iter().position(|&h| h == 0) {
            return bad(format!("hidden[{k}] is 0; layer widths must be positive"));
        }
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad(format!(
                "learning_rate is {}, expected a positive number",
                self.learning_rate
            ));
        }
        if self.batch_size == 0 {
            return bad("batch_size is 0".into());
        }
        if self.mixture_components > MAX_MIXTURE_COMPONENTS {
            return bad(format!(
                "mixture_components is {}, at most {MAX_MIXTURE_COMPONENTS} are supported",
                self.mixture_components
            ));
        }
        if let Some(s) = self.mixture_sigma {
            if !(s.is_finite() && s > 0.0) {
                return bad(format!("mixture_sigma is {s}, expected a positive number"));
            }
        }
        if self.max_epochs == 0 {
            return bad("max_epochs is 0".into());
        }
        if !(self.validation_fraction > 0.0 && self.validation_fraction < 1.0) {
            return bad(format!(
                "validation_fraction is {}, expected a number strictly between 0 and 1",
                self.validation_fraction
            ));
        }
        Ok(())
    }
}

/// The losses after one epoch, as MSE in the original (unstandardised) output units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochLog {
    /// 1 for the first epoch.
    pub epoch: usize,
    /// Mean over the epoch's mini-batches (weighted by their rows) of the batch MSE, each taken
    /// before that batch's update (as Keras reports it).
    pub train_loss: f64,
    /// MSE over the validation rows after the epoch.
    pub val_loss: f64,
    /// With a mixture head: the mean negative log-likelihood of the training batches
    /// (standardised units, per row, taken like `train_loss`); the training objective.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_nll: Option<f64>,
    /// With a mixture head: the mean negative log-likelihood of the validation rows
    /// (standardised units, per row); early stopping follows it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_nll: Option<f64>,
}

/// What training did.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    /// One entry per epoch run.
    pub curve: Vec<EpochLog>,
    /// The epoch (1-based) whose weights were kept: the lowest validation loss.
    pub best_epoch: usize,
    /// Its validation loss.
    pub best_val_loss: f64,
    pub train_rows: usize,
    pub val_rows: usize,
    /// The groups (terrain seeds) of the validation rows, ascending.
    pub val_groups: Vec<u64>,
}

/// A split of a data set's rows into training and validation by group.
#[derive(Clone, Debug, PartialEq)]
pub struct Split {
    /// Training row indices, ascending.
    pub train: Vec<usize>,
    /// Validation row indices, ascending.
    pub val: Vec<usize>,
    /// The groups of the validation rows, ascending.
    pub val_groups: Vec<u64>,
}

/// Splits rows by group: the distinct groups are shuffled by a ChaCha RNG seeded by `seed`, and
/// whole groups go to validation, in that order, whenever one brings the number of validation
/// rows closer to `fraction × rows`; at least one group goes to each side. Needs two distinct
/// groups.
pub fn validation_split(groups: &[u64], fraction: f64, seed: u64) -> Result<Split, OracleError> {
    if !(fraction > 0.0 && fraction < 1.0) {
        return Err(OracleError::InvalidConfig(format!(
            "validation_fraction is {fraction}, expected a number strictly between 0 and 1"
        )));
    }
    let mut counts: BTreeMap<u64, usize> = BTreeMap::new();
    for &g in groups {
        *counts.entry(g).or_default() += 1;
    }
    if counts.len() < 2 {
        return Err(OracleError::InvalidData(format!(
            "the validation split is by group (terrain) and needs at least 2 distinct groups; \
             the data has {} ({} rows)",
            counts.len(),
            groups.len()
        )));
    }
    let mut order: Vec<(u64, usize)> = counts.into_iter().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(STREAM_SPLIT);
    order.shuffle(&mut rng);
    let target = fraction * groups.len() as f64;
    let mut val_groups = Vec::new();
    let mut val_rows = 0usize;
    // Greedy in the shuffled order: a group goes to validation if that brings the validation
    // row count closer to the target (the first always goes; the last never, so that training
    // keeps at least one group).
    for &(g, c) in &order[..order.len() - 1] {
        let closer = ((val_rows + c) as f64 - target).abs() < (val_rows as f64 - target).abs();
        if val_groups.is_empty() || closer {
            val_groups.push(g);
            val_rows += c;
        }
    }
    val_groups.sort_unstable();
    let mut split = Split {
        train: Vec::with_capacity(groups.len() - val_rows),
        val: Vec::with_capacity(val_rows),
        val_groups,
    };
    for (i, g) in groups.iter().enumerate() {
        if split.val_groups.binary_search(g).is_ok() {
            split.val.push(i);
        } else {
            split.train.push(i);
        }
    }
    Ok(split)
}

/// Network inputs and targets of some rows, standardised, row-major.
struct Prepared {
    x: Vec<f32>,
    y: Vec<f32>,
}

fn prepare(data: &Dataset, rows: &[usize], norm: &Normalisation) -> Prepared {
    let mut x = Vec::with_capacity(rows.len() * INPUT_DIM);
    let mut y = Vec::with_capacity(rows.len() * OUTPUT_DIM);
    for &r in rows {
        for (j, &v) in data.input(r).iter().enumerate() {
            x.push(norm.input(j, v as f64));
        }
        for (j, &v) in data.output(r).iter().enumerate() {
            y.push(norm.output_to_net(j, v as f64));
        }
    }
    Prepared { x, y }
}

fn forward(layers: &[Linear], x: &Tensor) -> candle_core::Result<Tensor> {
    let mut h = x.clone();
    for (l, layer) in layers.iter().enumerate() {
        h = layer.forward(&h)?;
        if l + 1 < layers.len() {
            h = h.relu()?;
        }
    }
    Ok(h)
}

/// Glorot-uniform (Keras' default) weights, `out × in` row-major.
fn glorot(rng: &mut ChaCha8Rng, inputs: usize, outputs: usize) -> Vec<f32> {
    let limit = (6.0 / (inputs + outputs) as f64).sqrt() as f32;
    (0..inputs * outputs)
        .map(|_| rng.gen_range(-limit..limit))
        .collect()
}

fn extract(layers: &[Linear]) -> candle_core::Result<LayerWeights> {
    layers
        .iter()
        .map(|l| {
            let w = l.weight().flatten_all()?.to_vec1::<f32>()?;
            let b = match l.bias() {
                Some(b) => b.to_vec1::<f32>()?,
                None => vec![0.0; l.weight().dims()[0]],
            };
            Ok((w, b))
        })
        .collect()
}

/// `ln √(2π)`, the per-dimension constant of a Gaussian's log density.
const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;

/// The mean negative log-likelihood of standardised targets `y` (m × 14) under the mixture
/// that the raw last layer `net` (m × (K + 2·K·14)) describes: logits, means, log σ (clamped
/// below at `ln MIXTURE_SIGMA_MIN`).
fn mixture_nll(
    net: &Tensor,
    y: &Tensor,
    k: usize,
    sigma: Option<f64>,
) -> candle_core::Result<Tensor> {
    let (lo, hi) = match sigma {
        Some(s) => (s.ln(), s.ln()),
        None => (MIXTURE_SIGMA_MIN.ln(), 10.0),
    };
    let m = net.dims()[0];
    let log_pi = candle_nn::ops::log_softmax(&net.narrow(1, 0, k)?, 1)?;
    let mu = net
        .narrow(1, k, k * OUTPUT_DIM)?
        .reshape((m, k, OUTPUT_DIM))?;
    let log_sigma = net
        .narrow(1, k + k * OUTPUT_DIM, k * OUTPUT_DIM)?
        .reshape((m, k, OUTPUT_DIM))?
        .clamp(lo as f32, hi as f32)?;
    let z = mu
        .broadcast_sub(&y.reshape((m, 1, OUTPUT_DIM))?)?
        .mul(&log_sigma.neg()?.exp()?)?;
    // log N(y | μ_k, σ_k) summed over the 14 dimensions: (m, k).
    let log_n = ((z.sqr()? * 0.5)? + log_sigma)?
        .sum(2)?
        .affine(-1.0, -(OUTPUT_DIM as f64) * LN_SQRT_2PI)?;
    (log_pi + log_n)?.log_sum_exp(1)?.neg()?.mean_all()
}

/// The standardised prediction of one row of the raw last layer: the plain head's 14 outputs,
/// or the mean of the component with the largest logit (the first on a tie).
pub(crate) fn head_prediction(net: &[f32], k: usize) -> &[f32] {
    if k == 0 {
        return &net[..OUTPUT_DIM];
    }
    let mut best = 0;
    for c in 1..k {
        if net[c] > net[best] {
            best = c;
        }
    }
    &net[k + best * OUTPUT_DIM..k + (best + 1) * OUTPUT_DIM]
}

/// The sum over rows of the squared error in original units of the prediction (the mode, for a
/// mixture head), with `net` the raw last layer of `raw.len() / 14` rows, row-major.
fn squared_error_sum(net: &[f32], raw: &[f32], k: usize, norm: &Normalisation) -> f64 {
    let width = if k == 0 {
        OUTPUT_DIM
    } else {
        k + 2 * k * OUTPUT_DIM
    };
    let mut sum = 0.0f64;
    for (row, y) in net.chunks_exact(width).zip(raw.chunks_exact(OUTPUT_DIM)) {
        for (j, (&p, &y)) in head_prediction(row, k).iter().zip(y).enumerate() {
            let d = norm.output(j, p) - y as f64;
            sum += d * d;
        }
    }
    sum
}

/// The validation losses: the MSE in original units of the network's prediction over prepared
/// rows (with `raw` the original targets), and with a mixture head the mean negative
/// log-likelihood of the standardised targets.
fn evaluate(
    layers: &[Linear],
    prepared: &Prepared,
    raw: &[f32],
    norm: &Normalisation,
    k: usize,
    sigma: Option<f64>,
    device: &Device,
) -> candle_core::Result<(f64, Option<f64>)> {
    let n = prepared.x.len() / INPUT_DIM;
    let mut sum = 0.0f64;
    let mut nll = 0.0f64;
    let mut start = 0;
    while start < n {
        let m = EVAL_CHUNK.min(n - start);
        let x = Tensor::from_slice(
            &prepared.x[start * INPUT_DIM..(start + m) * INPUT_DIM],
            (m, INPUT_DIM),
            device,
        )?;
        let net = forward(layers, &x)?;
        if k > 0 {
            let y = Tensor::from_slice(
                &prepared.y[start * OUTPUT_DIM..(start + m) * OUTPUT_DIM],
                (m, OUTPUT_DIM),
                device,
            )?;
            nll += mixture_nll(&net, &y, k, sigma)?.to_scalar::<f32>()? as f64 * m as f64;
        }
        let net = net.flatten_all()?.to_vec1::<f32>()?;
        sum += squared_error_sum(
            &net,
            &raw[start * OUTPUT_DIM..(start + m) * OUTPUT_DIM],
            k,
            norm,
        );
        start += m;
    }
    let mse = sum / (n * OUTPUT_DIM).max(1) as f64;
    Ok((mse, (k > 0).then(|| nll / n.max(1) as f64)))
}

/// Makes candle's element-wise CPU kernels run on the calling thread, unless the caller chose
/// otherwise by setting `CANDLE_NUM_THREADS`.
///
/// Candle runs element-wise operations on tensors of 64Ki elements or more (a 256×256 weight,
/// a batch of 256 activations of width 256) on a pool of worker threads, and waits for them by
/// spinning. When the other cores are busy (an evaluation running beside the training), the
/// waiting thread spins away its time slices: training was measured 6 to 8 times slower with
/// two threads than with one on a 2-core machine with both cores loaded. The pool's size is read
/// from `CANDLE_NUM_THREADS` once, when candle first uses it, so this sets that variable (to 1)
/// if it is unset — a process-wide change, made before candle's first use. Matrix products
/// still follow `RAYON_NUM_THREADS` (rayon's threads sleep rather than spin).
fn single_threaded_elementwise_kernels() {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        std::env::set_var("CANDLE_NUM_THREADS", "1");
    }
}

/// Trains an oracle on `data` and keeps the weights of the epoch with the lowest validation
/// loss; `on_epoch` is called after every epoch (for a progress bar).
///
/// The rows are split by group with [`validation_split`]; the normalisation is fitted on the
/// training rows. Each epoch shuffles the training rows, runs Adam over mini-batches of
/// [`TrainConfig::batch_size`] rows (the loss is the MSE of the network's outputs, i.e. of the
/// standardised outputs when standardising), then evaluates the validation MSE in original
/// units. Training stops after [`TrainConfig::max_epochs`] or after
/// [`TrainConfig::patience`] epochs without a new best.
///
/// Threads: unless `CANDLE_NUM_THREADS` is set, this sets it to 1 (see the note on busy
/// machines in the crate documentation); candle's matrix products follow `RAYON_NUM_THREADS`.
///
/// Determinism: the split, the initial weights and the batch order come from ChaCha RNGs seeded
/// by [`TrainConfig::seed`] (candle's own RNG is not used: the weights candle initialises are
/// overwritten before training). Candle's CPU matrix products (the `gemm` crate) may use several
/// threads, but they split the output among threads, not the sums, and candle's element-wise
/// parallel kernels are per element, so the arithmetic, and hence the result, does not depend on
/// the scheduling: two runs with the same seed and data on the same machine give bit-identical
/// weights (a test checks it). Results may differ across CPUs (SIMD kernels differ), and in
/// principle with `RAYON_NUM_THREADS`, which changes how `gemm` blocks the products.
pub fn train(
    data: &Dataset,
    cfg: &TrainConfig,
    on_epoch: &mut dyn FnMut(&EpochLog),
) -> Result<(Oracle, TrainReport), OracleError> {
    cfg.validate()?;
    data.validate()?;
    single_threaded_elementwise_kernels();
    let split = validation_split(&data.groups, cfg.validation_fraction, cfg.seed)?;
    let norm = if cfg.standardise {
        Normalisation::fit(&data.inputs, &data.outputs, &split.train)
    } else {
        Normalisation::identity()
    };
    let train_set = prepare(data, &split.train, &norm);
    let val_set = prepare(data, &split.val, &norm);
    let val_raw = data.subset(&split.val).outputs;
    let n_train = split.train.len();

    let device = Device::Cpu;
    let config = ModelConfig::new(cfg);
    let widths = config.widths();

    let (layers, mut opt) = build_model(&widths, cfg, &device)?;

    // Per-output weights that turn a standardised squared error into original units.
    let std2: Vec<f32> = norm.output_std.iter().map(|s| (s * s) as f32).collect();
    let std2 = Tensor::from_vec(std2, (1, OUTPUT_DIM), &device)?;

    let mut shuffle_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    shuffle_rng.set_stream(STREAM_SHUFFLE);
    let mut order: Vec<usize> = (0..n_train).collect();
    let mut xb = Vec::with_capacity(cfg.batch_size * INPUT_DIM);
    let mut yb = Vec::with_capacity(cfg.batch_size * OUTPUT_DIM);

    let mut curve = Vec::new();
    let k = cfg.mixture_components;
    // The training rows' original targets (for the reported MSE of a mixture head's mode).
    let train_raw = data.subset(&split.train).outputs;
    // (epoch, validation MSE, weights, stopping criterion)
    let mut best: Option<(usize, f64, LayerWeights, f64)> = None;
    for epoch in 1..=cfg.max_epochs {
        order.shuffle(&mut shuffle_rng);
        let (sum, nll_sum) = train_epoch(
            &order,
            &mut Batch {
                layers: &layers,
                opt: &mut opt,
                set: &train_set,
                raw: &train_raw,
                norm: &norm,
                std2: &std2,
                device: &device,
                xb: &mut xb,
                yb: &mut yb,
            },
            cfg,
        )?;
        let train_loss = sum / n_train as f64;
        let train_nll = (k > 0).then(|| nll_sum / n_train as f64);
        if !train_loss.is_finite() {
            return Err(OracleError::Diverged {
                epoch,
                which: "training",
            });
        }
        let (val_loss, val_nll) = evaluate(
            &layers,
            &val_set,
            &val_raw,
            &norm,
            k,
            cfg.mixture_sigma,
            &device,
        )?;
        if !val_loss.is_finite() || val_nll.is_some_and(|v| !v.is_finite()) {
            return Err(OracleError::Diverged {
                epoch,
                which: "validation",
            });
        }
        let log = EpochLog {
            epoch,
            train_loss,
            val_loss,
            train_nll,
            val_nll,
        };
        on_epoch(&log);
        curve.push(log);
        // Early stopping follows the training objective: the MSE, or the mixture's likelihood.
        let criterion = val_nll.unwrap_or(val_loss);
        let improved = match &best {
            None => true,
            Some(b) => criterion < b.3,
        };
        if improved {
            best = Some((epoch, val_loss, extract(&layers)?, criterion));
        }
        let best_epoch = best.as_ref().map_or(epoch, |b| b.0);
        let wait = epoch - best_epoch;
        if wait > 0 && wait >= cfg.patience {
            break;
        }
    }
    let (best_epoch, best_val_loss, weights, _) = best
        .ok_or_else(|| OracleError::InvalidConfig("no epoch was run (max_epochs is 0)".into()))?;
    let oracle = Oracle::from_parts(config, norm, weights).map_err(OracleError::InvalidData)?;
    let report = TrainReport {
        curve,
        best_epoch,
        best_val_loss,
        train_rows: n_train,
        val_rows: split.val.len(),
        val_groups: split.val_groups,
    };
    Ok((oracle, report))
}

/// The layers (our own seeded Glorot weights, zero biases) and their Adam optimiser.
fn build_model(
    widths: &[usize],
    cfg: &TrainConfig,
    device: &Device,
) -> Result<(Vec<Linear>, candle_nn::AdamW), OracleError> {
    // The layers, through a VarMap, then our own seeded Glorot weights and zero biases.
    let mut varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, device);
    let mut layers = Vec::with_capacity(widths.len() - 1);
    let mut init_rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    init_rng.set_stream(STREAM_INIT);
    for l in 0..widths.len() - 1 {
        let (i, o) = (widths[l], widths[l + 1]);
        let name = format!("layers.{l}");
        layers.push(candle_nn::linear(i, o, vb.pp(&name))?);
        let w = Tensor::from_vec(glorot(&mut init_rng, i, o), (o, i), device)?;
        varmap.set_one(format!("{name}.weight"), &w)?;
        varmap.set_one(
            format!("{name}.bias"),
            Tensor::zeros(o, DType::F32, device)?,
        )?;
    }
    // Adam is AdamW without weight decay; Keras' epsilon.
    let params = ParamsAdamW {
        lr: cfg.learning_rate,
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-7,
        weight_decay: 0.0,
    };
    // The VarMap's order is a HashMap's; sort by name so that nothing depends on it.
    let mut named: Vec<(String, candle_core::Var)> = varmap
        .data()
        .lock()
        .map_err(|_| OracleError::InvalidData("candle VarMap lock poisoned".into()))?
        .iter()
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let opt = candle_nn::AdamW::new(named.into_iter().map(|(_, v)| v).collect(), params)?;
    Ok((layers, opt))
}

/// What one epoch's batches read and update.
struct Batch<'a> {
    layers: &'a [Linear],
    opt: &'a mut candle_nn::AdamW,
    set: &'a Prepared,
    /// the training rows' original targets (a mixture head reports the MSE of its mode)
    raw: &'a [f32],
    norm: &'a Normalisation,
    /// per-output weights that turn a standardised squared error into original units
    std2: &'a Tensor,
    device: &'a Device,
    xb: &'a mut Vec<f32>,
    yb: &'a mut Vec<f32>,
}

/// One pass over the training rows in `order`, a step per batch; the sums over rows of the
/// reported squared error and of the mixture's negative log-likelihood.
fn train_epoch(
    order: &[usize],
    b: &mut Batch<'_>,
    cfg: &TrainConfig,
) -> Result<(f64, f64), OracleError> {
    let k = cfg.mixture_components;
    let (train_set, train_raw, norm, std2, device) = (b.set, b.raw, b.norm, b.std2, b.device);
    let (xb, yb) = (&mut *b.xb, &mut *b.yb);
    let layers = b.layers;
    let opt = &mut *b.opt;
    let mut sum = 0.0f64;
    let mut nll_sum = 0.0f64;
    for batch in order.chunks(cfg.batch_size) {
        xb.clear();
        yb.clear();
        for &r in batch {
            xb.extend_from_slice(&train_set.x[r * INPUT_DIM..(r + 1) * INPUT_DIM]);
            yb.extend_from_slice(&train_set.y[r * OUTPUT_DIM..(r + 1) * OUTPUT_DIM]);
        }
        let m = batch.len();
        let x = Tensor::from_slice(xb, (m, INPUT_DIM), device)?;
        let y = Tensor::from_slice(yb, (m, OUTPUT_DIM), device)?;
        let pred = forward(layers, &x)?;
        if k == 0 {
            let sq = (pred - y)?.sqr()?;
            let loss = sq.mean_all()?;
            opt.backward_step(&loss)?;
            let reported = if cfg.standardise {
                sq.broadcast_mul(std2)?.mean_all()?
            } else {
                loss
            };
            sum += reported.to_scalar::<f32>()? as f64 * m as f64;
        } else {
            let loss = mixture_nll(&pred, &y, k, cfg.mixture_sigma)?;
            opt.backward_step(&loss)?;
            nll_sum += loss.to_scalar::<f32>()? as f64 * m as f64;
            let raw: Vec<f32> = batch
                .iter()
                .flat_map(|&r| {
                    train_raw[r * OUTPUT_DIM..(r + 1) * OUTPUT_DIM]
                        .iter()
                        .copied()
                })
                .collect();
            let net = pred.flatten_all()?.to_vec1::<f32>()?;
            sum += squared_error_sum(&net, &raw, k, norm) / OUTPUT_DIM as f64;
        }
    }
    Ok((sum, nll_sum))
}
