//! The oracle's inputs and outputs (formulation §5.1–5.3), in the stance-foot frame W_Σ.
//!
//! W_Σ has its origin at the stance foot's contact point p_S (the foot that does not swing this
//! cycle) and the orientation R_S of the stance foot's surface: positions map by
//! `x ↦ R_Sᵀ (x − p_S)`, vectors (ċ, L) by `v ↦ R_Sᵀ v`.
//!
//! Inputs (85): CoM c₀ (0–2), ċ₀ (3–5), L₀ (6–8), the swing foot's position (9–11), the left-swing
//! flag (12), the left and right foot surfaces (13–24, 25–36), and the contact surfaces of steps
//! r … r+3 (37–84), 12 numbers each, vertex order p1…p4. Near the end of a terrain, where fewer
//! than 4 surfaces are left, the last one is repeated (the authors' terrains were always long
//! enough; ours end at the goal).
//!
//! Outputs (14): c*, ċ*, L* at the end of the step (knot 24) in W_Σ (0–8), the on-surface
//! coordinates α of the landing point on surface r (9–10), and the three phase durations (11–13).

use lgrhp_ocp::io::{LocalObjectiveJson, PlanJson};
use lgrhp_ocp::robot::{lg_duration_usable, TS_MAX_LEVEL1, TS_MIN};
use lgrhp_terrain::file::Terrain;
use lgrhp_terrain::Patch;
use nalgebra::{Matrix3, Vector3};

use crate::state::RobotState;

pub const INPUT_DIM: usize = 85;
pub const OUTPUT_DIM: usize = 14;
/// Surfaces ahead the oracle sees (`NumPreviewSteps`).
pub const PREVIEW_STEPS: usize = 4;

/// The stance-foot frame of a robot state: origin and rotation.
#[derive(Clone, Debug, PartialEq)]
pub struct StanceFrame {
    pub origin: Vector3<f64>,
    pub rotation: Matrix3<f64>,
}

