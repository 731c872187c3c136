//! The Talos model and the centroidal multi-contact trajectory optimisation of one planning
//! cycle, as a problem for the SQP.
//!
//! See `cycle.rs` for the formulation. In short, for a horizon of n steps (3 phases of 8 knots
//! each, 24n + 1 knots) with CoM c, velocity ċ, angular momentum L, rate L̇, 4 corner forces per
//! foot in contact, phase durations d and landing points p:
//!
//! ```text
//! min  Σ_k h_k (‖ΣF_k/m − g‖² + ‖L_k‖²)  +  10 ‖(c_T − goal)_{xy}‖²        (long horizon)
//!                                          or 10⁴ ‖(c,ċ,L)_T − (c,ċ,L)*, p_1 − p*‖² (LG-RHP)
//! s.t. c_{k+1} = c_k + h ċ_k,  ċ_{k+1} = ċ_k + h (ΣF/m − g),  L_{k+1} = L_k + h L̇_k,
//!      L̇_k = Σ_i (P_i − c_k) × F_i,  h = d_phase / 8,
//!      friction (pyramid or exact cone), |F| ≤ 400 N, CoM in the kinematic polytope of every
//!      foot in contact and 0.6 ≤ height ≤ 0.8, relative-foot polytopes per step, the landing
//!      foot inside its patch, phase-duration limits (or (1 ± ε) d* with a local objective).
//! ```
pub mod check;
pub mod cycle;
pub mod io;
pub mod layout;
pub mod robot;
pub mod solve;
pub mod spec;
pub mod stance;
pub mod warm;

pub use cycle::{CycleNlp, ObjectiveTerms};
pub use solve::{resume_problem, solve_problem, CycleSolution, SolveOptions};
pub use spec::{CycleSpec, FrictionModel, ProblemError};
