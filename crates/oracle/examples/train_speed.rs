//! Measures training speed:
//! `cargo run --release -p lgrhp-oracle --example train_speed [ROWS] [EPOCHS] [OUT_DIR]`
//! trains the default 4×256 network on ROWS (default 10 000) synthetic rows for EPOCHS
//! (default 100) epochs without early stopping, prints the time per epoch and a checksum of
//! the weights, and saves the model directory to OUT_DIR if given.

use std::time::Instant;

use lgrhp_oracle::{train, Dataset, TrainConfig, INPUT_DIM, OUTPUT_DIM};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn main() {
    let mut args = std::env::args().skip(1);
    let rows: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(10_000);
    let epochs: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(100);
    let out_dir = args.next();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let mut data = Dataset::new();
    for r in 0..rows {
        let mut x = [0.0f64; INPUT_DIM];
        for v in x.iter_mut() {
            *v = rng.gen_range(-1.0..1.0);
        }
        let mut y = [0.0f64; OUTPUT_DIM];
        for (k, v) in y.iter_mut().enumerate() {
            *v = x[k] * x[k + 14] + (x[k + 28] * 3.0).sin();
        }
        data.push(&x, &y, (r / 100) as u64);
    }
    let cfg = TrainConfig {
        max_epochs: epochs,
        patience: epochs,
        ..TrainConfig::default()
    };
    let start = Instant::now();
    let mut last = Instant::now();
    let (oracle, report) = train(&data, &cfg, &mut |log| {
        if log.epoch % 10 == 0 || log.epoch == 1 {
            println!(
                "epoch {:4}  train {:.5}  val {:.5}  ({:.2} s since last report)",
                log.epoch,
                log.train_loss,
                log.val_loss,
                last.elapsed().as_secs_f64()
            );
            last = Instant::now();
        }
    })
    .expect("train");
    let total = start.elapsed().as_secs_f64();
    println!(
        "{rows} rows ({} train, {} val), {} epochs of 4x256 in {total:.1} s: {:.3} s per epoch; best epoch {} val {:.5}",
        report.train_rows,
        report.val_rows,
        report.curve.len(),
        total / report.curve.len() as f64,
        report.best_epoch,
        report.best_val_loss
    );
    // FNV-1a over the bits of every weight, to compare runs (e.g. thread counts).
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    for (w, b) in oracle.weights() {
        for v in w.iter().chain(b) {
            for byte in v.to_le_bytes() {
                hash = (hash ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    println!("weights checksum {hash:016x}");
    if let Some(dir) = out_dir {
        let manifest = serde_json::json!({"data": "train_speed synthetic", "rows": rows});
        oracle
            .save(std::path::Path::new(&dir), &report, manifest)
            .expect("save");
        println!("saved to {dir}");
    }
}
