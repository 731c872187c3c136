//! The Talos model used by the trajectory optimisation: constants (formulation 1.1) and the kinematic
//! polytopes (formulation 2).
//!
//! Every polytope is a set of rows `a_i · x ≤ b_i` on a point `x` expressed in the surface frame of a
//! reference foot: `x = R_refᵀ (point − p_ref)`, with `p_ref` the reference foot's contact point and
//! `R_ref` the orientation `(t_x, t_y, n)` of the surface it stands on. The CoM polytopes already contain
//! the 0.105 m sole-to-ankle offset.

use std::fmt;
use std::str::FromStr;
use std::sync::OnceLock;

use serde_json::Value;

/// Robot mass (kg).
pub const MASS: f64 = 95.0;
/// Gravity (m/s²), along −z of the world.
pub const GRAVITY: f64 = 9.80665;
/// Friction coefficient of the linearised 4-sided pyramid.
pub const MU: f64 = 0.3;
/// Bound on every world component of every corner force (N): `[−FORCE_MAX, FORCE_MAX]`.
pub const FORCE_MAX: f64 = 400.0;
/// Bound on every component of the angular momentum: `[−L_MAX, L_MAX]`.
pub const L_MAX: f64 = 5.0;
/// Bound on every component of the angular momentum rate: `[−LDOT_MAX, LDOT_MAX]`.
pub const LDOT_MAX: f64 = 5.0;
/// Minimum CoM height above each contact foot, `[R_fᵀ (c − p_f)]_z` (m).
pub const COM_HEIGHT_MIN: f64 = 0.6;
/// Maximum CoM height above each contact foot (m).
pub const COM_HEIGHT_MAX: f64 = 0.8;
/// Duration limits (s) of a double-support phase (long horizon).
pub const DS_DURATION: (f64, f64) = (0.05, 0.5);
/// Duration limits (s) of a single-support (swing) phase (long horizon).
pub const SS_DURATION: (f64, f64) = (0.7, 1.2);
/// Upper bound (s) on the level-1 phase durations / switching times.
pub const TS_MAX_LEVEL1: f64 = 3.3;
/// Lower bound (s) on every phase duration.
pub const TS_MIN: f64 = 0.005;
/// Largest τ accepted for LG-RHP's terminal viability rows (s): one knot interval of the
/// longest phase the timing band allows is well under it.
pub const MAX_TERMINAL_VIABILITY_S: f64 = 0.5;

/// Whether τ is a usable terminal-viability time: finite, in (0, [`MAX_TERMINAL_VIABILITY_S`]].
/// The one check behind the problem validation, the CLI and the server.
pub fn terminal_viability_ok(tau: f64) -> bool {
    tau.is_finite() && tau > 0.0 && tau <= MAX_TERMINAL_VIABILITY_S
}

/// Bounds of phase `j` (0 pre-swing DS, 1 swing, 2 landing DS) of an LG-RHP step predicted to
/// last `d`: `(1 ± slack)·d` (floored at [`TS_MIN`]); with `phase_limits`, intersected with the
/// long horizon's limits ([`DS_DURATION`], [`SS_DURATION`]), or those limits alone when the
/// band misses them.
pub fn lg_duration_bounds(j: usize, d: f64, slack: f64, phase_limits: bool) -> (f64, f64) {
    let band = (((1.0 - slack) * d).max(TS_MIN), (1.0 + slack) * d);
    if !phase_limits {
        return band;
    }
    let lim = if j % 3 == 1 { SS_DURATION } else { DS_DURATION };
    let (a, b) = (band.0.max(lim.0), band.1.min(lim.1));
    if a <= b {
        (a, b)
    } else {
        lim
    }
}
/// Whether the LG-RHP timing bounds of phase `j` around a predicted duration `d`
/// ([`lg_duration_bounds`]) leave the TO any duration: `d` finite and a non-empty interval.
/// Without the phase limits that needs `d > 0`, and a duration so short that `(1 + ε) d` lies
/// below [`TS_MIN`] leaves none; with them, a prediction whose band misses the phase's limits
/// (too short, zero or negative) falls back to the limits, as the long horizon has them. A
/// prediction longer than [`TS_MAX_LEVEL1`] is never usable (the problem's own bound).
pub fn lg_duration_usable(j: usize, d: f64, slack: f64, phase_limits: bool) -> bool {
    let (lo, hi) = lg_duration_bounds(j, d, slack, phase_limits);
    d.is_finite() && (d > 0.0 || phase_limits) && d <= TS_MAX_LEVEL1 && lo <= hi
}
/// CoM position bounds (m), x, y, z, world frame.
pub const COM_POS_BOUNDS: [(f64, f64); 3] = [(0.0, 50.0), (-1.0, 1.0), (-5.0, 5.0)];
/// CoM velocity bounds (m/s), x, y, z, world frame (no backward motion).
pub const COM_VEL_BOUNDS: [(f64, f64); 3] = [(0.0, 1.5), (-1.5, 1.5), (-1.5, 1.5)];
/// Contact location bounds (m), x, y, z, world frame.
pub const CONTACT_BOUNDS: [(f64, f64); 3] = [(-1.0, 50.0), (-2.0, 2.0), (-5.0, 5.0)];
/// Knots per phase.
pub const KNOTS_PER_PHASE: usize = 8;
/// Weight of the (x, y) goal term.
pub const GOAL_WEIGHT: f64 = 10.0;
/// Weight of the local-objective term (LG-RHP).
pub const LOCAL_OBJECTIVE_WEIGHT: f64 = 1e4;

