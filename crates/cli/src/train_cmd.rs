//! `lgrhp train`: an oracle from one or more data sets, with candle.

use std::path::PathBuf;
use std::time::Instant;

use clap::{Args, Subcommand};
use lgrhp_oracle::{train, Dataset, TrainConfig};

use crate::parse;

/// Train the oracle (MLP, 4 hidden layers x 256 ReLU, MSE, Adam) on data sets of `lgrhp dataset
/// generate`.
///
/// A validation split by terrain and early stopping on the validation loss. MODEL_DIR receives
/// model.safetensors, config.json, normalisation.json, training_curve.csv, training_curve.svg and
/// manifest.json. `lgrhp train incremental`: the incremental training of Table VI.
#[derive(Args)]
#[command(
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true,
    arg_required_else_help = true
)]
pub struct TrainArgs {
    #[command(subcommand)]
    command: Option<TrainCmd>,
    /// Data set directories (DIR/data.safetensors).
    #[arg(long, value_name = "DIR", num_args = 1.., required = true)]
    data: Vec<PathBuf>,
    /// The model directory to write.
    #[arg(long, value_name = "MODEL_DIR", required = true)]
    out: Option<PathBuf>,
    /// No progress line.
    #[arg(long)]
    quiet: bool,
    #[command(flatten, next_help_heading = "Training options")]
    train: TrainOpts,
}

#[derive(Subcommand)]
enum TrainCmd {
    Incremental(crate::incremental_cmd::IncrementalArgs),
}

/// The options of one training run (`train` and `train incremental`); the defaults are
/// [`TrainConfig::default`]'s.
#[derive(Args)]
pub struct TrainOpts {
    /// Most epochs.
    #[arg(long, value_name = "N", default_value_t = TrainConfig::default().max_epochs, value_parser = parse::integer)]
    epochs: usize,
    /// Stop after N epochs without a better validation loss.
    #[arg(long, value_name = "N", default_value_t = TrainConfig::default().patience, value_parser = parse::integer)]
    patience: usize,
    /// Adam learning rate.
    #[arg(long, value_name = "X", default_value_t = TrainConfig::default().learning_rate, value_parser = parse::number)]
    lr: f64,
    /// Batch size.
    #[arg(long, value_name = "N", default_value_t = TrainConfig::default().batch_size, value_parser = parse::integer)]
    batch: usize,
    /// Fraction of the terrains held out for validation.
    #[arg(long, value_name = "F", default_value_t = TrainConfig::default().validation_fraction, value_parser = parse::number)]
    validation: f64,
    /// Initialisation, shuffling and split; same seed, same model.
    #[arg(long, value_name = "S", default_value_t = TrainConfig::default().seed, value_parser = parse::seed)]
    seed: u64,
    /// Train on raw inputs and outputs (the authors' choice).
    #[arg(long)]
    no_standardise: bool,
    /// Hidden layer widths.
    #[arg(long, value_name = "W,...", default_value_t = Widths(TrainConfig::default().hidden), value_parser = widths)]
    hidden: Widths,
    /// A mixture-density head of K Gaussians, trained on their negative log-likelihood and
    /// predicting the mean of the most probable one (0: the plain head on the MSE). For targets
    /// with several modes, which the MSE averages: see docs/oracle.md.
    #[arg(long, value_name = "K", default_value_t = TrainConfig::default().mixture_components, value_parser = parse::integer)]
    mixture: usize,
    /// σ of every mixture component, in standardised units, or `learned`.
    #[arg(long, value_name = "S", default_value_t = Sigma(TrainConfig::default().mixture_sigma), value_parser = sigma)]
    mixture_sigma: Sigma,
}

impl TrainOpts {
    pub fn config(&self) -> TrainConfig {
        TrainConfig {
            hidden: self.hidden.0.clone(),
            learning_rate: self.lr,
            batch_size: self.batch,
            max_epochs: self.epochs,
            patience: self.patience,
            validation_fraction: self.validation,
            standardise: !self.no_standardise,
            seed: self.seed,
            mixture_components: self.mixture,
            mixture_sigma: self.mixture_sigma.0,
        }
    }
}

