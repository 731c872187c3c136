//! The JSON terrain file: a start state on two start patches, the landing patch of every step, a goal.
//!
//! ```json
//! {
//!   "name": "moderate-seed-1",
//!   "description": "optional free text",
//!   "start": {
//!     "left_patch": [[0.2, 1.0, 0.0], [-0.2, 1.0, 0.0], [-0.2, 0.0, 0.0], [0.2, 0.0, 0.0]],
//!     "right_patch": [[0.2, 0.0, 0.0], [-0.2, 0.0, 0.0], [-0.2, -1.0, 0.0], [0.2, -1.0, 0.0]],
//!     "feet": {"left": [0.0, 0.1, 0.0], "right": [0.0, -0.1, 0.0]},
//!     "com": [0.0, 0.0, 0.75],
//!     "com_vel": [0.0, 0.0, 0.0],
//!     "ang_mom": [0.0, 0.0, 0.0],
//!     "swing": "left"
//!   },
//!   "patches": [[[0.775, 1.0, 0.04], [0.2, 1.0, 0.04], [0.2, 0.0, -0.04], [0.775, 0.0, -0.04]]],
//!   "goal": [30.0, 0.0],
//!   "generator": {"kind": "moderate", "seed": 1, "steps": 40},
//!   "tilts": [{"kind": "X_positive", "angle": 0.08}]
//! }
//! ```
//!
//! * Every patch is 4 vertices `[x, y, z]` in the order p1 (x+,y+), p2 (x−,y+), p3 (x−,y−), p4 (x+,y−):
//!   counter-clockwise seen from above, starting at the front-left corner (formulation 3.1, and the crate
//!   docs). Each must be a valid [`Patch`]: planar, non-degenerate, strictly convex, normal up.
//! * `patches[k]` is contact patch `k`, the landing patch of step `k`, in stepping order. The foot named
//!   by `start.swing` swings first and the feet alternate, so with `"swing": "left"` the even `k` are
//!   left-foot patches.
//! * `start.feet.left` / `.right` are the contact points of the feet; each must lie on its start patch
//!   (within [`FOOT_ON_PATCH_TOL`] of its plane and inside its edges).
//! * `start.com_vel` and `start.ang_mom` default to zero.
//! * `goal` is the `(x, y)` goal of the planner.
//! * `description`, `generator` (how the file was made: [`GeneratorJson`]) and `tilts` (kind and angle of
//!   each contact patch, as the generator drew them: [`TiltJson`]) are optional and informational; their
//!   kinds are checked, nothing else about them.
//! * Unknown fields are allowed and ignored.
//!
//! The JSON Schema of the format is `schemas/terrain.schema.json` at the workspace root.
//!
//! [`TerrainFile`] is the file as written (raw numbers, so that validation rather than serde reports
//! wrong shapes, naming the field); [`TerrainFile::validate`] checks it and gives a [`Terrain`].

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::{Patch, TiltKind, Vector3};

pub use crate::suite::{load_terrains, Manifest, Split};

/// How far (m) a start foot may be off the plane of its start patch, or outside its edges.
pub const FOOT_ON_PATCH_TOL: f64 = 1e-6;

/// The terrain file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TerrainFile {
    /// A non-empty name.
    pub name: String,
    /// Free text for a user opening the file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// The start state and the patches under the feet.
    pub start: StartJson,
    /// Contact patch `k`, the landing patch of step `k`: 4 vertices `[x, y, z]` each.
    pub patches: Vec<Vec<Vec<f64>>>,
    /// The goal `(x, y)`.
    pub goal: Vec<f64>,
    /// How the terrain was generated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<GeneratorJson>,
    /// The tilt of each contact patch (informational).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tilts: Option<Vec<TiltJson>>,
}

/// The start state of a terrain file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartJson {
    /// The patch under the left foot.
    pub left_patch: Vec<Vec<f64>>,
    /// The patch under the right foot.
    pub right_patch: Vec<Vec<f64>>,
    /// The contact points of the feet.
    pub feet: StartFeetJson,
    /// The centre of mass.
    pub com: Vec<f64>,
    /// The centre-of-mass velocity (default zero).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub com_vel: Option<Vec<f64>>,
    /// The angular momentum about the centre of mass (default zero).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ang_mom: Option<Vec<f64>>,
    /// The foot that swings first: `"left"` or `"right"`.
    pub swing: String,
}