/// Errors of the robot model: malformed polytope JSON or an unknown foot name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// The text is not JSON, or its top level is not an object.
    #[error("kinematic polytope data is not a JSON object: {0}")]
    Json(String),
    /// A required key is absent.
    #[error("kinematic polytope data has no key \"{0}\"")]
    MissingKey(String),
    /// A key is present but its value does not have the expected shape.
    #[error("kinematic polytope key \"{key}\" has the wrong shape: {what}")]
    Shape {
        /// The offending key.
        key: String,
        /// What is wrong, in words.
        what: String,
    },
    /// A foot name other than "left" or "right".
    #[error("unknown foot '{0}': expected \"left\" or \"right\"")]
    UnknownFoot(String),
}

/// One of the two feet.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Foot {
    /// The left foot.
    Left,
    /// The right foot.
    Right,
}

impl Foot {
    /// Both feet, left first.
    pub const BOTH: [Foot; 2] = [Foot::Left, Foot::Right];

    /// The other foot.
    pub fn other(self) -> Foot {
        match self {
            Foot::Left => Foot::Right,
            Foot::Right => Foot::Left,
        }
    }

    /// `"left"` or `"right"`.
    pub fn name(self) -> &'static str {
        match self {
            Foot::Left => "left",
            Foot::Right => "right",
        }
    }
}

impl fmt::Display for Foot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Foot {
    type Err = RobotError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "left" => Ok(Foot::Left),
            "right" => Ok(Foot::Right),
            _ => Err(RobotError::UnknownFoot(s.to_string())),
        }
    }
}

/// A polytope `{x : a_i · x ≤ b_i for every row i}` in R³.
#[derive(Debug, Clone, PartialEq)]
pub struct Polytope {
    /// Row normals.
    pub a: Vec<[f64; 3]>,
    /// Right-hand sides, one per row.
    pub b: Vec<f64>,
}

