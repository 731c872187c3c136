//! Times `Oracle::predict` for the authors' 4×256 network.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use lgrhp_oracle::{train, Dataset, TrainConfig, INPUT_DIM, OUTPUT_DIM};

/// A 4×256 oracle trained for one epoch on small synthetic data (its weights are then generic,
/// with about half of the ReLUs active, like a trained network's).
fn oracle() -> lgrhp_oracle::Oracle {
    let mut data = Dataset::new();
    for r in 0..512usize {
        let mut x = [0.0f64; INPUT_DIM];
        for (j, v) in x.iter_mut().enumerate() {
            *v = (((r * 31 + j * 17) % 101) as f64 / 50.0 - 1.0) * (1.0 + j as f64);
        }
        let mut y = [0.0f64; OUTPUT_DIM];
        for (k, v) in y.iter_mut().enumerate() {
            *v = x[k].sin() + 0.1 * x[k + 20];
        }
        data.push(&x, &y, (r % 8) as u64);
    }
    let cfg = TrainConfig {
        max_epochs: 1,
        ..TrainConfig::default()
    };
    assert_eq!(cfg.hidden, vec![256; 4]);
    train(&data, &cfg, &mut |_| {}).expect("train").0
}

fn bench_predict(c: &mut Criterion) {
    let oracle = oracle();
    let mut input = [0.0f64; INPUT_DIM];
    for (j, v) in input.iter_mut().enumerate() {
        *v = ((j * 13) % 7) as f64 * 0.3 - 0.9;
    }
    c.bench_function("predict 4x256", |b| {
        b.iter(|| oracle.predict(black_box(&input)).expect("predict"))
    });
}

criterion_group!(benches, bench_predict);
criterion_main!(benches);
