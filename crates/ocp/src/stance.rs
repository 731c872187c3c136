//! Double-support stances: can the robot stand with one foot on each of two patches at all?
//!
//! Every step of the TO ends and starts with a double-support phase (at least 0.05 s each, formulation
//! 1.1), during which the CoM must lie in **both** feet's kinematic polytopes with its height above
//! both feet in `[0.6, 0.8]` m (1.6.5–1.6.6), the two feet must reach each other in both directions
//! (1.6.7) and each foot rectangle must lie inside its patch (1.6.8). These are linear in the two
//! on-surface foot coordinates and the CoM once the patches are fixed, so whether any such stance
//! exists is a small linear program, independent of the dynamics, the timings and the start state.
//!
//! [`double_support`] solves it for the largest **margin** `s`: every kinematic row (CoM polytopes,
//! heights, relative-foot polytopes; all rows have unit normals, so `s` is in metres) holds with
//! `s` to spare, the feet staying inside their patches exactly. A negative optimal margin is a
//! certificate that **no** plan of the formulation contains that double support, so no planner, with
//! any horizon or any oracle, can step from one patch onto the other. [`terrain_stances`] checks the
//! double support of every step of a terrain.

use lgrhp_sqp::{Lp, LpStatus};
use lgrhp_terrain::suite::generate_file_with_draw;
use lgrhp_terrain::{GeneratorKind, Patch, Terrain};
use nalgebra::Vector3;

use crate::robot::{Foot, KinematicModel, COM_HEIGHT_MAX, COM_HEIGHT_MIN};

/// The largest margin [`double_support`] looks for (m): wider margins are reported as this value.
pub const MARGIN_CAP: f64 = 1.0;

/// The best double-support stance on two patches.
#[derive(Clone, Debug, PartialEq)]
pub struct Stance {
    /// The largest margin (m) by which every kinematic row can hold; negative: no stance exists.
    pub margin: f64,
    /// The left foot's contact point of that stance.
    pub left: Vector3<f64>,
    /// The right foot's contact point.
    pub right: Vector3<f64>,
    /// The centre of mass.
    pub com: Vector3<f64>,
}

/// Why [`double_support`] has no answer.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum StanceError {
    /// A patch cannot hold the 0.22 × 0.12 m foot rectangle at all.
    #[error("the {0} foot's rectangle does not fit inside its patch")]
    FootDoesNotFit(Foot),
    /// The LP solver gave no answer (should not happen; the message is Clarabel's status).
    #[error("the stance LP did not solve: {0}")]
    Solver(String),
}

// variables: a_L (2), a_R (2), c (3), s
const AL: usize = 0;
const AR: usize = 2;
const C: usize = 4;
const S: usize = 7;

/// The largest-margin double support with the left foot on `left` and the right foot on `right`
/// (module docs).
pub fn double_support(
    model: &KinematicModel,
    left: &Patch,
    right: &Patch,
) -> Result<Stance, StanceError> {
    let mut cost = vec![0.0; 8];
    cost[S] = -1.0;
    let mut lp = Lp::new(cost).map_err(|e| StanceError::Solver(e.to_string()))?;
    let mut push = |entries: Vec<(usize, f64)>, b: f64| {
        lp.push(entries, b)
            .map_err(|e| StanceError::Solver(e.to_string()))
    };
    let feet = [(Foot::Left, left, AL), (Foot::Right, right, AR)];
    for &(foot, patch, a) in &feet {
        let (p3, r1, r2) = affine(patch);
        let rot = patch.rotation();
        // g·(c − p_f) ≤ b  →  g·c − (g·r1) a1 − (g·r2) a2 + s ≤ b + g·p3  (|g| = 1)
        let mut kin = |g: Vector3<f64>, b: f64| {
            let norm = g.norm();
            push(
                vec![
                    (C, g.x),
                    (C + 1, g.y),
                    (C + 2, g.z),
                    (a, -g.dot(&r1)),
                    (a + 1, -g.dot(&r2)),
                    (S, norm),
                ],
                b + g.dot(&p3),
            )
        };
        let poly = model.com_polytope(foot);
        for (row, &b) in poly.a.iter().zip(&poly.b) {
            kin(rot * Vector3::from(*row), b)?;
        }
        let n = patch.normal();
        kin(n, COM_HEIGHT_MAX)?;
        kin(-n, -COM_HEIGHT_MIN)?;
        // the foot rectangle inside its patch, exactly (no margin)
        for (entries, b) in foot_inside_rows(patch, a) {
            push(entries, b)?;
        }
    }
    // relative feet, both directions: Q R_refᵀ (p_moving − p_ref) ≤ q
    for &(moving, mp, ma) in &feet {
        let &(reference, rp, ra) = feet.iter().find(|f| f.0 != moving).expect("two feet");
        let (m3, m1, m2) = affine(mp);
        let (r3, q1, q2) = affine(rp);
        let rot = rp.rotation();
        let poly = model.foot_polytope(moving, reference);
        for (row, &b) in poly.a.iter().zip(&poly.b) {
            let g = rot * Vector3::from(*row);
            push(
                vec![
                    (ma, g.dot(&m1)),
                    (ma + 1, g.dot(&m2)),
                    (ra, -g.dot(&q1)),
                    (ra + 1, -g.dot(&q2)),
                    (S, g.norm()),
                ],
                b - g.dot(&(m3 - r3)),
            )?;
        }
    }
    push(vec![(S, 1.0)], MARGIN_CAP)?;
    let sol = lp.solve();
    match sol.status {
        LpStatus::Optimal => {
            let x = &sol.x;
            Ok(Stance {
                margin: x[S],
                left: left.from_alpha([x[AL], x[AL + 1]]),
                right: right.from_alpha([x[AR], x[AR + 1]]),
                com: Vector3::new(x[C], x[C + 1], x[C + 2]),
            })
        }
        // the margin is free, so only the rectangle rows can make the LP infeasible
        LpStatus::Infeasible => {
            let fits = |p: &Patch| {
                let mut l = Lp::new(vec![0.0; 2]).expect("finite");
                for (entries, b) in foot_inside_rows(p, 0) {
                    let _ = l.push(entries, b);
                }
                l.solve().status == LpStatus::Optimal
            };
            let foot = if fits(left) { Foot::Right } else { Foot::Left };
            Err(StanceError::FootDoesNotFit(foot))
        }
        _ => Err(StanceError::Solver(sol.detail)),
    }
}