impl Polytope {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.b.len()
    }

    /// `max_i (a_i · x − b_i)`: positive when `x` is outside, negative (minus the margin) when strictly
    /// inside. `−∞` for a polytope without rows.
    pub fn violation(&self, x: &[f64; 3]) -> f64 {
        self.a
            .iter()
            .zip(&self.b)
            .map(|(a, b)| a[0] * x[0] + a[1] * x[1] + a[2] * x[2] - b)
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// The four kinematic polytopes of Talos (formulation 2).
#[derive(Debug, Clone, PartialEq)]
pub struct KinematicModel {
    /// CoM relative to the left foot, in the left foot's surface frame (`K_CoM_in_Left_Contact`).
    pub com_in_left: Polytope,
    /// CoM relative to the right foot, in the right foot's surface frame (`K_CoM_in_Right_Contact`).
    pub com_in_right: Polytope,
    /// Right foot relative to the left foot, in the left frame (`Q_Right_Contact_in_Left_Contact`).
    pub right_in_left: Polytope,
    /// Left foot relative to the right foot, in the right frame (`Q_Left_Contact_in_Right_Contact`).
    pub left_in_right: Polytope,
}

static TALOS: OnceLock<KinematicModel> = OnceLock::new();

impl KinematicModel {
    /// Parses the JSON (keys K_CoM_in_Left_Contact / k_CoM_in_Left_Contact, K_CoM_in_Right_Contact, Q_Right_Contact_in_Left_Contact, Q_Left_Contact_in_Right_Contact and their lower-case q/k vectors); clear error naming the missing key or wrong shape.
    ///
    /// Each matrix must be a non-empty list of rows of 3 finite numbers, and its vector a list of as many
    /// finite numbers. Other keys are ignored.
    pub fn from_json_str(s: &str) -> Result<Self, RobotError> {
        let v: Value = serde_json::from_str(s).map_err(|e| RobotError::Json(e.to_string()))?;
        let obj = v
            .as_object()
            .ok_or_else(|| RobotError::Json("the top level is not an object".to_string()))?;
        let poly = |name: &str| -> Result<Polytope, RobotError> {
            let mat_key = format!("K_{name}");
            let vec_key = format!("k_{name}");
            polytope_from(obj, &mat_key, &vec_key)
        };
        let rel = |name: &str| -> Result<Polytope, RobotError> {
            let mat_key = format!("Q_{name}");
            let vec_key = format!("q_{name}");
            polytope_from(obj, &mat_key, &vec_key)
        };
        Ok(KinematicModel {
            com_in_left: poly("CoM_in_Left_Contact")?,
            com_in_right: poly("CoM_in_Right_Contact")?,
            right_in_left: rel("Right_Contact_in_Left_Contact")?,
            left_in_right: rel("Left_Contact_in_Right_Contact")?,
        })
    }

    /// The shipped Talos polytopes (`data/talos_kinematics_polytopes.json`), parsed once.
    pub fn talos() -> &'static KinematicModel {
        TALOS.get_or_init(|| {
            match KinematicModel::from_json_str(include_str!(
                "../data/talos_kinematics_polytopes.json"
            )) {
                Ok(m) => m,
                Err(e) => panic!("the shipped Talos kinematic polytopes are invalid: {e}"),
            }
        })
    }

    /// The CoM polytope of `foot`: CoM relative to `foot`, in that foot's surface frame,
    /// `K · R_fᵀ (c − p_f) ≤ k`.
    pub fn com_polytope(&self, foot: Foot) -> &Polytope {
        match foot {
            Foot::Left => &self.com_in_left,
            Foot::Right => &self.com_in_right,
        }
    }

    /// The position of `moving` in `reference`'s frame: `Q · R_refᵀ (p_moving − p_ref) ≤ q`.
    ///
    /// # Panics
    ///
    /// If `moving == reference`.
    pub fn foot_polytope(&self, moving: Foot, reference: Foot) -> &Polytope {
        match (moving, reference) {
            (Foot::Right, Foot::Left) => &self.right_in_left,
            (Foot::Left, Foot::Right) => &self.left_in_right,
            _ => panic!("foot_polytope: the moving foot and the reference foot are both {moving}"),
        }
    }
}