/// The contact points of the feet at the start.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StartFeetJson {
    /// Left foot `[x, y, z]`, on `start.left_patch`.
    pub left: Vec<f64>,
    /// Right foot `[x, y, z]`, on `start.right_patch`.
    pub right: Vec<f64>,
}

/// How a terrain was generated (`lgrhp terrain generate`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct GeneratorJson {
    /// `"moderate"`, `"large-slope"` or `"flat"` ([`crate::suite::GeneratorKind`]).
    pub kind: String,
    /// The seed.
    pub seed: u64,
    /// The number of contact patches generated.
    pub steps: usize,
    /// Large-slope terrains: the draw of the slope, when not the seed's first
    /// ([`crate::generate::large_slope_at`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slope_draw: Option<usize>,
}

/// The tilt of one contact patch, as the generator drew it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TiltJson {
    /// `"flat"`, `"X_positive"`, `"X_negative"`, `"Y_positive"` or `"Y_negative"` (the authors' names).
    pub kind: String,
    /// The tilt angle (rad).
    pub angle: f64,
}

impl TiltJson {
    /// The authors' name of a tilt kind: `"flat"`, `"X_positive"`, `"X_negative"`, `"Y_positive"`,
    /// `"Y_negative"`.
    pub fn kind_name(kind: TiltKind) -> &'static str {
        match kind {
            TiltKind::Flat => "flat",
            TiltKind::XPositive => "X_positive",
            TiltKind::XNegative => "X_negative",
            TiltKind::YPositive => "Y_positive",
            TiltKind::YNegative => "Y_negative",
        }
    }

    /// The tilt kind of an authors' name (the inverse of [`TiltJson::kind_name`]).
    pub fn parse_kind(name: &str) -> Option<TiltKind> {
        [TiltKind::Flat]
            .into_iter()
            .chain(TiltKind::TILTED)
            .find(|&k| TiltJson::kind_name(k) == name)
    }
}

/// What is wrong with a terrain file: the field (`"patches[3]"`, `"start.feet.left"`, `"goal"`, `"json"`
/// for a file that is not JSON, ...) and what is wrong with it, in one line.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct TerrainFileError {
    /// The field, as a path into the file.
    pub field: String,
    /// What is wrong, in words.
    pub message: String,
}

impl TerrainFileError {
    /// An error about `field`.
    pub fn new(field: impl Into<String>, message: impl Into<String>) -> TerrainFileError {
        TerrainFileError {
            field: field.into(),
            message: message.into(),
        }
    }

    /// The same error with `prefix: ` before the field (for example the file it came from).
    pub fn in_source(self, prefix: &str) -> TerrainFileError {
        TerrainFileError {
            field: format!("{prefix}: {}", self.field),
            message: self.message,
        }
    }
}

/// A validated terrain.
#[derive(Clone, Debug, PartialEq)]
pub struct Terrain {
    /// The name of the terrain.
    pub name: String,
    /// The patch under the left foot at the start.
    pub left_start: Patch,
    /// The patch under the right foot at the start.
    pub right_start: Patch,
    /// Contact patch `k` = the landing patch of step `k`.
    pub patches: Vec<Patch>,
    /// The left foot's contact point at the start (on `left_start`).
    pub foot_left: Vector3<f64>,
    /// The right foot's contact point at the start (on `right_start`).
    pub foot_right: Vector3<f64>,
    /// The centre of mass at the start.
    pub com: Vector3<f64>,
    /// The centre-of-mass velocity at the start.
    pub com_vel: Vector3<f64>,
    /// The angular momentum at the start.
    pub ang_mom: Vector3<f64>,
    /// Whether the left foot swings first.
    pub first_swing_left: bool,
    /// The goal `(x, y)`.
    pub goal: [f64; 2],
}

