//! A validated cycle problem: the patches, the initial state, the swing foot and the optional
//! local objective, checked field by field with errors that name the field.

use lgrhp_terrain::{Patch, Vector3};
use serde::{Deserialize, Serialize};

use crate::io::{CycleProblemJson, Vec3};
use crate::robot::{
    lg_duration_usable, terminal_viability_ok, Foot, COM_POS_BOUNDS, COM_VEL_BOUNDS,
    CONTACT_BOUNDS, L_MAX, MAX_TERMINAL_VIABILITY_S, TS_MAX_LEVEL1, TS_MIN,
};

/// Longest horizon accepted (steps). The authors' longest is 4.
pub const MAX_HORIZON: usize = 8;
/// Default timing slack ε of the local objective (the authors' code).
pub const DEFAULT_SLACK: f64 = 0.15;

/// How the friction constraint of each corner force is modelled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrictionModel {
    /// The authors' linearised 4-sided pyramid |f·t_x|, |f·t_y| ≤ μ f·n: an *outer*
    /// approximation of the cone, which lets a corner use up to μ√2 of friction along a diagonal.
    #[default]
    Pyramid,
    /// The 4-sided pyramid inscribed in the cone, |f·t_x|, |f·t_y| ≤ (μ/√2) f·n: as linear and
    /// as cheap as the authors', and every plan of it satisfies the exact cone.
    Inscribed,
    /// The exact Coulomb cone ‖(f·t_x, f·t_y)‖ ≤ μ f·n, as a second-order cone (tighter than the
    /// authors' pyramid: its plans also satisfy that one).
    Cone,
}

impl FrictionModel {
    pub fn name(self) -> &'static str {
        match self {
            FrictionModel::Pyramid => "pyramid",
            FrictionModel::Inscribed => "inscribed",
            FrictionModel::Cone => "cone",
        }
    }

    /// The bound on each tangential component per unit of normal force for the pyramids
    /// (μ for the authors', μ/√2 for the inscribed one); `None` for the cone.
    pub fn pyramid_mu(self, mu: f64) -> Option<f64> {
        match self {
            FrictionModel::Pyramid => Some(mu),
            FrictionModel::Inscribed => Some(mu / std::f64::consts::SQRT_2),
            FrictionModel::Cone => None,
        }
    }
}

impl std::str::FromStr for FrictionModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "pyramid" => Ok(FrictionModel::Pyramid),
            "inscribed" => Ok(FrictionModel::Inscribed),
            "cone" => Ok(FrictionModel::Cone),
            _ => Err(format!(
                "unknown friction model '{s}': expected \"pyramid\" (the authors' outer pyramid), \"inscribed\" (the pyramid inside the cone) or \"cone\""
            )),
        }
    }
}

/// Bad input, with the path of the offending field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ProblemError {
    pub field: String,
    pub message: String,
}

fn err(field: impl Into<String>, message: impl Into<String>) -> ProblemError {
    ProblemError {
        field: field.into(),
        message: message.into(),
    }
}

/// Targets of the local objective, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalObjective {
    pub com: Vector3<f64>,
    pub com_vel: Vector3<f64>,
    pub ang_mom: Vector3<f64>,
    pub landing: Vector3<f64>,
    pub durations: [f64; 3],
    pub slack: f64,
    /// Intersect the timing band with the long horizon's phase limits.
    pub phase_limits: bool,
    /// τ of the terminal viability rows (see [`crate::io::LocalObjectiveJson`]).
    pub terminal_viability: Option<f64>,
}

/// A cycle problem after validation.
#[derive(Clone, Debug, PartialEq)]
pub struct CycleSpec {
    pub left_patch: Patch,
    pub right_patch: Patch,
    pub horizon: Vec<Patch>,
    pub com: Vector3<f64>,
    pub com_vel: Vector3<f64>,
    pub ang_mom: Vector3<f64>,
    pub left_foot: Vector3<f64>,
    pub right_foot: Vector3<f64>,
    pub swing: Foot,
    pub goal: [f64; 2],
    pub local_objective: Option<LocalObjective>,
}

fn vec3(field: &str, v: &Vec3) -> Result<Vector3<f64>, ProblemError> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(err(format!("{field}[{i}]"), "is not a finite number"));
    }
    Ok(Vector3::new(v[0], v[1], v[2]))
}

/// How far a given state may lie outside the formulation's variable bounds (rounding in a
/// record written by another tool); beyond it no plan can start there.
const STATE_BOUND_TOLERANCE: f64 = 1e-7;

/// A finite vector whose components lie within the formulation's variable bounds: the
/// initial knot is pinned to it, so a component outside them makes every plan infeasible.
fn bounded_vec3(
    field: &str,
    v: &Vec3,
    bounds: &[(f64, f64); 3],
    unit: &str,
    why: &str,
) -> Result<Vector3<f64>, ProblemError> {
    let out = vec3(field, v)?;
    for (i, &(lo, hi)) in bounds.iter().enumerate() {
        if out[i] < lo - STATE_BOUND_TOLERANCE || out[i] > hi + STATE_BOUND_TOLERANCE {
            return Err(err(
                format!("{field}[{i}]"),
                format!(
                    "is {}; the formulation bounds it to [{lo}, {hi}] {unit}{why}, so no plan can start there",
                    out[i]
                ),
            ));
        }
    }
    Ok(out)
}

fn patch(field: &str, v: &[Vec<f64>]) -> Result<Patch, ProblemError> {
    Patch::from_vecs(v).map_err(|e| err(field, e.to_string()))
}

