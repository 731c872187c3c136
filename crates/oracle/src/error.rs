//! The error type of the crate.

use std::path::PathBuf;

/// Everything that can go wrong in this crate. No function of the crate panics on bad input.
#[derive(Debug, thiserror::Error)]
pub enum OracleError {
    /// A file could not be read, written or renamed.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A file is missing or its content is wrong (the message says what).
    #[error("{}: {message}", path.display())]
    File { path: PathBuf, message: String },
    /// An input of [`crate::Oracle::predict`] is NaN or infinite.
    #[error("input {index} is not finite ({value})")]
    NonFiniteInput { index: usize, value: f64 },
    /// An input of [`crate::Oracle::predict_batch`] is NaN or infinite.
    #[error("row {row}: input {index} is not finite ({value})")]
    NonFiniteBatchInput {
        row: usize,
        index: usize,
        value: f32,
    },
    /// The network produced a value that is not finite (inputs far out of the training range).
    #[error("output {index} of the prediction is not finite ({value}); the inputs are probably far outside the training range")]
    NonFiniteOutput { index: usize, value: f64 },
    /// A data set (or a batch of inputs) is inconsistent.
    #[error("invalid data: {0}")]
    InvalidData(String),
    /// A training configuration is unusable.
    #[error("invalid training configuration: {0}")]
    InvalidConfig(String),
    /// The loss became NaN or infinite (learning rate too large?).
    #[error("training diverged at epoch {epoch}: the {which} loss is not finite (try a smaller learning rate)")]
    Diverged { epoch: usize, which: &'static str },
    /// The manifest given to [`crate::Oracle::save`] is not a JSON object.
    #[error("the manifest must be a JSON object (or null), not {0}")]
    BadManifest(String),
    /// An error of candle during training.
    #[error("candle: {0}")]
    Candle(#[from] candle_core::Error),
}

impl OracleError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        OracleError::Io {
            path: path.into(),
            source,
        }
    }

    pub(crate) fn file(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        OracleError::File {
            path: path.into(),
            message: message.into(),
        }
    }
}