/// The line and column of a serde_json error, with the NaN / Infinity hint if it may apply.
fn json_error(e: &serde_json::Error, text: &str) -> TerrainFileError {
    let not_json = ["NaN", "nan", "Infinity", "infinity", "inf", "Inf"];
    let hint = if text
        .split(|c: char| !c.is_ascii_alphanumeric())
        .any(|w| not_json.contains(&w))
    {
        " (NaN and Infinity are not JSON numbers: every number must be finite)"
    } else {
        ""
    };
    // serde_json's message already ends with "at line L column C".
    TerrainFileError::new("json", format!("invalid JSON: {e}{hint}"))
}

/// What kind of JSON value this is, in words (for error messages).
pub fn kind_of(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// Walks the JSON value along the structure of [`TerrainFile`] and names the first field that serde
/// could not read (missing, or of the wrong type).
fn find_shape_error(v: &Value) -> Option<TerrainFileError> {
    shape::walk(v).err()
}

/// The walk of [`find_shape_error`], one function per object of the file.
mod shape {
    use super::{kind_of, TerrainFileError};
    use serde_json::Value;

    fn obj<'a>(
        v: &'a Value,
        path: &str,
    ) -> Result<&'a serde_json::Map<String, Value>, TerrainFileError> {
        v.as_object().ok_or_else(|| {
            TerrainFileError::new(
                if path.is_empty() { "json" } else { path },
                format!("must be an object, got {}", kind_of(v)),
            )
        })
    }
    fn join(path: &str, key: &str) -> String {
        if path.is_empty() {
            key.to_string()
        } else {
            format!("{path}.{key}")
        }
    }
    fn field<'a>(
        m: &'a serde_json::Map<String, Value>,
        path: &str,
        key: &str,
        required: bool,
    ) -> Result<Option<&'a Value>, TerrainFileError> {
        match m.get(key) {
            None if required => Err(TerrainFileError::new(
                join(path, key),
                "missing (a required field)",
            )),
            Some(Value::Null) if !required => Ok(None),
            v => Ok(v),
        }
    }
    fn numbers(v: &Value, path: &str) -> Result<(), TerrainFileError> {
        let a = v.as_array().ok_or_else(|| {
            TerrainFileError::new(
                path,
                format!("must be an array of numbers, got {}", kind_of(v)),
            )
        })?;
        for (i, x) in a.iter().enumerate() {
            if !x.is_number() {
                return Err(TerrainFileError::new(
                    format!("{path}[{i}]"),
                    format!("must be a number, got {}", kind_of(x)),
                ));
            }
        }
        Ok(())
    }
    fn patch(v: &Value, path: &str) -> Result<(), TerrainFileError> {
        let a = v.as_array().ok_or_else(|| {
            TerrainFileError::new(
                path,
                format!(
                    "a patch must be an array of 4 vertices [x, y, z], got {}",
                    kind_of(v)
                ),
            )
        })?;
        for (i, x) in a.iter().enumerate() {
            numbers(x, &format!("{path}[{i}]"))?;
        }
        Ok(())
    }
    fn string(v: &Value, path: &str) -> Result<(), TerrainFileError> {
        if v.is_string() {
            Ok(())
        } else {
            Err(TerrainFileError::new(
                path,
                format!("must be a string, got {}", kind_of(v)),
            ))
        }
    }
    fn unsigned(v: &Value, path: &str) -> Result<(), TerrainFileError> {
        if v.is_u64() {
            Ok(())
        } else {
            Err(TerrainFileError::new(
                path,
                format!("must be a non-negative integer, got {v}"),
            ))
        }
    }

    pub(super) fn walk(v: &Value) -> Result<(), TerrainFileError> {
        let top = obj(v, "")?;
        string(
            field(top, "", "name", true)?.unwrap_or(&Value::Null),
            "name",
        )?;
        if let Some(d) = field(top, "", "description", false)? {
            string(d, "description")?;
        }
        walk_start(field(top, "", "start", true)?.unwrap_or(&Value::Null))?;
        let patches = field(top, "", "patches", true)?.unwrap_or(&Value::Null);
        let list = patches.as_array().ok_or_else(|| {
            TerrainFileError::new(
                "patches",
                format!("must be an array of patches, got {}", kind_of(patches)),
            )
        })?;
        for (k, p) in list.iter().enumerate() {
            patch(p, &format!("patches[{k}]"))?;
        }
        numbers(
            field(top, "", "goal", true)?.unwrap_or(&Value::Null),
            "goal",
        )?;
        if let Some(g) = field(top, "", "generator", false)? {
            walk_generator(g)?;
        }
        if let Some(t) = field(top, "", "tilts", false)? {
            walk_tilts(t)?;
        }
        Ok(())
    }

    fn walk_start(v: &Value) -> Result<(), TerrainFileError> {
        let start = obj(v, "start")?;
        for key in ["left_patch", "right_patch"] {
            let p = field(start, "start", key, true)?.unwrap_or(&Value::Null);
            patch(p, &join("start", key))?;
        }
        let feet = obj(
            field(start, "start", "feet", true)?.unwrap_or(&Value::Null),
            "start.feet",
        )?;
        for key in ["left", "right"] {
            let f = field(feet, "start.feet", key, true)?.unwrap_or(&Value::Null);
            numbers(f, &join("start.feet", key))?;
        }
        for (key, required) in [("com", true), ("com_vel", false), ("ang_mom", false)] {
            if let Some(x) = field(start, "start", key, required)? {
                numbers(x, &join("start", key))?;
            }
        }
        string(
            field(start, "start", "swing", true)?.unwrap_or(&Value::Null),
            "start.swing",
        )
    }

    fn walk_generator(v: &Value) -> Result<(), TerrainFileError> {
        let g = obj(v, "generator")?;
        string(
            field(g, "generator", "kind", true)?.unwrap_or(&Value::Null),
            "generator.kind",
        )?;
        for key in ["seed", "steps"] {
            unsigned(
                field(g, "generator", key, true)?.unwrap_or(&Value::Null),
                &join("generator", key),
            )?;
        }
        if let Some(d) = field(g, "generator", "slope_draw", false)? {
            unsigned(d, "generator.slope_draw")?;
        }
        Ok(())
    }

    fn walk_tilts(v: &Value) -> Result<(), TerrainFileError> {
        let list = v.as_array().ok_or_else(|| {
            TerrainFileError::new("tilts", format!("must be an array, got {}", kind_of(v)))
        })?;
        for (k, t) in list.iter().enumerate() {
            let path = format!("tilts[{k}]");
            let t = obj(t, &path)?;
            string(
                field(t, &path, "kind", true)?.unwrap_or(&Value::Null),
                &join(&path, "kind"),
            )?;
            let a = field(t, &path, "angle", true)?.unwrap_or(&Value::Null);
            if !a.is_number() {
                return Err(TerrainFileError::new(
                    join(&path, "angle"),
                    format!("must be a number, got {}", kind_of(a)),
                ));
            }
        }
        Ok(())
    }
}

