//! Input checks beyond the formats: unknown fields, coordinates in a sane box, the start CoM
//! where the formulation can hold it, client solver settings within the server's limits.
//! Every error is a 400 naming the field and the limit.

use lgrhp_ocp::io::CycleProblemJson;
use lgrhp_ocp::robot::{Foot, KinematicModel, COM_HEIGHT_MAX, COM_HEIGHT_MIN};
use lgrhp_terrain::file::{Terrain, TerrainFile};
use serde::Serialize;
use serde_json::{Map, Value};

use crate::ApiError;

/// Largest |x| and |y| of any point of a terrain or a problem (m).
pub const MAX_XY_M: f64 = 1000.0;
/// Largest |z| of any point (m).
pub const MAX_Z_M: f64 = 100.0;
/// Widest contact patch: the largest distance between two of its vertices (m).
pub const MAX_PATCH_SPAN_M: f64 = 10.0;
/// Largest |component| of the start CoM velocity (m/s) and angular momentum (kg m²/s).
pub const MAX_START_VEL: f64 = 10.0;
pub const MAX_START_ANG_MOM: f64 = 1000.0;
/// How far the start CoM may lie outside the kinematic sets of the feet (m).
pub const START_COM_TOL_M: f64 = 1e-6;
/// Largest `budget_scale` of an episode.
pub const MAX_BUDGET_SCALE: f64 = 100.0;

/// What a client's solver settings (`settings` of an episode or a session) may ask for.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolverLimits {
    /// `max_iterations` within 1..=this (the `offline` preset's 400).
    pub max_iterations: usize,
    /// `time_limit_s`, `deadline_s` and `pause_s` within (0, this] s.
    pub max_time_limit_s: f64,
    /// `tol_primal`, `tol_dual`, `tol_comp` and `qp_tol` within [this, `max_tolerance`].
    pub min_tolerance: f64,
    pub max_tolerance: f64,
    /// `near_optimal_window` and `nonmonotone_window` at most this.
    pub max_window: usize,
    /// `min_step` within [this, 1].
    pub min_step: f64,
    /// `qp_max_iterations` at most this.
    pub max_qp_iterations: u64,
    /// `max_screen_rounds` and `qp_refinement_steps` at most this.
    pub max_rounds: u64,
}

impl Default for SolverLimits {
    fn default() -> Self {
        SolverLimits {
            max_iterations: 400,
            max_time_limit_s: 120.0,
            min_tolerance: 1e-10,
            max_tolerance: 1e-2,
            max_window: 50,
            min_step: 1e-10,
            max_qp_iterations: 1000,
            max_rounds: 20,
        }
    }
}

fn bad(msg: String) -> ApiError {
    ApiError::bad_request(msg)
}

