//! Synthetic data for the tests: a smooth known function of the inputs.
#![allow(dead_code)]

use lgrhp_oracle::{Dataset, INPUT_DIM, OUTPUT_DIM};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The fixed function: inputs `x_j = offset_j + scale_j u_j` with `u ~ U(-1, 1)^85`, outputs
/// `y_k = gain_k (Σ_j A_kj u_j + sin(Σ_j B_kj u_j)) + c_k` with A, B fixed random maps.
pub struct Function {
    offset: Vec<f64>,
    scale: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    gain: Vec<f64>,
    c: Vec<f64>,
}

impl Function {
    pub fn new() -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(12345);
        let offset = (0..INPUT_DIM).map(|_| rng.gen_range(-5.0..5.0)).collect();
        // Column scales from 0.01 to 100, so that standardisation matters.
        let scale = (0..INPUT_DIM)
            .map(|j| 10f64.powf(-2.0 + 4.0 * j as f64 / (INPUT_DIM - 1) as f64))
            .collect();
        let norm = 1.0 / (INPUT_DIM as f64 / 3.0).sqrt();
        let a = (0..INPUT_DIM * OUTPUT_DIM)
            .map(|_| rng.gen_range(-1.0..1.0) * norm)
            .collect();
        let b = (0..INPUT_DIM * OUTPUT_DIM)
            .map(|_| rng.gen_range(-1.0..1.0) * norm)
            .collect();
        let gain = (0..OUTPUT_DIM).map(|k| 0.5 + k as f64).collect();
        let c = (0..OUTPUT_DIM).map(|k| k as f64 - 7.0).collect();
        Function {
            offset,
            scale,
            a,
            b,
            gain,
            c,
        }
    }

    /// One row from the unit-cube point `u`.
    pub fn row(&self, u: &[f64; INPUT_DIM]) -> ([f64; INPUT_DIM], [f64; OUTPUT_DIM]) {
        let mut x = [0.0; INPUT_DIM];
        for j in 0..INPUT_DIM {
            x[j] = self.offset[j] + self.scale[j] * u[j];
        }
        let mut y = [0.0; OUTPUT_DIM];
        for k in 0..OUTPUT_DIM {
            let (mut lin, mut arg) = (0.0, 0.0);
            for j in 0..INPUT_DIM {
                lin += self.a[k * INPUT_DIM + j] * u[j];
                arg += self.b[k * INPUT_DIM + j] * u[j];
            }
            y[k] = self.gain[k] * (lin + arg.sin()) + self.c[k];
        }
        (x, y)
    }

    /// `groups × rows_per_group` rows; group ids are `1000 + g`.
    pub fn dataset(&self, groups: usize, rows_per_group: usize, seed: u64) -> Dataset {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut data = Dataset::new();
        for g in 0..groups {
            for _ in 0..rows_per_group {
                let mut u = [0.0; INPUT_DIM];
                for v in u.iter_mut() {
                    *v = rng.gen_range(-1.0..1.0);
                }
                let (x, y) = self.row(&u);
                data.push(&x, &y, 1000 + g as u64);
            }
        }
        data
    }
}

/// Mean over outputs of the variance of each output column of `rows` of `data`.
pub fn mean_output_variance(data: &Dataset, rows: &[usize]) -> f64 {
    let n = rows.len() as f64;
    let mut total = 0.0;
    for k in 0..OUTPUT_DIM {
        let mean = rows.iter().map(|&r| data.output(r)[k] as f64).sum::<f64>() / n;
        let var = rows
            .iter()
            .map(|&r| (data.output(r)[k] as f64 - mean).powi(2))
            .sum::<f64>()
            / n;
        total += var;
    }
    total / OUTPUT_DIM as f64
}

/// MSE in original units of the oracle's batch predictions over `rows` of `data`.
pub fn oracle_mse(oracle: &lgrhp_oracle::Oracle, data: &Dataset, rows: &[usize]) -> f64 {
    let sub = data.subset(rows);
    let pred = oracle.predict_batch(&sub.inputs).expect("predict_batch");
    pred.iter()
        .zip(&sub.outputs)
        .map(|(&p, &y)| (p as f64 - y as f64).powi(2))
        .sum::<f64>()
        / pred.len() as f64
}

/// A fresh, empty directory under the target's temporary directory.
pub fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("oracle-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create temp dir");
    dir
}