/// `x` as a 3-vector, or an error naming `field`.
fn vec3(x: &[f64], field: &str, what: &str) -> Result<Vector3<f64>, TerrainFileError> {
    if x.len() != 3 {
        return Err(TerrainFileError::new(
            field,
            format!("has {} coordinates, needs 3 ({what} [x, y, z])", x.len()),
        ));
    }
    finite(x, field)?;
    Ok(Vector3::new(x[0], x[1], x[2]))
}

fn finite(x: &[f64], field: &str) -> Result<(), TerrainFileError> {
    match x.iter().position(|c| !c.is_finite()) {
        Some(i) => Err(TerrainFileError::new(
            field,
            format!("number {i} is {} (every number must be finite)", x[i]),
        )),
        None => Ok(()),
    }
}

/// Validates one patch: 4 vertices of 3 finite numbers each, then [`Patch::new`].
fn patch(vertices: &[Vec<f64>], field: &str) -> Result<Patch, TerrainFileError> {
    if vertices.len() != 4 {
        return Err(TerrainFileError::new(
            field,
            format!(
                "has {} vertices, needs 4 (p1 (x+,y+), p2 (x-,y+), p3 (x-,y-), p4 (x+,y-))",
                vertices.len()
            ),
        ));
    }
    let mut v = [[0.0; 3]; 4];
    for (i, (dst, src)) in v.iter_mut().zip(vertices).enumerate() {
        let p = vec3(src, &format!("{field}[{i}]"), &format!("vertex p{}", i + 1))?;
        *dst = [p.x, p.y, p.z];
    }
    Patch::new(v).map_err(|e| TerrainFileError::new(field, e.to_string()))
}

