//! The componentwise trust region `|Δ_j| ≤ r_j`, a safeguard against steps along directions
//! the Hessian model has no curvature in (crate docs, "Safeguards").

/// Violation (in units of `tol_primal`) below which slow full steps do not count as zig-zag.
const ZIGZAG_PRIMAL: f64 = 10.0;

#[derive(Clone, Debug, Default)]
pub(crate) struct TrustRegion {
    /// The radii, when the region is on.
    pub radii: Option<Vec<f64>>,
    /// Consecutive steps inside the box that it did not bind.
    full_steps_in_box: usize,
    /// Consecutive full steps that cut the violation by less than half.
    slow_full_steps: usize,
}

/// What the trust region's update needs to know of an accepted step.
pub(crate) struct AcceptedStep<'a> {
    pub alpha: f64,
    pub dx: &'a [f64],
    pub x: &'a [f64],
    /// The largest violation at `x`.
    pub primal: f64,
    pub tol_primal: f64,
}

impl TrustRegion {
    /// Whether an accepted step's violation must be known at the trial point (the zig-zag test):
    /// a full step, no box, and a violation not yet within [`ZIGZAG_PRIMAL`] × the tolerance.
    pub fn wants_next_violation(&self, s: &AcceptedStep) -> bool {
        s.alpha >= 1.0 && self.radii.is_none() && s.primal > ZIGZAG_PRIMAL * s.tol_primal
    }

    /// Updates the region after an accepted step; `primal_next` is the largest violation at the
    /// trial point when [`TrustRegion::wants_next_violation`].
    ///
    /// Full steps that cut the violation by less than half, three times running, zig-zag across
    /// the constraints' curvature: a box of half the step stops it. Not within
    /// [`ZIGZAG_PRIMAL`] × the tolerance: there the violation is converging and what remains is
    /// the dual residual, which the box's interior-point QPs (2n more rows, no active-set
    /// steps) only slow down. A step cut below 0.1 held the linearisation over α·|Δ| only: the
    /// box is twice that. A box doubles after full steps and is dropped after three steps it
    /// did not bind.
    pub fn update(&mut self, s: &AcceptedStep, primal_next: Option<f64>) {
        self.slow_full_steps = match primal_next {
            Some(next) if next > 0.5 * s.primal => self.slow_full_steps + 1,
            _ => 0,
        };
        let floor = |j: usize| 1e-8 * (1.0 + s.x[j].abs());
        let n = s.dx.len();
        if self.slow_full_steps >= 3 {
            self.slow_full_steps = 0;
            self.radii = Some(
                (0..n)
                    .map(|j| (0.5 * s.dx[j].abs()).max(floor(j)))
                    .collect(),
            );
            self.full_steps_in_box = 0;
        } else if s.alpha < 0.1 {
            self.radii = Some(
                (0..n)
                    .map(|j| (2.0 * s.alpha * s.dx[j].abs()).max(floor(j)))
                    .collect(),
            );
            self.full_steps_in_box = 0;
        } else if let Some(r) = self.radii.as_mut() {
            let binding = (0..n).any(|j| s.dx[j].abs() >= 0.9 * r[j]);
            self.full_steps_in_box = if binding {
                0
            } else {
                self.full_steps_in_box + 1
            };
            if s.alpha >= 1.0 {
                for v in r.iter_mut() {
                    *v *= 2.0;
                }
            }
            if self.full_steps_in_box >= 3 {
                self.radii = None;
            }
        }
    }
}
