//! `lgrhp train`: an oracle from one or more data sets, with candle.

use std::path::PathBuf;
use std::time::Instant;

use lgrhp_oracle::{train, Dataset, TrainConfig};

pub const USAGE: &str = "\
lgrhp train --data DIR... --out MODEL_DIR [OPTIONS]
    Trains the oracle (MLP, 4 hidden layers x 256 ReLU, MSE, Adam) on the data sets written by
    `lgrhp dataset generate` (DIR/data.safetensors), with a validation split by terrain and early
    stopping on the validation loss. MODEL_DIR receives model.safetensors, config.json,
    normalisation.json, training_curve.csv, training_curve.svg and manifest.json.

OPTIONS:
    --epochs N            most epochs (default 400)
    --patience N          stop after N epochs without a better validation loss (default 30)
    --lr X                Adam learning rate (default 1e-3)
    --batch N             batch size (default 256)
    --validation F        fraction of the terrains held out for validation (default 0.2)
    --seed S              initialisation, shuffling and split (default 0); same seed, same model
    --no-standardise      train on raw inputs and outputs (the authors' choice)
    --hidden 256,256,...  hidden layer widths (default 256,256,256,256)
    --mixture K           a mixture-density head of K Gaussians, trained on their negative
                          log-likelihood and predicting the mean of the most probable one
                          (default 0: the plain head on the MSE). For targets with several
                          modes, which the MSE averages: see docs/oracle.md
    --mixture-sigma S     σ of every component, standardised units (default 0.3), or `learned`
    --quiet               no progress line

lgrhp train incremental --help
    Incremental training (the paper's Table VI): recoveries from LG-RHP's failures.
";

pub fn run(args: &[String]) -> Result<(), String> {
    if args.first().map(String::as_str) == Some("incremental") {
        return crate::incremental_cmd::run(&args[1..]);
    }
    if args.is_empty() || args.iter().any(|a| a == "--help" || a == "-h") {
        print!("{USAGE}");
        return Ok(());
    }
    let mut cfg = TrainConfig::default();
    let (mut data_dirs, mut out, mut quiet) = (Vec::<PathBuf>::new(), None, false);
    let mut i = 0;
    while i < args.len() {
        match args[i].as_str() {
            "--data" => {
                i += 1;
                data_dirs.push(PathBuf::from(args.get(i).ok_or("--data needs a value")?));
                // further plain arguments are more data directories
                while args.get(i + 1).is_some_and(|v| !v.starts_with("--")) {
                    i += 1;
                    data_dirs.push(PathBuf::from(&args[i]));
                }
            }
            "--out" => {
                i += 1;
                out = Some(PathBuf::from(args.get(i).ok_or("--out needs a value")?));
            }
            "--quiet" => quiet = true,
            s => {
                if !train_option(args, &mut i, &mut cfg)? {
                    return Err(format!(
                        "train: unknown option {s} (see lgrhp train --help)"
                    ));
                }
            }
        }
        i += 1;
    }
    let out = out.ok_or("train needs --out MODEL_DIR")?;
    if data_dirs.is_empty() {
        return Err(
            "train needs --data DIR (a directory written by lgrhp dataset generate)".into(),
        );
    }
    let (data, sources) = load_datasets(&data_dirs)?;
    let report = train_and_save(&data, sources, &cfg, &out, quiet)?;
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

/// Parses the training option at `args[*i]` into `cfg` (advancing `i` past its value);
/// `Ok(false)` if it is not a training option.
pub fn train_option(args: &[String], i: &mut usize, cfg: &mut TrainConfig) -> Result<bool, String> {
    let a = args[*i].as_str();
    let mut val = || {
        *i += 1;
        args.get(*i)
            .cloned()
            .ok_or_else(|| format!("{a} needs a value"))
    };
    let num = |v: String| {
        v.parse::<f64>()
            .map_err(|_| format!("{a}: `{v}` is not a number"))
    };
    let int = |v: String| {
        v.parse::<usize>()
            .map_err(|_| format!("{a}: `{v}` is not an integer"))
    };
    match a {
        "--epochs" => cfg.max_epochs = int(val()?)?,
        "--patience" => cfg.patience = int(val()?)?,
        "--lr" => cfg.learning_rate = num(val()?)?,
        "--batch" => cfg.batch_size = int(val()?)?,
        "--validation" => cfg.validation_fraction = num(val()?)?,
        "--seed" => cfg.seed = int(val()?)? as u64,
        "--no-standardise" => cfg.standardise = false,
        "--mixture" => cfg.mixture_components = int(val()?)?,
        "--mixture-sigma" => {
            let v = val()?;
            cfg.mixture_sigma = if v == "learned" { None } else { Some(num(v)?) }
        }
        "--hidden" => {
            cfg.hidden = val()?
                .split(',')
                .map(|w| {
                    w.trim()
                        .parse::<usize>()
                        .map_err(|_| format!("--hidden: `{w}` is not an integer"))
                })
                .collect::<Result<_, _>>()?
        }
        _ => return Ok(false),
    }
    Ok(true)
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