/// `--mixture-sigma`: a number, or `learned` (None).
#[derive(Clone, Copy)]
struct Sigma(Option<f64>);

impl std::fmt::Display for Sigma {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(s) => write!(f, "{s}"),
            None => f.write_str("learned"),
        }
    }
}

fn sigma(v: &str) -> Result<Sigma, String> {
    match v {
        "learned" => Ok(Sigma(None)),
        _ => parse::number(v).map(|s| Sigma(Some(s))),
    }
}

/// `--hidden`: comma-separated layer widths.
#[derive(Clone)]
struct Widths(Vec<usize>);

impl std::fmt::Display for Widths {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let w: Vec<String> = self.0.iter().map(usize::to_string).collect();
        f.write_str(&w.join(","))
    }
}

fn widths(v: &str) -> Result<Widths, String> {
    v.split(',')
        .map(|w| parse::integer(w.trim()))
        .collect::<Result<_, _>>()
        .map(Widths)
}

pub fn run(a: TrainArgs) -> Result<(), String> {
    if let Some(TrainCmd::Incremental(i)) = a.command {
        return crate::incremental_cmd::run(i);
    }
    let cfg = a.train.config();
    let out = a.out.ok_or("train needs --out MODEL_DIR")?;
    let (data, sources) = load_datasets(&a.data)?;
    let report = train_and_save(&data, sources, &cfg, &out, a.quiet)?;
    eprintln!(
        "train: best validation loss {:.4e} at epoch {} ({} train / {} validation rows) -> {}",
        report.best_val_loss,
        report.best_epoch,
        report.train_rows,
        report.val_rows,
        out.display()
    );
    Ok(())
}

/// The data sets of several directories (`DIR/data.safetensors`) concatenated, and a
/// description of each for the model's manifest.
pub fn load_datasets(dirs: &[PathBuf]) -> Result<(Dataset, Vec<serde_json::Value>), String> {
    let mut data = Dataset::new();
    let mut sources = Vec::new();
    for d in dirs {
        let path = d.join("data.safetensors");
        let part = Dataset::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let manifest: serde_json::Value = std::fs::read_to_string(d.join("manifest.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or(serde_json::Value::Null);
        sources.push(serde_json::json!({
            "dir": d.display().to_string(),
            "points": part.len(),
            "config_hash": manifest.get("config_hash").cloned().unwrap_or_default(),
            "source": manifest.get("source").cloned().unwrap_or_default(),
        }));
        data.extend(&part);
    }
    if data.is_empty() {
        return Err("train: the data sets hold no points".into());
    }
    Ok((data, sources))
}

/// Trains with a progress line and writes the model directory.
pub fn train_and_save(
    data: &Dataset,
    sources: Vec<serde_json::Value>,
    cfg: &TrainConfig,
    out: &std::path::Path,
    quiet: bool,
) -> Result<lgrhp_oracle::TrainReport, String> {
    let t0 = Instant::now();
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut on_epoch = |l: &lgrhp_oracle::EpochLog| {
        if quiet || (!tty && !l.epoch.is_multiple_of(25)) {
            return;
        }
        let nll = match (l.train_nll, l.val_nll) {
            (Some(t), Some(v)) => format!("  NLL {t:.2} / {v:.2}"),
            _ => String::new(),
        };
        let line = format!(
            "train: epoch {:4}/{}  train {:.3e}  validation {:.3e}{nll}  {:.0} s",
            l.epoch,
            cfg.max_epochs,
            l.train_loss,
            l.val_loss,
            t0.elapsed().as_secs_f64()
        );
        if tty {
            eprint!("\r{line}   ");
        } else {
            eprintln!("{line}");
        }
    };
    let (oracle, report) = train(data, cfg, &mut on_epoch).map_err(|e| e.to_string())?;
    if !quiet && tty {
        eprintln!();
    }
    let manifest = serde_json::json!({
        "lgrhp_version": env!("CARGO_PKG_VERSION"),
        "data": sources,
        "points": data.len(),
        "train_seconds": t0.elapsed().as_secs_f64(),
    });
    oracle
        .save(out, &report, manifest)
        .map_err(|e| e.to_string())?;
    Ok(report)
}
