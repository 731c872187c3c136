//! The learned oracle of LG-RHP.
//!
//! LG-RHP replaces the far horizon of a multi-step trajectory optimisation by a learned *oracle*:
//! a multilayer perceptron that maps [`INPUT_DIM`] = 85 features of a planning cycle to
//! [`OUTPUT_DIM`] = 14 numbers that define the local objective of a 1-step trajectory
//! optimisation. This crate holds the data sets the oracle learns from ([`Dataset`]), its training
//! with [candle](https://github.com/huggingface/candle) on the CPU ([`train`]), and the trained
//! network ([`Oracle`]): saving, loading with clear errors, and fast inference.
//!
//! # The network
//!
//! Fully connected layers `85 → hidden[0] → … → hidden[k-1] → 14` with ReLU between them and a
//! linear output layer; the authors' architecture is four hidden layers of 256
//! ([`TrainConfig::default`]). Weights start Glorot-uniform (as in Keras) and biases at zero,
//! drawn from a ChaCha RNG seeded by [`TrainConfig::seed`]; training is Adam (candle's `AdamW`
//! with zero weight decay) on the mean squared error over mini-batches shuffled by the same seeded
//! RNG, with early stopping on the validation loss. The weights of the best validation epoch are
//! kept. For a given seed, data set and machine, training is bit-for-bit deterministic (see
//! [`train`] for what that rests on).
//!
//! Optionally ([`TrainConfig::mixture_components`] = K > 0) the last layer is a mixture-density
//! head: K mixing logits, K means and K log standard deviations of 14 each, trained on the
//! mixture's negative log-likelihood (σ fixed at [`TrainConfig::mixture_sigma`], 0.3 in
//! standardised units, unless learned); [`Oracle::predict`] returns the mean of the most probable
//! component, [`Oracle::predict_components`] all of them. It predicts a mode where the targets
//! have several, which the MSE averages.
//!
//! # Normalisation
//!
//! With [`TrainConfig::standardise`] (the default), every input column and every output column is
//! standardised with the mean and the (population) standard deviation of the *training* rows,
//! the standard deviation floored at `1e-6` so that constant columns stay finite:
//!
//! ```text
//! x_net = (x - input_mean) / input_std          y = y_net * output_std + output_mean
//! ```
//!
//! The network is trained on, and computes, the standardised quantities; [`Oracle::predict`]
//! applies both maps, so callers always see original units. The loss that is minimised is then
//! the MSE of the standardised outputs (every output counts alike), but the losses that are
//! *reported* ([`EpochLog`], [`TrainReport`]) are always MSEs in the original output units, so
//! that runs with and without standardisation compare. Without standardisation the maps are the
//! identity (means 0, standard deviations 1).
//!
//! # A model directory
//!
//! [`Oracle::save`] writes, and [`Oracle::load`] reads, a directory with these files:
//!
//! | file | content |
//! |---|---|
//! | `model.safetensors` | the weights, F32: `layers.{i}.weight` of shape `[out, in]` (the PyTorch / candle layout, `y = W x + b`) and `layers.{i}.bias` of shape `[out]`, for `i = 0..=hidden.len()`; layer 0 reads the 85 (standardised) inputs, the last layer writes the 14 (standardised) outputs |
//! | `config.json` | the architecture ([`ModelConfig`]): `format` (`"lgrhp-oracle"`), `format_version`, `lgrhp_version`, `input_dim`, `output_dim`, `hidden`, `activation` (`"relu"`), and the `train_config` ([`TrainConfig`]) it was trained with |
//! | `normalisation.json` | [`Normalisation`]: `standardised` (bool), `input_mean`, `input_std` (85 each), `output_mean`, `output_std` (14 each); identity values when not standardised |
//! | `training_curve.csv` | `epoch,train_loss,val_loss`, one line per epoch, losses as MSE in original output units |
//! | `training_curve.svg` | both losses against the epoch, log-scale y axis, the best epoch marked |
//! | `manifest.json` | the caller's manifest (e.g. data provenance) merged with `best_epoch`, `best_val_loss`, `train_rows`, `val_rows` |
//!
//! Only the first three are read back; the others are for people. Every file is written to a
//! temporary file and renamed into place.
//!
//! # Threads
//!
//! Training runs candle's element-wise kernels on the calling thread: unless
//! `CANDLE_NUM_THREADS` is set, [`train`] sets it to 1 before candle's first use. Candle's
//! worker pool waits by spinning, and on a machine whose other cores are busy (the usual case
//! here: an evaluation on the other core) two threads trained 6 to 8 times slower than one.
//! Matrix products follow `RAYON_NUM_THREADS` as usual. The weights do not depend on the thread
//! counts (the products split their outputs among threads, not their sums).
//!
//! # Inference
//!
//! [`Oracle::load`] extracts the weights once into plain `f32` arrays (transposed, so that a
//! layer is a sum of scaled weight rows, which the compiler vectorises); [`Oracle::predict`]
//! runs plain loops over them, with no candle tensor involved: it is fast (a few tens of µs for
//! 4×256 on one core), single-threaded and deterministic. Inputs that are not finite are refused
//! with the index of the first offending feature.

mod dataset;
mod error;
mod model;
mod plot;
mod st;
mod train;

pub use dataset::Dataset;
pub use error::OracleError;
pub use model::{
    ModelConfig, Normalisation, Oracle, MIXTURE_SIGMA_MIN, MODEL_FORMAT, MODEL_FORMAT_VERSION,
};
pub use plot::training_curve_svg;
pub use train::{
    train, validation_split, EpochLog, Split, TrainConfig, TrainReport, MAX_MIXTURE_COMPONENTS,
};

/// Number of input features of the oracle.
pub const INPUT_DIM: usize = 85;

/// Number of outputs of the oracle.
pub const OUTPUT_DIM: usize = 14;

/// Floor of the standard deviations used for standardisation.
pub const STD_FLOOR: f64 = 1e-6;

/// The version of lgrhp that built this crate (recorded in `config.json`).
pub const LGRHP_VERSION: &str = env!("CARGO_PKG_VERSION");