/// A foot point on `patch` in on-surface coordinates: `p = p3 + a1 r1 + a2 r2`
/// ([`Patch::from_alpha`]), as `(p3, r1, r2)`.
fn affine(patch: &Patch) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let v = patch.vertices();
    (v[2], v[0] - v[1], v[1] - v[2])
}

/// The rows "every corner of the foot rectangle inside `patch`", over the foot's on-surface
/// coordinates at columns `a` and `a + 1`.
fn foot_inside_rows(patch: &Patch, a: usize) -> Vec<(Vec<(usize, f64)>, f64)> {
    let (p3, r1, r2) = affine(patch);
    let mut rows = Vec::with_capacity(16);
    for off in patch.foot_corner_offsets() {
        for (e, d) in patch.edge_halfspaces() {
            rows.push((
                vec![(a, e.dot(&r1)), (a + 1, e.dot(&r2))],
                d - e.dot(&(p3 + off)),
            ));
        }
    }
    rows
}

/// The double support of one step of a terrain.
#[derive(Clone, Debug)]
pub struct StepStance {
    /// The step (`k`: its foot lands on contact patch `k`); `None` for the start stance.
    pub step: Option<usize>,
    /// The patch under the left foot, as the terrain file names it (`start.left_patch`, `patches[k]`).
    pub left_patch: String,
    /// The patch under the right foot.
    pub right_patch: String,
    /// The best stance, or why there is none.
    pub stance: Result<Stance, StanceError>,
}

impl StepStance {
    /// The margin (m); `−∞` when the foot does not fit or the LP failed.
    pub fn margin(&self) -> f64 {
        self.stance.as_ref().map_or(f64::NEG_INFINITY, |s| s.margin)
    }
}

/// The double supports of a terrain, in stepping order: the start stance, then for each contact
/// patch `k` the stance of its foot with the other foot on the previous patch of the other side.
pub fn terrain_stances(model: &KinematicModel, terrain: &Terrain) -> Vec<StepStance> {
    let mut out = Vec::with_capacity(terrain.patches.len() + 1);
    let start = |left: bool| -> (String, &Patch) {
        if left {
            ("start.left_patch".to_string(), &terrain.left_start)
        } else {
            ("start.right_patch".to_string(), &terrain.right_start)
        }
    };
    let (mut ln, mut lp) = start(true);
    let (mut rn, mut rp) = start(false);
    out.push(StepStance {
        step: None,
        left_patch: ln.clone(),
        right_patch: rn.clone(),
        stance: double_support(model, lp, rp),
    });
    let mut swing_left = terrain.first_swing_left;
    for (k, patch) in terrain.patches.iter().enumerate() {
        if swing_left {
            (ln, lp) = (format!("patches[{k}]"), patch);
        } else {
            (rn, rp) = (format!("patches[{k}]"), patch);
        }
        out.push(StepStance {
            step: Some(k),
            left_patch: ln.clone(),
            right_patch: rn.clone(),
            stance: double_support(model, lp, rp),
        });
        swing_left = !swing_left;
    }
    out
}

/// The least margin over `stances` and where it is (`None` when empty).
pub fn worst_stance(stances: &[StepStance]) -> Option<&StepStance> {
    stances
        .iter()
        .min_by(|a, b| a.margin().total_cmp(&b.margin()))
}

/// Whether the start and every step of `terrain` have a double support (margin ≥ 0).
pub fn every_step_possible(model: &KinematicModel, terrain: &Terrain) -> bool {
    terrain_stances(model, terrain)
        .iter()
        .all(|s| s.margin() >= 0.0)
}

/// How many draws of a seed's large-slope stream [`first_possible_slope_draw`] tries.
pub const MAX_SLOPE_DRAWS: usize = 64;

/// The first draw of the large-slope stream of `seed` ([`lgrhp_terrain::generate::large_slope_at`])
/// whose terrain of `steps` contact patches has a double support at every step; `None` if none of
/// the first [`MAX_SLOPE_DRAWS`] has (for instance when a moderate step already has none).
pub fn first_possible_slope_draw(model: &KinematicModel, seed: u64, steps: usize) -> Option<usize> {
    (0..MAX_SLOPE_DRAWS).find(|&d| {
        generate_file_with_draw(GeneratorKind::LargeSlope, seed, steps, d)
            .validate()
            .is_ok_and(|t| every_step_possible(model, &t))
    })
}