impl CycleSpec {
    pub fn from_json(p: &CycleProblemJson) -> Result<Self, ProblemError> {
        let left_patch = patch("left_patch", &p.left_patch)?;
        let right_patch = patch("right_patch", &p.right_patch)?;
        if p.horizon.is_empty() {
            return Err(err("horizon", "is empty: a cycle plans at least one step"));
        }
        if p.horizon.len() > MAX_HORIZON {
            return Err(err(
                "horizon",
                format!(
                    "has {} steps; at most {MAX_HORIZON} are supported",
                    p.horizon.len()
                ),
            ));
        }
        let horizon = p
            .horizon
            .iter()
            .enumerate()
            .map(|(i, v)| patch(&format!("horizon[{i}]"), v))
            .collect::<Result<Vec<_>, _>>()?;
        let swing: Foot = p
            .swing
            .parse()
            .map_err(|e: crate::robot::RobotError| err("swing", e.to_string()))?;
        let goal = p.goal.unwrap_or([30.0, 0.0]);
        if let Some(i) = goal.iter().position(|x| !x.is_finite()) {
            return Err(err(format!("goal[{i}]"), "is not a finite number"));
        }
        let local_objective = match &p.local_objective {
            None => None,
            Some(lo) => {
                if horizon.len() != 1 {
                    return Err(err(
                        "local_objective",
                        format!(
                            "needs a 1-step horizon (LG-RHP), but the horizon has {} steps",
                            horizon.len()
                        ),
                    ));
                }
                let slack = lo.slack.unwrap_or(DEFAULT_SLACK);
                if !(slack.is_finite() && (0.0..=1.0).contains(&slack)) {
                    return Err(err(
                        "local_objective.slack",
                        format!("is {slack}; it must lie in [0, 1]"),
                    ));
                }
                let phase_limits = lo.phase_limits.unwrap_or(false);
                for (i, d) in lo.durations.iter().enumerate() {
                    // with the phase limits a prediction at or below 0 is usable: its bounds
                    // are the phase's limits (lg_duration_bounds)
                    if !(d.is_finite() && (*d > 0.0 || phase_limits) && *d <= TS_MAX_LEVEL1) {
                        return Err(err(
                            format!("local_objective.durations[{i}]"),
                            format!("is {d}; a predicted phase duration must lie in (0, {TS_MAX_LEVEL1}] s (or be at most {TS_MAX_LEVEL1} s with phase_limits)"),
                        ));
                    }
                    if !lg_duration_usable(i, *d, slack, phase_limits) {
                        return Err(err(
                            format!("local_objective.durations[{i}]"),
                            format!(
                                "is {d}; with slack {slack} the phase would have to end before the formulation's {TS_MIN} s minimum (phase_limits would clamp it to the phase's limits instead)"
                            ),
                        ));
                    }
                }
                Some(LocalObjective {
                    com: vec3("local_objective.com", &lo.com)?,
                    com_vel: vec3("local_objective.com_vel", &lo.com_vel)?,
                    ang_mom: vec3("local_objective.ang_mom", &lo.ang_mom)?,
                    landing: vec3("local_objective.landing", &lo.landing)?,
                    durations: lo.durations,
                    slack,
                    phase_limits: lo.phase_limits.unwrap_or(false),
                    terminal_viability: match lo.terminal_viability {
                        None => None,
                        Some(t) if terminal_viability_ok(t) => Some(t),
                        Some(t) => {
                            return Err(err(
                                "local_objective.terminal_viability",
                                format!("is {t}; it must lie in (0, {MAX_TERMINAL_VIABILITY_S}] s"),
                            ))
                        }
                    },
                })
            }
        };
        Ok(CycleSpec {
            left_patch,
            right_patch,
            horizon,
            com: bounded_vec3("state.com", &p.state.com, &COM_POS_BOUNDS, "m", "")?,
            com_vel: bounded_vec3(
                "state.com_vel",
                &p.state.com_vel,
                &COM_VEL_BOUNDS,
                "m/s",
                " (x: no backward motion)",
            )?,
            ang_mom: bounded_vec3(
                "state.ang_mom",
                &p.state.ang_mom,
                &[(-L_MAX, L_MAX); 3],
                "kg m²/s",
                "",
            )?,
            left_foot: bounded_vec3("feet.left", &p.feet.left, &CONTACT_BOUNDS, "m", "")?,
            right_foot: bounded_vec3("feet.right", &p.feet.right, &CONTACT_BOUNDS, "m", "")?,
            swing,
            goal,
            local_objective,
        })
    }

    /// Number of steps n of the horizon.
    pub fn steps(&self) -> usize {
        self.horizon.len()
    }

    /// Knots of the plan: 24n + 1.
    pub fn knots(&self) -> usize {
        24 * self.steps() + 1
    }

    pub fn foot(&self, f: Foot) -> Vector3<f64> {
        match f {
            Foot::Left => self.left_foot,
            Foot::Right => self.right_foot,
        }
    }

    pub fn foot_patch(&self, f: Foot) -> &Patch {
        match f {
            Foot::Left => &self.left_patch,
            Foot::Right => &self.right_patch,
        }
    }

    /// The foot that swings in step i (feet alternate).
    pub fn swing_of_step(&self, i: usize) -> Foot {
        if i.is_multiple_of(2) {
            self.swing
        } else {
            self.swing.other()
        }
    }
}