fn polytope_from(
    obj: &serde_json::Map<String, Value>,
    mat_key: &str,
    vec_key: &str,
) -> Result<Polytope, RobotError> {
    let shape = |key: &str, what: String| RobotError::Shape {
        key: key.to_string(),
        what,
    };
    let get = |key: &str| {
        obj.get(key)
            .ok_or_else(|| RobotError::MissingKey(key.to_string()))
    };
    let number = |key: &str, x: &Value, at: String| -> Result<f64, RobotError> {
        match x.as_f64() {
            Some(f) if f.is_finite() => Ok(f),
            _ => Err(shape(key, format!("{at} is {x}, not a finite number"))),
        }
    };

    let rows = get(mat_key)?
        .as_array()
        .ok_or_else(|| shape(mat_key, "expected a list of rows [x, y, z]".to_string()))?;
    if rows.is_empty() {
        return Err(shape(mat_key, "the matrix has no rows".to_string()));
    }
    let mut a = Vec::with_capacity(rows.len());
    for (i, row) in rows.iter().enumerate() {
        let r = row
            .as_array()
            .filter(|r| r.len() == 3)
            .ok_or_else(|| shape(mat_key, format!("row {i} is not a list of 3 numbers")))?;
        let mut out = [0.0; 3];
        for (j, x) in r.iter().enumerate() {
            out[j] = number(mat_key, x, format!("entry [{i}][{j}]"))?;
        }
        a.push(out);
    }

    let vals = get(vec_key)?
        .as_array()
        .ok_or_else(|| shape(vec_key, "expected a list of numbers".to_string()))?;
    if vals.len() != a.len() {
        return Err(shape(
            vec_key,
            format!(
                "it has {} entries but \"{mat_key}\" has {} rows",
                vals.len(),
                a.len()
            ),
        ));
    }
    let b = vals
        .iter()
        .enumerate()
        .map(|(i, x)| number(vec_key, x, format!("entry [{i}]")))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Polytope { a, b })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes() {
        let m = KinematicModel::talos();
        assert_eq!(m.com_in_left.rows(), 62);
        assert_eq!(m.com_in_right.rows(), 62);
        assert_eq!(m.right_in_left.rows(), 44);
        assert_eq!(m.left_in_right.rows(), 44);
        for p in [
            &m.com_in_left,
            &m.com_in_right,
            &m.right_in_left,
            &m.left_in_right,
        ] {
            assert_eq!(p.a.len(), p.rows());
            for a in &p.a {
                let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                assert!((n - 1.0).abs() < 1e-4, "row norm {n}");
            }
        }
        assert!(std::ptr::eq(m, KinematicModel::talos()));
        assert!(std::ptr::eq(m.com_polytope(Foot::Left), &m.com_in_left));
        assert!(std::ptr::eq(m.com_polytope(Foot::Right), &m.com_in_right));
        assert!(std::ptr::eq(
            m.foot_polytope(Foot::Right, Foot::Left),
            &m.right_in_left
        ));
        assert!(std::ptr::eq(
            m.foot_polytope(Foot::Left, Foot::Right),
            &m.left_in_right
        ));
    }

    #[test]
    fn null_state_is_feasible() {
        let m = KinematicModel::talos();
        let com = [0.0, 0.0, 0.75];
        let left = [0.0, 0.1, 0.0];
        let right = [0.0, -0.1, 0.0];
        // Flat ground: every surface frame is the identity.
        let rel =
            |x: [f64; 3], origin: [f64; 3]| [x[0] - origin[0], x[1] - origin[1], x[2] - origin[2]];
        for (foot, p) in [(Foot::Left, left), (Foot::Right, right)] {
            let v = m.com_polytope(foot).violation(&rel(com, p));
            assert!((v - -0.13269).abs() < 1e-4, "{foot}: {v}");
        }
        let v = m
            .foot_polytope(Foot::Right, Foot::Left)
            .violation(&rel(right, left));
        assert!((v - -0.016077).abs() < 1e-4, "right in left: {v}");
        let v = m
            .foot_polytope(Foot::Left, Foot::Right)
            .violation(&rel(left, right));
        assert!((v - -0.016077).abs() < 1e-4, "left in right: {v}");
        // Crossing the feet is infeasible.
        assert!(
            m.foot_polytope(Foot::Right, Foot::Left)
                .violation(&rel(left, right))
                > 0.0
        );
    }

    #[test]
    fn missing_key_is_named() {
        let s = include_str!("../data/talos_kinematics_polytopes.json");
        let mut v: Value = serde_json::from_str(s).expect("shipped JSON parses");
        let obj = v.as_object_mut().expect("object");
        obj.remove("q_Left_Contact_in_Right_Contact");
        let text = serde_json::to_string(&v).expect("serialise");
        let err = KinematicModel::from_json_str(&text).expect_err("missing key");
        assert_eq!(
            err,
            RobotError::MissingKey("q_Left_Contact_in_Right_Contact".to_string())
        );
        assert!(err.to_string().contains("q_Left_Contact_in_Right_Contact"));
    }

    #[test]
    fn wrong_shapes_are_reported() {
        let s = include_str!("../data/talos_kinematics_polytopes.json");
        let base: Value = serde_json::from_str(s).expect("shipped JSON parses");

        let mut v = base.clone();
        v["K_CoM_in_Right_Contact"][5] = serde_json::json!([1.0, 0.0]);
        let err = KinematicModel::from_json_str(&v.to_string()).expect_err("bad row");
        let msg = err.to_string();
        assert!(
            msg.contains("K_CoM_in_Right_Contact") && msg.contains("row 5"),
            "{msg}"
        );

        let mut v = base.clone();
        v["k_CoM_in_Left_Contact"]
            .as_array_mut()
            .expect("array")
            .pop();
        let err = KinematicModel::from_json_str(&v.to_string()).expect_err("short vector");
        let msg = err.to_string();
        assert!(
            msg.contains("k_CoM_in_Left_Contact") && msg.contains("61 entries"),
            "{msg}"
        );

        let mut v = base;
        v["Q_Right_Contact_in_Left_Contact"][0][1] = serde_json::json!("x");
        let err = KinematicModel::from_json_str(&v.to_string()).expect_err("not a number");
        assert!(
            matches!(err, RobotError::Shape { ref key, .. } if key == "Q_Right_Contact_in_Left_Contact")
        );

        assert!(matches!(
            KinematicModel::from_json_str("[1, 2]"),
            Err(RobotError::Json(_))
        ));
        assert!(matches!(
            KinematicModel::from_json_str("{"),
            Err(RobotError::Json(_))
        ));
    }

    #[test]
    fn feet() {
        assert_eq!(Foot::Left.other(), Foot::Right);
        assert_eq!(Foot::Right.other(), Foot::Left);
        assert_eq!(Foot::Left.to_string(), "left");
        assert_eq!("right".parse::<Foot>(), Ok(Foot::Right));
        let err = "x".parse::<Foot>().expect_err("unknown");
        assert_eq!(
            err.to_string(),
            "unknown foot 'x': expected \"left\" or \"right\""
        );
        assert_eq!(
            serde_json::to_string(&Foot::Right).expect("serialise"),
            "\"right\""
        );
        let f: Foot = serde_json::from_str("\"left\"").expect("deserialise");
        assert_eq!(f, Foot::Left);
    }

    #[test]
    fn polytope_violation() {
        let p = Polytope {
            a: vec![[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
            b: vec![1.0, 2.0],
        };
        assert_eq!(p.rows(), 2);
        assert_eq!(p.violation(&[0.0, 5.0, 5.0]), -1.0);
        assert_eq!(p.violation(&[3.0, 0.0, 0.0]), 2.0);
        assert_eq!(p.violation(&[-4.0, 0.0, 0.0]), 2.0);
        let empty = Polytope {
            a: vec![],
            b: vec![],
        };
        assert_eq!(empty.violation(&[0.0; 3]), f64::NEG_INFINITY);
    }

    #[test]
    #[should_panic(expected = "both left")]
    fn foot_polytope_same_foot_panics() {
        let _ = KinematicModel::talos().foot_polytope(Foot::Left, Foot::Left);
    }
}

#[cfg(test)]
mod lg_bounds_tests {
    use super::*;

    #[test]
    fn phase_limits_intersect_the_slack_band() {
        // the authors': the band alone, floored at TS_MIN
        assert_eq!(
            lg_duration_bounds(0, 0.5, 0.6, false),
            (0.5 * 0.4, 0.5 * 1.6)
        );
        assert_eq!(lg_duration_bounds(1, 0.004, 0.6, false).0, TS_MIN);
        // with the limits: double support at most 0.5 s, swing within 0.7-1.2 s
        let (a, b) = lg_duration_bounds(0, 0.5, 0.6, true);
        assert!((a - 0.2).abs() < 1e-12 && b == 0.5);
        let (a, b) = lg_duration_bounds(1, 1.0, 0.6, true);
        assert_eq!((a, b), (0.7, 1.2));
        let (a, b) = lg_duration_bounds(2, 0.1, 0.15, true);
        assert!((a - 0.085).abs() < 1e-12 && (b - 0.115).abs() < 1e-12);
        // a band that misses the limits falls back on the limits
        assert_eq!(lg_duration_bounds(1, 0.3, 0.15, true), SS_DURATION);
    }
}