/// Checks that a start foot lies on its start patch.
fn foot_on(
    foot: &Vector3<f64>,
    patch: &Patch,
    field: &str,
    patch_field: &str,
) -> Result<(), TerrainFileError> {
    let plane = (patch.normal().dot(foot) - patch.plane_offset()).abs();
    if plane > FOOT_ON_PATCH_TOL {
        return Err(TerrainFileError::new(
            field,
            format!(
                "the foot ({}, {}, {}) is not on {patch_field}: it lies {plane:.3e} m off the patch's plane (tolerance {FOOT_ON_PATCH_TOL:e} m)",
                foot.x, foot.y, foot.z
            ),
        ));
    }
    let outside = patch
        .edge_halfspaces()
        .iter()
        .map(|(a, b)| a.dot(foot) - b)
        .fold(f64::NEG_INFINITY, f64::max);
    if outside > FOOT_ON_PATCH_TOL {
        return Err(TerrainFileError::new(
            field,
            format!(
                "the foot ({}, {}, {}) is not on {patch_field}: it lies {outside:.3e} m outside the patch's edges",
                foot.x, foot.y, foot.z
            ),
        ));
    }
    Ok(())
}

/// Whether one line of pretty-printed JSON (trimmed, without its trailing comma) is a scalar array item
/// (`in_object == false`) or an object member with a scalar value (`"key": 1.0`).
fn is_scalar_item(item: &str, in_object: bool) -> bool {
    let text = if in_object {
        format!("{{{item}}}")
    } else {
        item.to_string()
    };
    match serde_json::from_str::<Value>(&text) {
        Ok(Value::Object(m)) if in_object => {
            m.len() == 1 && m.values().all(|v| !v.is_array() && !v.is_object())
        }
        Ok(v) => !in_object && !v.is_array() && !v.is_object(),
        Err(_) => false,
    }
}

/// The text of a pretty-printed JSON document with every innermost array or object of scalars on one
/// line (`[0.2, 1.0, 0.0]` rather than five lines, `{"kind": "X_positive", "angle": 0.1}`).
pub(crate) fn compact_number_arrays(pretty: &str) -> String {
    let lines: Vec<&str> = pretty.lines().collect();
    let mut out = String::with_capacity(pretty.len());
    let mut i = 0;
    while i < lines.len() {
        let line = lines[i];
        let close = if line.ends_with('[') {
            Some(']')
        } else if line.ends_with('{') {
            Some('}')
        } else {
            None
        };
        if let Some(close) = close {
            let in_object = close == '}';
            let mut j = i + 1;
            let mut items = Vec::new();
            while j < lines.len() {
                let t = lines[j].trim();
                let item = t.strip_suffix(',').unwrap_or(t);
                if !is_scalar_item(item, in_object) {
                    break;
                }
                items.push(item);
                j += 1;
            }
            if j < lines.len() && !items.is_empty() {
                let t = lines[j].trim();
                if t.starts_with(close) && t.len() <= 2 {
                    out.push_str(line);
                    out.push_str(&items.join(", "));
                    out.push_str(t);
                    out.push('\n');
                    i = j + 1;
                    continue;
                }
            }
        }
        out.push_str(line);
        out.push('\n');
        i += 1;
    }
    if out.ends_with('\n') {
        out.pop();
    }
    out
}

impl TerrainFile {
    /// Parses a terrain file. A file that is not JSON gives field `"json"` with the line and column (and a
    /// hint when it contains NaN or Infinity, which JSON has no words for); a missing field or one of the
    /// wrong type gives that field. Does not validate: see [`TerrainFile::validate`].
    ///
    /// Numbers are read correctly rounded (the workspace enables serde_json's `float_roundtrip`), so a
    /// file written by [`TerrainFile::to_json_pretty`] reads back bit for bit.
    pub fn from_json(text: &str) -> Result<TerrainFile, TerrainFileError> {
        match serde_json::from_str::<TerrainFile>(text) {
            Ok(f) => Ok(f),
            Err(e) if e.is_data() => {
                // Name the field: serde_json does not give its path.
                let at = format!(" (at line {} column {})", e.line(), e.column());
                match serde_json::from_str::<Value>(text) {
                    Ok(v) => match find_shape_error(&v) {
                        Some(mut err) => {
                            err.message.push_str(&at);
                            Err(err)
                        }
                        None => Err(json_error(&e, text)),
                    },
                    Err(_) => Err(json_error(&e, text)),
                }
            }
            Err(e) => Err(json_error(&e, text)),
        }
    }

