//! The convex Hessian model: the problem's elements with their negative curvature clipped, plus
//! the proximal term.

use nalgebra::{DMatrix, SymmetricEigen};

use crate::Nlp;

/// Convex Hessian model as upper-triangular triplets.
pub(crate) struct HessianModel {
    blocks: Vec<DMatrix<f64>>,
    /// per variable, its weight in the proximal term ([`Nlp::proximal_weight`])
    prox_weights: Vec<f64>,
    pub rows: Vec<usize>,
    pub cols: Vec<usize>,
    pub vals: Vec<f64>,
}

impl HessianModel {
    pub fn new<P: Nlp>(p: &P) -> Self {
        let blocks = p
            .hessian_elements()
            .iter()
            .map(|e| DMatrix::zeros(e.local_dim(), e.local_dim()))
            .collect();
        HessianModel {
            blocks,
            prox_weights: (0..p.num_vars())
                .map(|j| {
                    let w = p.proximal_weight(j);
                    if w.is_finite() && w > 0.0 {
                        w
                    } else {
                        1.0
                    }
                })
                .collect(),
            rows: Vec::new(),
            cols: Vec::new(),
            vals: Vec::new(),
        }
    }

    pub fn assemble<P: Nlp>(&mut self, p: &P, x: &[f64], z: &[f64], reg: f64, n: usize) {
        for b in self.blocks.iter_mut() {
            b.fill(0.0);
        }
        p.hessian_blocks(x, z, &mut self.blocks);
        self.rows.clear();
        self.cols.clear();
        self.vals.clear();
        for (e, b) in p.hessian_elements().iter().zip(self.blocks.iter()) {
            let bc = if e.psd {
                b.clone()
            } else if let Some(sc) = &e.clip_scale {
                let sd = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(sc));
                let si = DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(
                    sc.len(),
                    sc.iter().map(|v| 1.0 / v),
                ));
                &si * clip_psd(&(&sd * b * &sd)) * &si
            } else {
                clip_psd(b)
            };
            let h = match &e.map {
                Some(m) => m.transpose() * &bc * m,
                None => bc,
            };
            let v = &e.vars;
            for i in 0..v.len() {
                for j in i..v.len() {
                    let val = h[(i, j)];
                    if val != 0.0 {
                        self.rows.push(v[i].min(v[j]));
                        self.cols.push(v[i].max(v[j]));
                        self.vals.push(val);
                    }
                }
            }
        }
        for j in 0..n {
            self.rows.push(j);
            self.cols.push(j);
            self.vals.push(reg * self.prox_weights[j]);
        }
    }
}

/// The positive part of a symmetric matrix (negative eigenvalues set to zero).
pub(crate) fn clip_psd(b: &DMatrix<f64>) -> DMatrix<f64> {
    let sym = (b + b.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym.clone());
    if eig.eigenvalues.iter().all(|&l| l >= 0.0) {
        return sym;
    }
    let mut out = DMatrix::zeros(b.nrows(), b.ncols());
    for (k, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 0.0 {
            let v = eig.eigenvectors.column(k);
            out += (v * v.transpose()) * l;
        }
    }
    out
}
