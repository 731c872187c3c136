//! Small dense-row linear programs, `min cᵀx s.t. aᵢ·x ≤ bᵢ`, solved by the same Clarabel
//! interior-point method as the SQP's subproblems (through [`crate::qp`], still the only file that
//! touches Clarabel). For certificates and diagnostics around the planner, not for its inner loop.

use crate::qp::{Qp, QpCone, QpOutcome};
use crate::QpLinearSolver;

/// `min cᵀx  s.t.  aᵢ·x ≤ bᵢ` for every row `i`, over `x ∈ Rⁿ` (no implicit bounds).
#[derive(Clone, Debug, Default)]
pub struct Lp {
    /// Number of variables.
    pub n: usize,
    /// Cost vector (`n` entries).
    pub c: Vec<f64>,
    /// Rows `(entries (column, value), b)` meaning `Σ value·x[column] ≤ b`.
    pub rows: Vec<(Vec<(usize, f64)>, f64)>,
}

/// How an [`Lp`] ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LpStatus {
    /// Optimal to Clarabel's tolerances (`x` is a minimiser).
    Optimal,
    /// No `x` satisfies the rows (Clarabel's primal infeasibility certificate).
    Infeasible,
    /// The cost is unbounded below on the feasible set.
    Unbounded,
    /// The interior-point method stopped without an answer.
    Failed,
}

/// The answer to an [`Lp`].
#[derive(Clone, Debug)]
pub struct LpSolution {
    /// The outcome.
    pub status: LpStatus,
    /// The minimiser when `status` is [`LpStatus::Optimal`], else Clarabel's last iterate.
    pub x: Vec<f64>,
    /// `cᵀx`.
    pub objective: f64,
    /// Clarabel's status, for messages.
    pub detail: String,
}

/// Errors of [`Lp::new`] / [`Lp::push`]: a malformed program, found before it reaches Clarabel.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LpError {
    /// A column index of a row is `≥ n`.
    #[error("LP row {row}: column {column} out of range (the LP has {n} variables)")]
    Column { row: usize, column: usize, n: usize },
    /// A coefficient, right-hand side or cost is NaN or infinite.
    #[error("LP {what}: not a finite number")]
    NotFinite { what: String },
}

impl Lp {
    /// An LP over `n` variables with cost `c`.
    pub fn new(c: Vec<f64>) -> Result<Self, LpError> {
        if let Some(j) = c.iter().position(|v| !v.is_finite()) {
            return Err(LpError::NotFinite {
                what: format!("cost entry {j}"),
            });
        }
        Ok(Lp {
            n: c.len(),
            c,
            rows: Vec::new(),
        })
    }

    /// Appends the row `Σ value·x[column] ≤ b`.
    pub fn push(&mut self, entries: Vec<(usize, f64)>, b: f64) -> Result<(), LpError> {
        let row = self.rows.len();
        for &(column, v) in &entries {
            if column >= self.n {
                return Err(LpError::Column {
                    row,
                    column,
                    n: self.n,
                });
            }
            if !v.is_finite() {
                return Err(LpError::NotFinite {
                    what: format!("row {row}, column {column}"),
                });
            }
        }
        if !b.is_finite() {
            return Err(LpError::NotFinite {
                what: format!("row {row}, right-hand side"),
            });
        }
        self.rows.push((entries, b));
        Ok(())
    }

    /// Solves the LP (tolerance 1e-9, at most 200 interior-point iterations).
    pub fn solve(&self) -> LpSolution {
        let mut qp = Qp::new(self.n);
        qp.q.clone_from(&self.c);
        for (entries, b) in &self.rows {
            qp.push_row(entries.iter().copied(), *b);
        }
        qp.push_cone(QpCone::Nonneg(self.rows.len()));
        // QDLDL: these LPs are tiny and dense-rowed, a simplicial factorisation is all they need
        let sol = qp.solve(200, 1e-9, 5, QpLinearSolver::Qdldl);
        let status = match sol.outcome {
            QpOutcome::Solved => LpStatus::Optimal,
            QpOutcome::Infeasible => LpStatus::Infeasible,
            QpOutcome::Unbounded => LpStatus::Unbounded,
            QpOutcome::Failed | QpOutcome::Inexact | QpOutcome::Dependent => LpStatus::Failed,
        };
        let objective = self.c.iter().zip(&sol.x).map(|(c, x)| c * x).sum();
        LpSolution {
            status,
            x: sol.x,
            objective,
            detail: sol.status_text,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_lp_optimum_and_infeasibility() {
        // max x + 2y on the unit box with x + y <= 1.5 -> (0.5, 1), objective -2.5
        let mut lp = Lp::new(vec![-1.0, -2.0]).unwrap();
        for (e, b) in [
            (vec![(0, 1.0)], 1.0),
            (vec![(0, -1.0)], 0.0),
            (vec![(1, 1.0)], 1.0),
            (vec![(1, -1.0)], 0.0),
            (vec![(0, 1.0), (1, 1.0)], 1.5),
        ] {
            lp.push(e, b).unwrap();
        }
        let s = lp.solve();
        assert_eq!(s.status, LpStatus::Optimal, "{}", s.detail);
        assert!(
            (s.x[0] - 0.5).abs() < 1e-6 && (s.x[1] - 1.0).abs() < 1e-6,
            "{:?}",
            s.x
        );
        assert!((s.objective + 2.5).abs() < 1e-6);
        // and x >= 2 makes it infeasible
        lp.push(vec![(0, -1.0)], -2.0).unwrap();
        assert_eq!(lp.solve().status, LpStatus::Infeasible);
        // unbounded: min -x with only x >= 0
        let mut u = Lp::new(vec![-1.0]).unwrap();
        u.push(vec![(0, -1.0)], 0.0).unwrap();
        assert_eq!(u.solve().status, LpStatus::Unbounded);
    }

    #[test]
    fn malformed_rows_are_rejected() {
        let mut lp = Lp::new(vec![1.0]).unwrap();
        assert!(matches!(
            lp.push(vec![(1, 1.0)], 0.0),
            Err(LpError::Column {
                column: 1,
                n: 1,
                ..
            })
        ));
        assert!(lp.push(vec![(0, f64::NAN)], 0.0).is_err());
        assert!(lp.push(vec![(0, 1.0)], f64::INFINITY).is_err());
        assert!(Lp::new(vec![f64::NAN]).is_err());
    }
}