    /// Reads and parses a terrain file (not validated). An unreadable file gives field `"file"` and a
    /// message naming the path.
    pub fn read(path: &Path) -> Result<TerrainFile, TerrainFileError> {
        let text = std::fs::read_to_string(path).map_err(|e| {
            TerrainFileError::new("file", format!("cannot read {}: {e}", path.display()))
        })?;
        TerrainFile::from_json(&text)
    }

    /// Writes [`TerrainFile::to_json_pretty`] and a newline to `path`.
    pub fn write(&self, path: &Path) -> Result<(), TerrainFileError> {
        std::fs::write(path, self.to_json_pretty() + "\n").map_err(|e| {
            TerrainFileError::new("file", format!("cannot write {}: {e}", path.display()))
        })
    }

    /// Checks the file (module docs) and gives the terrain. The first problem found is reported, naming its
    /// field, in this order: `name`, `start.left_patch`, `start.right_patch`, `start.feet.left`,
    /// `start.feet.right`, `start.com`, `start.com_vel`, `start.ang_mom`, `start.swing`, `patches`,
    /// `goal`, `generator`, `tilts`.
    pub fn validate(&self) -> Result<Terrain, TerrainFileError> {
        if self.name.trim().is_empty() {
            return Err(TerrainFileError::new("name", "must not be empty"));
        }
        let s = &self.start;
        let left_start = patch(&s.left_patch, "start.left_patch")?;
        let right_start = patch(&s.right_patch, "start.right_patch")?;
        let foot_left = vec3(&s.feet.left, "start.feet.left", "a point")?;
        foot_on(
            &foot_left,
            &left_start,
            "start.feet.left",
            "start.left_patch",
        )?;
        let foot_right = vec3(&s.feet.right, "start.feet.right", "a point")?;
        foot_on(
            &foot_right,
            &right_start,
            "start.feet.right",
            "start.right_patch",
        )?;
        let com = vec3(&s.com, "start.com", "a point")?;
        let zero_or = |v: &Option<Vec<f64>>, field: &str| match v {
            Some(v) => vec3(v, field, "a vector"),
            None => Ok(Vector3::zeros()),
        };
        let com_vel = zero_or(&s.com_vel, "start.com_vel")?;
        let ang_mom = zero_or(&s.ang_mom, "start.ang_mom")?;
        let first_swing_left = match s.swing.as_str() {
            "left" => true,
            "right" => false,
            other => {
                return Err(TerrainFileError::new(
                    "start.swing",
                    format!("must be \"left\" or \"right\", got \"{other}\""),
                ))
            }
        };
        if self.patches.is_empty() {
            return Err(TerrainFileError::new(
                "patches",
                "has no contact patches (needs at least 1)",
            ));
        }
        let patches = self
            .patches
            .iter()
            .enumerate()
            .map(|(k, p)| patch(p, &format!("patches[{k}]")))
            .collect::<Result<Vec<_>, _>>()?;
        if self.goal.len() != 2 {
            return Err(TerrainFileError::new(
                "goal",
                format!("has {} numbers, needs 2 ([x, y])", self.goal.len()),
            ));
        }
        finite(&self.goal, "goal")?;
        if let Some(g) = &self.generator {
            if g.kind.parse::<crate::suite::GeneratorKind>().is_err() {
                return Err(TerrainFileError::new(
                    "generator.kind",
                    format!(
                        "unknown generator \"{}\": expected \"moderate\", \"large-slope\" or \"flat\"",
                        g.kind
                    ),
                ));
            }
        }
        if let Some(tilts) = &self.tilts {
            for (k, t) in tilts.iter().enumerate() {
                if TiltJson::parse_kind(&t.kind).is_none() {
                    return Err(TerrainFileError::new(
                        format!("tilts[{k}].kind"),
                        format!(
                            "unknown tilt kind \"{}\": expected \"flat\", \"X_positive\", \"X_negative\", \"Y_positive\" or \"Y_negative\"",
                            t.kind
                        ),
                    ));
                }
                if !t.angle.is_finite() {
                    return Err(TerrainFileError::new(
                        format!("tilts[{k}].angle"),
                        format!("is {} (every number must be finite)", t.angle),
                    ));
                }
            }
        }
        Ok(Terrain {
            name: self.name.clone(),
            left_start,
            right_start,
            patches,
            foot_left,
            foot_right,
            com,
            com_vel,
            ang_mom,
            first_swing_left,
            goal: [self.goal[0], self.goal[1]],
        })
    }