/// `x` plainly (`120`, `0.01`) or, when very large or small, with an exponent (`1e-10`).
pub fn num(x: f64) -> String {
    if x == 0.0 || (1e-3..1e6).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

impl SolverLimits {
    /// Checks the fields of a client's settings object that bound the work of a solve (the
    /// planner checks the rest); `settings.FIELD: VALUE is outside ...`.
    pub fn check(&self, m: &Map<String, Value>) -> Result<(), ApiError> {
        let get = |k: &str| m.get(k).and_then(Value::as_f64);
        let int_in = |k: &str, lo: u64, hi: u64| match get(k) {
            Some(x) if !(x >= lo as f64 && x <= hi as f64) => Err(bad(format!(
                "settings.{k}: {x} is outside {lo}..={hi} (this server's limit)"
            ))),
            _ => Ok(()),
        };
        let real_in = |k: &str, lo: f64, hi: f64, open_lo: bool| match get(k) {
            Some(x) if !(x <= hi && (x > lo || (!open_lo && x == lo))) => {
                let l = if open_lo { "(" } else { "[" };
                Err(bad(format!(
                    "settings.{k}: {} is outside {l}{}, {}] (this server's limit)",
                    num(x),
                    num(lo),
                    num(hi)
                )))
            }
            _ => Ok(()),
        };
        let it = self.max_iterations as u64;
        int_in("max_iterations", 1, it)?;
        for k in ["time_limit_s", "deadline_s", "pause_s"] {
            real_in(k, 0.0, self.max_time_limit_s, true)?;
        }
        for k in ["tol_primal", "tol_dual", "tol_comp", "qp_tol"] {
            real_in(k, self.min_tolerance, self.max_tolerance, false)?;
        }
        let w = self.max_window as u64;
        int_in("near_optimal_window", 0, w)?;
        int_in("nonmonotone_window", 1, w)?;
        real_in("min_step", self.min_step, 1.0, false)?;
        int_in("qp_max_iterations", 1, self.max_qp_iterations)?;
        int_in("max_screen_rounds", 0, self.max_rounds)?;
        int_in("qp_refinement_steps", 0, self.max_rounds)?;
        int_in("second_order_correction_from", 0, it)?;
        int_in("safeguards_from", 0, it)?;
        if m.get("verbose") == Some(&Value::Bool(true)) {
            return Err(bad(
                "settings.verbose: not available through the server (it prints to the server's stderr)".into(),
            ));
        }
        Ok(())
    }
}

/// The fields of a terrain file by object path (`""` the top level, `tilts[]` each tilt).
const TERRAIN_FIELDS: [(&str, &[&str]); 5] = [
    (
        "",
        &[
            "name",
            "description",
            "start",
            "patches",
            "goal",
            "generator",
            "tilts",
        ],
    ),
    (
        "start",
        &[
            "left_patch",
            "right_patch",
            "feet",
            "com",
            "com_vel",
            "ang_mom",
            "swing",
        ],
    ),
    ("start.feet", &["left", "right"]),
    ("generator", &["kind", "seed", "steps", "slope_draw"]),
    ("tilts[]", &["kind", "angle"]),
];

/// The fields of a cycle problem (`lgrhp solve` format) the server accepts.
const PROBLEM_FIELDS: [(&str, &[&str]); 5] = [
    (
        "",
        &[
            "left_patch",
            "right_patch",
            "horizon",
            "state",
            "feet",
            "swing",
            "goal",
            "local_objective",
            "warm_start",
        ],
    ),
    (
        "local_objective",
        &[
            "com",
            "com_vel",
            "ang_mom",
            "landing",
            "durations",
            "slack",
            "phase_limits",
            "terminal_viability",
        ],
    ),
    ("warm_start", &["durations", "landings", "knots"]),
    (
        "warm_start.knots[]",
        &["com", "com_vel", "ang_mom", "forces"],
    ),
    ("warm_start.knots[].forces", &["left", "right"]),
];

/// The first field of `v` not in `fields` (by path), as `PATH: unknown field ...`.
fn unknown_fields(
    v: &Value,
    fields: &[(&str, &[&str])],
    extra_top: &[&str],
) -> Result<(), ApiError> {
    fn walk(
        v: &Value,
        path: &str,
        shown: &str,
        fields: &[(&str, &[&str])],
        extra_top: &[&str],
    ) -> Result<(), ApiError> {
        match v {
            Value::Object(m) => {
                let Some((_, known)) = fields.iter().find(|(p, _)| *p == path) else {
                    return Ok(());
                };
                for (k, x) in m {
                    let ok = known.contains(&k.as_str())
                        || (path.is_empty() && extra_top.contains(&k.as_str()));
                    let here = if shown.is_empty() {
                        k.clone()
                    } else {
                        format!("{shown}.{k}")
                    };
                    if !ok {
                        let head: String = k.chars().take(40).collect();
                        return Err(bad(format!(
                            "{}: unknown field `{head}` (known: {})",
                            if shown.is_empty() { "json" } else { shown },
                            known.join(", ")
                        )));
                    }
                    let sub = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    walk(x, &sub, &here, fields, extra_top)?;
                }
                Ok(())
            }
            Value::Array(a) => {
                for (i, x) in a.iter().enumerate() {
                    walk(
                        x,
                        &format!("{path}[]"),
                        &format!("{shown}[{i}]"),
                        fields,
                        extra_top,
                    )?;
                }
                Ok(())
            }
            _ => Ok(()),
        }
    }
    walk(v, "", "", fields, extra_top)
}

/// Unknown fields of a terrain file (`id`, which `GET /api/terrains/{id}` adds, is allowed).
pub fn terrain_fields(v: &Value) -> Result<(), ApiError> {
    unknown_fields(v, &TERRAIN_FIELDS, &["id"])
}

/// Unknown fields of a cycle problem.
pub fn problem_fields(v: &Value) -> Result<(), ApiError> {
    unknown_fields(v, &PROBLEM_FIELDS, &[])
}

/// `p` within the box |x|, |y| ≤ [`MAX_XY_M`], |z| ≤ [`MAX_Z_M`].
fn point_in_box(p: &[f64], field: &str) -> Result<(), ApiError> {
    let lim = [MAX_XY_M, MAX_XY_M, MAX_Z_M];
    for (i, (x, l)) in p.iter().zip(lim).enumerate() {
        if !(x.is_finite() && x.abs() <= l) {
            let axis = ["x", "y", "z"][i];
            return Err(bad(format!(
                "{field}: {axis} = {} m is outside ±{l} m (this server's limit)",
                num(*x)
            )));
        }
    }
    Ok(())
}

fn patch_in_box(p: &[Vec<f64>], field: &str) -> Result<(), ApiError> {
    for (i, v) in p.iter().enumerate() {
        point_in_box(v, &format!("{field}[{i}]"))?;
    }
    // a patch has 4 vertices (others are refused by the format's check); no quadratic work on
    // a hostile list
    if p.len() > 4 {
        return Ok(());
    }
    for a in p {
        for b in p {
            let d = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f64>()
                .sqrt();
            if d > MAX_PATCH_SPAN_M {
                return Err(bad(format!(
                    "{field}: the patch is {d:.1} m across, more than {MAX_PATCH_SPAN_M} m (this server's limit)"
                )));
            }
        }
    }
    Ok(())
}

fn vec_bounded(v: &[f64], lim: f64, field: &str, unit: &str) -> Result<(), ApiError> {
    match v.iter().find(|x| !(x.is_finite() && x.abs() <= lim)) {
        Some(x) => Err(bad(format!(
            "{field}: {} {unit} is outside ±{lim} {unit} (this server's limit)",
            num(*x)
        ))),
        None => Ok(()),
    }
}

/// Every point of a (format-valid) terrain in the box, patches at most [`MAX_PATCH_SPAN_M`]
/// across, the goal in the box, the start CoM where the feet can hold it.
pub fn terrain_bounds(file: &TerrainFile, t: &Terrain) -> Result<(), ApiError> {
    let s = &file.start;
    patch_in_box(&s.left_patch, "start.left_patch")?;
    patch_in_box(&s.right_patch, "start.right_patch")?;
    point_in_box(&s.feet.left, "start.feet.left")?;
    point_in_box(&s.feet.right, "start.feet.right")?;
    point_in_box(&s.com, "start.com")?;
    if let Some(v) = &s.com_vel {
        vec_bounded(v, MAX_START_VEL, "start.com_vel", "m/s")?;
    }
    if let Some(v) = &s.ang_mom {
        vec_bounded(v, MAX_START_ANG_MOM, "start.ang_mom", "kg m²/s")?;
    }
    for (k, p) in file.patches.iter().enumerate() {
        patch_in_box(p, &format!("patches[{k}]"))?;
    }
    for (x, field) in file.goal.iter().zip(["goal[0]", "goal[1]"]) {
        if !(x.is_finite() && x.abs() <= MAX_XY_M) {
            return Err(bad(format!(
                "{field}: {} m is outside ±{MAX_XY_M} m (this server's limit)",
                num(*x)
            )));
        }
    }
    start_com(t)
}

/// The start CoM inside both feet's kinematic sets and CoM-height band (formulation 2), as
/// every knot of a plan must be.
pub fn start_com(t: &Terrain) -> Result<(), ApiError> {
    let model = KinematicModel::talos();
    for (foot, pos, patch, name) in [
        (Foot::Left, &t.foot_left, &t.left_start, "left"),
        (Foot::Right, &t.foot_right, &t.right_start, "right"),
    ] {
        let rel = patch.to_local(&(t.com - pos));
        let out = model.com_polytope(foot).violation(&[rel.x, rel.y, rel.z]);
        if out > START_COM_TOL_M {
            return Err(bad(format!(
                "start.com: ({}, {}, {}) is {out:.3} m outside the reach of the {name} foot (the kinematic set of formulation 2)",
                t.com.x, t.com.y, t.com.z
            )));
        }
        if !(COM_HEIGHT_MIN - START_COM_TOL_M..=COM_HEIGHT_MAX + START_COM_TOL_M).contains(&rel.z) {
            return Err(bad(format!(
                "start.com: {:.3} m above the {name} foot, outside {COM_HEIGHT_MIN}..={COM_HEIGHT_MAX} m",
                rel.z
            )));
        }
    }
    Ok(())
}

/// Every point of a cycle problem in the box and its patches at most [`MAX_PATCH_SPAN_M`] across.
pub fn problem_bounds(p: &CycleProblemJson) -> Result<(), ApiError> {
    patch_in_box(&p.left_patch, "left_patch")?;
    patch_in_box(&p.right_patch, "right_patch")?;
    for (k, h) in p.horizon.iter().enumerate() {
        patch_in_box(h, &format!("horizon[{k}]"))?;
    }
    if let Some(g) = &p.goal {
        point_in_box(&[g[0], g[1], 0.0], "goal")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn workspace() -> std::path::PathBuf {
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
    }

    /// Every shipped terrain passes (no unknown field, in the box, a start the feet hold).
    #[test]
    fn shipped_terrains_pass() {
        let mut n = 0;
        let mut dirs = vec![workspace().join("terrains")];
        while let Some(d) = dirs.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    dirs.push(p);
                } else if p.extension().is_some_and(|x| x == "json") {
                    let text = std::fs::read_to_string(&p).unwrap();
                    let v: Value = serde_json::from_str(&text).unwrap();
                    let Ok(f) = TerrainFile::from_json(&text) else {
                        continue; // a manifest, not a terrain
                    };
                    terrain_fields(&v).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    let t = f.validate().unwrap();
                    terrain_bounds(&f, &t).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
                    n += 1;
                }
            }
        }
        assert!(n >= 40, "{n} terrains");
        for kind in [
            lgrhp_terrain::GeneratorKind::Moderate,
            lgrhp_terrain::GeneratorKind::LargeSlope,
            lgrhp_terrain::GeneratorKind::Flat,
        ] {
            let f = lgrhp_terrain::generate_file(kind, 3, 400);
            terrain_bounds(&f, &f.validate().unwrap()).unwrap();
        }
    }

    /// The problem field list covers every field the format writes.
    #[test]
    fn problem_fields_cover_the_format() {
        for name in [
            "seed0_n1.problem.json",
            "seed0_n2.problem.json",
            "lg-rhp-cs1-34-cycle10.problem.json",
        ] {
            let text = std::fs::read_to_string(workspace().join("examples").join(name)).unwrap();
            let p: CycleProblemJson = serde_json::from_str(&text).unwrap();
            problem_fields(&serde_json::to_value(&p).unwrap()).unwrap();
            problem_bounds(&p).unwrap();
        }
    }
}