impl StanceFrame {
    pub fn of(s: &RobotState) -> Self {
        let (foot, patch) = if s.swing_left {
            (s.feet.right, &s.right_patch)
        } else {
            (s.feet.left, &s.left_patch)
        };
        StanceFrame {
            origin: v3(foot),
            rotation: patch.rotation(),
        }
    }
    pub fn point_to_local(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.tr_mul(&(p - self.origin))
    }
    pub fn vector_to_local(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation.tr_mul(v)
    }
    pub fn point_to_world(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.origin
    }
    pub fn vector_to_world(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * v
    }
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn put(out: &mut [f64], at: usize, v: &Vector3<f64>) {
    out[at..at + 3].copy_from_slice(v.as_slice());
}

fn put_patch(out: &mut [f64], at: usize, p: &Patch, f: &StanceFrame) {
    for (i, v) in p
        .transformed_vertices(&f.origin, &f.rotation)
        .iter()
        .enumerate()
    {
        out[at + 3 * i..at + 3 * i + 3].copy_from_slice(v);
    }
}

/// The 85 inputs of the cycle `s.cycle` on terrain `t`. `None` if no contact surface is left.
pub fn features(s: &RobotState, t: &Terrain) -> Option<[f64; INPUT_DIM]> {
    let last = t.patches.len().checked_sub(1)?;
    if s.cycle > last {
        return None;
    }
    let f = StanceFrame::of(s);
    let mut x = [0.0; INPUT_DIM];
    put(&mut x, 0, &f.point_to_local(&v3(s.state.com)));
    put(&mut x, 3, &f.vector_to_local(&v3(s.state.com_vel)));
    put(&mut x, 6, &f.vector_to_local(&v3(s.state.ang_mom)));
    let swing_foot = if s.swing_left {
        s.feet.left
    } else {
        s.feet.right
    };
    put(&mut x, 9, &f.point_to_local(&v3(swing_foot)));
    x[12] = if s.swing_left { 1.0 } else { 0.0 };
    put_patch(&mut x, 13, &s.left_patch, &f);
    put_patch(&mut x, 25, &s.right_patch, &f);
    for k in 0..PREVIEW_STEPS {
        let p = &t.patches[(s.cycle + k).min(last)];
        put_patch(&mut x, 37 + 12 * k, p, &f);
    }
    Some(x)
}

/// The 14 outputs that a plan of cycle `s.cycle` realises (its first step): the training target.
pub fn targets(s: &RobotState, t: &Terrain, plan: &PlanJson) -> Option<[f64; OUTPUT_DIM]> {
    let patch = t.patches.get(s.cycle)?;
    let k = plan.knots.get(24)?;
    let landing = plan.landings.first()?;
    if plan.durations.len() < 3 {
        return None;
    }
    let f = StanceFrame::of(s);
    let mut y = [0.0; OUTPUT_DIM];
    put(&mut y, 0, &f.point_to_local(&v3(k.com)));
    put(&mut y, 3, &f.vector_to_local(&v3(k.com_vel)));
    put(&mut y, 6, &f.vector_to_local(&v3(k.ang_mom)));
    let a = patch.alpha(&v3(*landing));
    y[9] = a[0];
    y[10] = a[1];
    y[11..14].copy_from_slice(&plan.durations[..3]);
    Some(y)
}

/// Why a prediction cannot be used as a local objective.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictionError {
    #[error("oracle output {index} is not finite ({value})")]
    NotFinite { index: usize, value: f64 },
    /// A duration no timing can meet ([`lg_duration_usable`]): non-positive, or, without the
    /// phase limits, so short that `(1 + ε) d` lies below the shortest phase ([`TS_MIN`]), or
    /// longer than the formulation's longest phase ([`TS_MAX_LEVEL1`]).
    #[error("oracle predicted an unusable duration for phase {phase}: {value} s (non-positive, with the timing slack ending before the formulation's {TS_MIN} s minimum, or above its {TS_MAX_LEVEL1} s maximum)")]
    Duration { phase: usize, value: f64 },
    #[error("no contact surface {cycle} on the terrain")]
    NoPatch { cycle: usize },
}

/// The local objective (world frame) of a prediction: α mapped back onto surface r, states and
/// landing point transformed out of W_Σ, durations as predicted, with timing slack ε and,
/// if `phase_limits`, the long horizon's phase-duration limits.
pub fn local_objective(
    s: &RobotState,
    t: &Terrain,
    y: &[f64; OUTPUT_DIM],
    slack: f64,
    phase_limits: bool,
) -> Result<LocalObjectiveJson, PredictionError> {
    if let Some((index, &value)) = y.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(PredictionError::NotFinite { index, value });
    }
    for phase in 0..3 {
        if !lg_duration_usable(phase, y[11 + phase], slack, phase_limits) {
            return Err(PredictionError::Duration {
                phase,
                value: y[11 + phase],
            });
        }
    }
    let patch = t
        .patches
        .get(s.cycle)
        .ok_or(PredictionError::NoPatch { cycle: s.cycle })?;
    let f = StanceFrame::of(s);
    let arr = |v: Vector3<f64>| [v.x, v.y, v.z];
    let loc = |i: usize| Vector3::new(y[i], y[i + 1], y[i + 2]);
    Ok(LocalObjectiveJson {
        com: arr(f.point_to_world(&loc(0))),
        com_vel: arr(f.vector_to_world(&loc(3))),
        ang_mom: arr(f.vector_to_world(&loc(6))),
        landing: arr(patch.from_alpha([y[9], y[10]])),
        durations: [y[11], y[12], y[13]],
        slack: Some(slack),
        phase_limits: phase_limits.then_some(true),
        terminal_viability: None,
    })
}

/// Euclidean distance between two feature vectors (the recovery trimming of §6 uses 0.06).
pub fn feature_distance(a: &[f64; INPUT_DIM], b: &[f64; INPUT_DIM]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}
