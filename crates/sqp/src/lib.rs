//! A generic sparse SQP for smooth nonlinear programs over zero, nonnegative and second-order
//! cones, with QPs solved by Clarabel.
//!
//! # Problem
//!
//! ```text
//!   minimise   f(x)
//!   subject to h(x) ∈ K = K_1 × … × K_p,      K_j ∈ { {0}^d, R_+^d, SOC^d }
//!              l ≤ x ≤ u
//! ```
//!
//! `h` is split into contiguous, named row blocks ([`ConeBlock`]); a second-order cone block of
//! dimension d means `h_0 ≥ ‖(h_1, …, h_{d-1})‖`. The Lagrangian is `L = f − zᵀh − …` with
//! `z ∈ K*` (for equality rows z is free), so stationarity reads `∇f − Jᵀz − ν_l + ν_u = 0`.
//!
//! # Method
//!
//! Each iteration solves the QP
//!
//! ```text
//!   min_Δ  ½ Δᵀ B Δ + ∇fᵀ Δ     s.t.  h(x) + J(x) Δ ∈ K,   l ≤ x + Δ ≤ u
//! ```
//!
//! with Clarabel (`A = −J`, `b = h`, so that Clarabel's slack `s = b − AΔ` is the linearised
//! constraint value). `B` is a convex model of the Lagrangian Hessian built from small dense
//! *elements* that the problem supplies ([`HessianElement`]): each element's block, expressed in a
//! few local coordinates `y = M x_vars`, has its negative eigenvalues clipped, so the sum is
//! positive semidefinite by construction; a small diagonal regularisation keeps the QP strictly
//! convex. Rows the problem marks as *screenable* (with a margin) are left out of the QP while
//! their value exceeds the margin; after every QP all rows are checked at the linearised point,
//! and violated ones are added and the QP solved again, so no constraint is ever dropped.
//! Globalisation is a backtracking line search on the ℓ1 exact-penalty merit
//! `φ(x) = f(x) + ν θ(x)` (θ the ℓ1 norm of the constraint violation), with ν kept above the
//! multipliers' ∞-norm. An infeasible linearisation switches to an elastic QP in which every
//! row may be relaxed at an ℓ1 price, and so does a normal step the line search rejects at an
//! infeasible iterate (until an iterate is feasible); a stationary point of the elastic problem
//! with θ > 0 is reported as [`SqpStatus::LocallyInfeasible`]. A caller's [`Cancel`] flag ends a
//! solve as [`SqpStatus::Cancelled`] within an iteration.
//!
//! # Convergence
//!
//! The solver stops with [`SqpStatus::Converged`] when, at the current iterate and the latest QP
//! multipliers,
//! - the primal residual (largest row or bound violation, in the rows' own units) ≤ `tol_primal`;
//! - the dual residual `‖∇f − Jᵀz − ν‖_∞ / max(1, ‖∇f‖_∞)` ≤ `tol_dual`;
//! - the complementarity `max_i |z_i h_i|` over inequality rows, scaled like the dual
//!   residual, ≤ `tol_comp`.
//!
//! When the iterates are feasible but the objective has stopped improving (the best feasible
//! objective fell by less than `near_optimal_decrease · max(1, |f|)` over
//! `near_optimal_window` iterations while the dual residual did not improve tenfold, nor fast
//! enough to reach its tolerance within another window), or a
//! solve runs out of iterations or time after passing through feasible points, the solver
//! returns the best feasible iterate as [`SqpStatus::NearOptimal`]: the equivalent of KNITRO's
//! return code −100 ("primal feasible solution estimate cannot be improved"), which the
//! authors' pipeline counted as a success. The plan then satisfies every row within
//! `tol_primal`; only its optimality is approximate.
//!
//! # Safeguards against the model's missing curvature
//!
//! The Gauss–Newton model has no curvature along some directions of the walking problem (the
//! corner forces' "twist", the bilinear moment rows), so QP steps can be long where the
//! linearisation is poor. Two safeguards act: from iteration `second_order_correction_from`
//! on (default: the first), a second-order correction after a rejected full step (the QP
//! re-solved with its rows shifted by `h(x + d) − J d`); from iteration `safeguards_from` on,
//! a componentwise trust region `|Δ_j| ≤ r_j` that is
//! switched on after a step cut below 0.1 (r = 2 α |d|) or after three full steps that
//! reduced the violation by less than half (r = |d| / 2), doubles after full steps and is
//! dropped when it no longer binds.
//!
//! Outcomes are values ([`SqpStatus`]); `Err` is reserved for bad settings or a problem that
//! reports inconsistent dimensions.

mod active_set;
mod convergence;
mod hessian;
mod line_search;
pub mod lp;
mod polish;
mod qp;
mod qp_step;
mod settings;
mod solver;
mod status;
mod structure;
mod trust_region;

pub use lp::{Lp, LpError, LpSolution, LpStatus};
pub use settings::{QpLinearSolver, SqpSettings, SqpSettingsError};
pub use solver::{resume, resume_cancellable, solve, solve_cancellable, Cancel, SqpState};
pub use status::{IterationLog, KktResiduals, SqpError, SqpResult, SqpStatus, WorstRow};