    /// The file as indented JSON, each vertex (and every other array of numbers) on one line, no final
    /// newline. Numbers are written in the shortest form that reads back bit for bit.
    pub fn to_json_pretty(&self) -> String {
        // Serialising plain structs of strings, numbers and vectors cannot fail; a non-finite number is
        // written as null by serde_json (and then rejected on reading).
        let pretty = serde_json::to_string_pretty(self).unwrap_or_default();
        compact_number_arrays(&pretty)
    }
}

fn vecs(p: &Patch) -> Vec<Vec<f64>> {
    p.vertices_array().iter().map(|v| v.to_vec()).collect()
}

fn vec_of(v: &Vector3<f64>) -> Vec<f64> {
    vec![v.x, v.y, v.z]
}

impl Terrain {
    /// The terrain as a file (without description, generator or tilts); `to_file().validate()` gives
    /// back `self`.
    pub fn to_file(&self) -> TerrainFile {
        TerrainFile {
            name: self.name.clone(),
            description: None,
            start: StartJson {
                left_patch: vecs(&self.left_start),
                right_patch: vecs(&self.right_start),
                feet: StartFeetJson {
                    left: vec_of(&self.foot_left),
                    right: vec_of(&self.foot_right),
                },
                com: vec_of(&self.com),
                com_vel: Some(vec_of(&self.com_vel)),
                ang_mom: Some(vec_of(&self.ang_mom)),
                swing: if self.first_swing_left {
                    "left"
                } else {
                    "right"
                }
                .to_string(),
            },
            patches: self.patches.iter().map(vecs).collect(),
            goal: self.goal.to_vec(),
            generator: None,
            tilts: None,
        }
    }

    /// Number of patches an episode of `cycles` cycles with a `lookahead`-step horizon needs: cycle `r`
    /// plans on contact patches `r … r + lookahead − 1`, so `cycles + lookahead − 1` (0 for no cycles; a
    /// lookahead of 0 counts as 1).
    pub fn patches_needed(cycles: usize, lookahead: usize) -> usize {
        if cycles == 0 {
            0
        } else {
            cycles + lookahead.max(1) - 1
        }
    }

    /// Error (field `"patches"`) unless the terrain has at least `cycles + lookahead - 1` contact patches
    /// (what an episode of `cycles` cycles with an n-step horizon needs); the message says how many it has
    /// and needs.
    pub fn require_patches(&self, cycles: usize, lookahead: usize) -> Result<(), TerrainFileError> {
        let needed = Terrain::patches_needed(cycles, lookahead);
        if self.patches.len() < needed {
            return Err(TerrainFileError::new(
                "patches",
                format!(
                    "terrain \"{}\" has {} contact patches, but {cycles} cycles with a {lookahead}-step horizon need {needed} (cycles + lookahead - 1)",
                    self.name,
                    self.patches.len()
                ),
            ));
        }
        Ok(())
    }

    /// The largest slope (rad) of all patches, start patches included.
    pub fn max_slope(&self) -> f64 {
        self.patches
            .iter()
            .chain([&self.left_start, &self.right_start])
            .map(Patch::slope)
            .fold(0.0, f64::max)
    }

    /// The landing patches of the `n` steps planned at cycle `r`: contact patches `r … r+n−1`, or `None`
    /// if the terrain is too short.
    pub fn horizon(&self, r: usize, n: usize) -> Option<&[Patch]> {
        self.patches.get(r..r.checked_add(n)?)
    }
}