use nalgebra::DMatrix;

/// The cone of one contiguous block of constraint rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cone {
    /// `h = 0`.
    Zero,
    /// `h ≥ 0`, componentwise.
    Nonnegative,
    /// `h_0 ≥ ‖h_{1..}‖`, one cone over the whole block.
    SecondOrder,
}

/// A named block of constraint rows (a constraint family at one knot, say).
#[derive(Clone, Debug)]
pub struct ConeBlock {
    /// Family name, e.g. `"friction_left"`.
    pub name: String,
    /// Where the block applies, e.g. `"k12"`; used in diagnostics as `name@tag`.
    pub tag: String,
    pub cone: Cone,
    /// First row of the block.
    pub start: usize,
    /// Number of rows (the cone dimension for a second-order cone).
    pub len: usize,
    /// For nonnegative rows: a row whose value exceeds this margin may be left out of the QP
    /// (it is still checked after every QP). `None`: always in the QP.
    pub screen_margin: Option<f64>,
}

/// One small dense contribution to the Hessian model: `Bᵉ` in local coordinates
/// `y = M x[vars]` (M is `local_dim × vars.len()`, constant; `None` means identity).
#[derive(Clone, Debug)]
pub struct HessianElement {
    pub vars: Vec<usize>,
    pub map: Option<DMatrix<f64>>,
    /// The problem guarantees that the block is positive semidefinite (e.g. Gauss–Newton):
    /// no eigenvalue clipping is needed.
    pub psd: bool,
    /// Where the curvature added by clipping should go: the block is clipped as
    /// `S⁻¹ (S B S)⁺ S⁻¹` with `S = diag(clip_scale)`. A coordinate with a small scale takes
    /// most of the added curvature (e.g. a variable usually held by an active bound).
    /// `None`: plain clipping.
    pub clip_scale: Option<Vec<f64>>,
}

impl HessianElement {
    pub fn local_dim(&self) -> usize {
        self.map.as_ref().map_or(self.vars.len(), |m| m.nrows())
    }
}

/// Values of the problem functions at one point.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    pub objective: f64,
    pub gradient: Vec<f64>,
    /// `h(x)`, one value per row.
    pub rows: Vec<f64>,
    /// Jacobian values in the order of [`Nlp::jacobian_structure`].
    pub jacobian: Vec<f64>,
}

impl Evaluation {
    pub fn new(n: usize, m: usize, nnz: usize) -> Self {
        Evaluation {
            objective: 0.0,
            gradient: vec![0.0; n],
            rows: vec![0.0; m],
            jacobian: vec![0.0; nnz],
        }
    }
}

/// A smooth nonlinear program. The SQP knows nothing else about it.
pub trait Nlp {
    fn num_vars(&self) -> usize;
    fn num_rows(&self) -> usize;
    /// Row blocks, contiguous and in row order, covering `0..num_rows()`.
    fn blocks(&self) -> &[ConeBlock];
    /// Lower and upper variable bounds (±∞ allowed).
    fn bounds(&self) -> (&[f64], &[f64]);
    /// Jacobian sparsity as (row, column) pairs; fixed for the life of the problem.
    fn jacobian_structure(&self) -> &[(usize, usize)];
    /// Hessian elements; fixed for the life of the problem.
    fn hessian_elements(&self) -> &[HessianElement];
    /// Evaluate objective, gradient, rows and (if `jacobian`) Jacobian values at x.
    fn evaluate(&self, x: &[f64], jacobian: bool, out: &mut Evaluation);
    /// Objective only (line search): default evaluates everything.
    fn objective_and_rows(&self, x: &[f64], out: &mut Evaluation) {
        self.evaluate(x, false, out)
    }
    /// The element blocks of `∇²f − Σ z_i ∇²h_i` at (x, z), each `local_dim × local_dim`
    /// (symmetric), written into `out` (one matrix per element, pre-sized).
    fn hessian_blocks(&self, x: &[f64], z: &[f64], out: &mut [DMatrix<f64>]);
    /// Optionally improve a trial point in place (a cheap problem-specific correction, such as
    /// re-integrating dynamics so that the equality rows hold exactly). The line search keeps
    /// the corrected point when its merit is lower. Returns whether anything was done.
    fn correct(&self, _x: &mut [f64]) -> bool {
        false
    }
    /// The weight of variable j in the Hessian model's proximal term (`hessian_regularisation`
    /// × weight on the diagonal; default 1). A problem with directions its objective leaves flat
    /// (here: corner forces, redistributed freely over a foot's corners) can weight them up, so
    /// that the QP's step along them is unique and small, and consecutive QPs keep their active
    /// sets; the solution it converges to is not changed by the term.
    fn proximal_weight(&self, _j: usize) -> f64 {
        1.0
    }
    /// A human name for variable j (diagnostics).
    fn variable_label(&self, j: usize) -> String {
        format!("x[{j}]")
    }
}
