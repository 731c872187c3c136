//! Terrain geometry: tilted rectangular contact patches, their frames, half-spaces and on-surface coordinates.
//!
//! A contact patch is a planar convex quadrilateral on which a foot may land (formulation, section 3).
//!
//! # Vertex order
//!
//! The four vertices are stored as `p1, p2, p3, p4`. For the axis-aligned patches of the terrain generator
//! (seen from above, with `x` forward and `y` to the left):
//!
//! ```text
//!        y
//!        ^
//!   p2 (x-,y+) ------ p1 (x+,y+)
//!        |               |
//!   p3 (x-,y-) ------ p4 (x+,y-)   --> x
//! ```
//!
//! that is counter-clockwise seen from above, starting at the front-left corner. [`Patch::new`] accepts any
//! planar, strictly convex quadrilateral given counter-clockwise seen from above, whose normal is not too
//! steep.
//!
//! # Frame
//!
//! With `unit(v) = v / |v|`:
//!
//! * `t_x = unit(p1 - p2)` (the "forward" edge direction),
//! * `n = unit(t_x × unit(p2 - p3))`, required to point up (`n_z > 0.1`),
//! * `t_y = n × t_x`, which equals `unit(p2 - p3)` when the corner at `p2` is a right angle and is otherwise
//!   that direction made exactly orthogonal to `t_x`.
//!
//! The orientation of the surface is `R = [t_x  t_y  n]` (columns), so a world vector `v` has surface
//! coordinates `Rᵀ v`. The slope of the patch is the angle between `n` and `+z`.
//!
//! # Tilted patches (formulation 3.2)
//!
//! [`tilted_patch`] moves the vertices of a flat rectangle `[x_min, x_max] × [y_min, y_max]` vertically,
//! keeping its centre at `z = 0` and its footprint unchanged. With `L = x_max - x_min`, `W = y_max - y_min`:
//!
//! | kind | z offsets of (p1, p2, p3, p4) | δ | t_x | t_y | n |
//! |---|---|---|---|---|---|
//! | `XPositive` | (+δ, +δ, −δ, −δ) | (W/2) tan θ | (1, 0, 0) | (0, cos θ, sin θ) | (0, −sin θ, cos θ) |
//! | `XNegative` | (−δ, −δ, +δ, +δ) | (W/2) tan θ | (1, 0, 0) | (0, cos θ, −sin θ) | (0, sin θ, cos θ) |
//! | `YPositive` | (−δ, +δ, +δ, −δ) | (L/2) tan θ | (cos θ, 0, −sin θ) | (0, 1, 0) | (sin θ, 0, cos θ) |
//! | `YNegative` | (+δ, −δ, −δ, +δ) | (L/2) tan θ | (cos θ, 0, sin θ) | (0, 1, 0) | (−sin θ, 0, cos θ) |
//!
//! so the slope is exactly θ. `Flat` leaves all four heights at 0.
//!
//! # Half-spaces (formulation 3.4)
//!
//! A point `x` lies on the patch iff it is in the plane, `n · x = e` with `e = n · p1`, and inside the four
//! edges. Edge `i` runs from `p_i` to `p_{i+1}` (indices mod 4); its outward in-plane normal is
//! `a_i = unit((p_{i+1} - p_i) × n)` and the edge half-space is `a_i · x ≤ b_i` with `b_i = a_i · p_i`.
//! Any planes through the edges give the same set once combined with the plane equality; these are the
//! ones perpendicular to the patch ([`Patch::edge_halfspaces`], [`Patch::halfspace_vector`]).
//!
//! # On-surface coordinates (formulation 5.3)
//!
//! A point of the plane is written `p = p3 + α1 r1 + α2 r2` with `r1 = p1 - p2` and `r2 = p2 - p3`, so that
//! `p3 ↦ (0, 0)`, `p2 ↦ (0, 1)`, `p1 ↦ (1, 1)` and, for a parallelogram, `p4 ↦ (1, 0)`. The coordinates are
//! the least-squares solution of that 3×2 system (exact for points of the plane); for the rectangles of
//! the generator `r1 ⟂ r2`, hence `α1 = (p - p3)·r1/|r1|²` and `α2 = (p - p3)·r2/|r2|²`.
//!
//! # Foot
//!
//! A foot is a `0.22 m × 0.12 m` rectangle centred on its contact point `p` and aligned with the frame of
//! the patch it stands on; its corners are `p ± 0.11 t_x ± 0.06 t_y` (formulation 1.1).
//!
//! # Terrains, files and suites
//!
//! [`generate`] builds terrains (the flat start patches and a row of contact patches) from a seed;
//! [`file`](mod@file) is the JSON terrain file ([`TerrainFile`], validated into a [`Terrain`]); [`suite`] turns
//! generators into files ([`generate_file`]), reads suites of seeds ([`Manifest`]) and loads terrains from
//! files, directories, globs and manifests ([`load_terrains`]).

use std::fmt;
use std::str::FromStr;

pub use nalgebra::{Matrix3, Vector3};

/// Maximum distance (m) of `p4` from the plane through `p1`, `p2`, `p3` for a patch to count as planar.
pub const PLANARITY_TOL: f64 = 1e-6;
/// Minimum length (m) of every patch edge.
pub const MIN_EDGE_LENGTH: f64 = 1e-3;
/// Minimum area (m²) of a patch.
pub const MIN_AREA: f64 = 1e-6;
/// Minimum z component of the unit normal of a patch (slopes up to `acos(0.1)` ≈ 84.26°).
pub const MIN_NORMAL_Z: f64 = 0.1;
/// Half the length of the foot sole, along the surface tangent `t_x` (m).
pub const FOOT_HALF_LENGTH: f64 = 0.11;
/// Half the width of the foot sole, along the surface tangent `t_y` (m).
pub const FOOT_HALF_WIDTH: f64 = 0.06;

/// Sine of the smallest turning angle accepted at a corner (corners flatter than this are not strictly convex).
const CORNER_SIN_TOL: f64 = 1e-9;

/// Why a set of four vertices is not a valid contact patch.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PatchError {
    /// The patch was given with a number of vertices other than 4.
    #[error("a patch needs exactly 4 vertices (p1, p2, p3, p4), got {got}")]
    WrongVertexCount {
        /// Number of vertices given.
        got: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error("vertex p{} has a coordinate that is NaN or infinite", .vertex + 1)]
    NonFinite {
        /// 0-based index of the offending vertex (0 = p1).
        vertex: usize,
    },
    /// The fourth vertex is not in the plane of the first three.
    #[error(
        "patch is not planar: vertex p4 lies {distance:.3e} m off the plane of p1, p2, p3 (tolerance {PLANARITY_TOL:e})"
    )]
    NotPlanar {
        /// Absolute distance (m) of p4 from the plane through p1, p2, p3.
        distance: f64,
    },
    /// An edge is too short, the first three vertices are collinear, the area is too small, or the
    /// coordinates are malformed.
    #[error("patch is degenerate: {what}")]
    Degenerate {
        /// What is degenerate, in words.
        what: String,
    },
    /// The quadrilateral is not strictly convex (or its edges cross).
    #[error(
        "patch is not convex: the vertices p1, p2, p3, p4 do not turn the same way at every corner (or two edges cross)"
    )]
    NotConvex,
    /// The vertices are ordered clockwise seen from above.
    #[error(
        "patch vertices are clockwise seen from above; give them counter-clockwise: p1 (x+,y+), p2 (x-,y+), p3 (x-,y-), p4 (x+,y-)"
    )]
    NotCounterClockwise,
    /// The patch is too steep (a wall or an overhang).
    #[error(
        "patch is too steep: its normal has z component {nz:.4} (needs more than {MIN_NORMAL_Z}, i.e. a slope below about 84.3 degrees)"
    )]
    NormalNotUp {
        /// z component of the unit normal `unit((p1 - p2) × (p2 - p3))`.
        nz: f64,
    },
}

/// A planar convex quadrilateral contact patch with its surface frame. Built only through
/// [`Patch::new`] (or its wrappers), so every `Patch` is valid.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "[[f64; 3]; 4]", into = "[[f64; 3]; 4]")]
pub struct Patch {
    vertices: [Vector3<f64>; 4],
    tx: Vector3<f64>,
    ty: Vector3<f64>,
    n: Vector3<f64>,
}

impl Patch {
    /// Vertices in the order p1 (x+,y+), p2 (x-,y+), p3 (x-,y-), p4 (x+,y-): counter-clockwise seen from above, starting front-left.
    ///
    /// Checks, in this order: all 12 numbers finite; every edge longer than [`MIN_EDGE_LENGTH`] and p1, p2,
    /// p3 not collinear; p4 within [`PLANARITY_TOL`] of the plane through p1, p2, p3; strictly convex; area
    /// above [`MIN_AREA`]; counter-clockwise seen from above and `n_z >` [`MIN_NORMAL_Z`].
    ///
    /// A patch whose normal (in the given vertex order) has `n_z < -0.1` is reported as
    /// [`PatchError::NotCounterClockwise`], since reversing the order fixes it; `|n_z| ≤ 0.1` is reported as
    /// [`PatchError::NormalNotUp`] (too steep in either order).
    pub fn new(vertices: [[f64; 3]; 4]) -> Result<Patch, PatchError> {
        if let Some(vertex) = vertices
            .iter()
            .position(|v| v.iter().any(|c| !c.is_finite()))
        {
            return Err(PatchError::NonFinite { vertex });
        }
        let p: [Vector3<f64>; 4] = vertices.map(Vector3::from);

        for i in 0..4 {
            let j = (i + 1) % 4;
            let len = (p[j] - p[i]).norm();
            if len <= MIN_EDGE_LENGTH {
                return Err(PatchError::Degenerate {
                    what: format!(
                        "edge p{}p{} is {len:.3e} m long (minimum {MIN_EDGE_LENGTH:e} m)",
                        i + 1,
                        j + 1
                    ),
                });
            }
        }

        // Plane through p1, p2, p3.
        let e12 = p[1] - p[0];
        let e13 = p[2] - p[0];
        let c = e12.cross(&e13);
        if c.norm() <= CORNER_SIN_TOL * e12.norm() * e13.norm() {
            return Err(PatchError::Degenerate {
                what: "p1, p2 and p3 are collinear, so they do not define a plane".to_string(),
            });
        }
        let n123 = c.normalize();
        let distance = n123.dot(&(p[3] - p[0])).abs();
        if distance > PLANARITY_TOL {
            return Err(PatchError::NotPlanar { distance });
        }

        // Strict convexity: every corner turns the same way about n123 (the way the corner at p2 turns).
        for i in 0..4 {
            let e_in = p[i] - p[(i + 3) % 4];
            let e_out = p[(i + 1) % 4] - p[i];
            let turn = e_in.cross(&e_out).dot(&n123);
            if turn <= CORNER_SIN_TOL * e_in.norm() * e_out.norm() {
                return Err(PatchError::NotConvex);
            }
        }

        let area = 0.5 * (p[2] - p[0]).cross(&(p[3] - p[1])).norm();
        if area <= MIN_AREA {
            return Err(PatchError::Degenerate {
                what: format!("area is {area:.3e} m² (minimum {MIN_AREA:e} m²)"),
            });
        }

        let tx = (p[0] - p[1]).normalize();
        let u2 = (p[1] - p[2]).normalize();
        let n = tx.cross(&u2).normalize();
        if n.z < -MIN_NORMAL_Z {
            return Err(PatchError::NotCounterClockwise);
        }
        if n.z <= MIN_NORMAL_Z {
            return Err(PatchError::NormalNotUp { nz: n.z });
        }
        let ty = n.cross(&tx);
        Ok(Patch {
            vertices: p,
            tx,
            ty,
            n,
        })
    }

    /// Builds a patch from a list of vertices (as read from JSON). Needs exactly 4 vertices of 3
    /// coordinates each, then validates as [`Patch::new`].
    pub fn from_vecs(vertices: &[Vec<f64>]) -> Result<Patch, PatchError> {
        if vertices.len() != 4 {
            return Err(PatchError::WrongVertexCount {
                got: vertices.len(),
            });
        }
        let mut v = [[0.0; 3]; 4];
        for (i, (dst, src)) in v.iter_mut().zip(vertices).enumerate() {
            if src.len() != 3 {
                return Err(PatchError::Degenerate {
                    what: format!(
                        "vertex p{} has {} coordinates, expected 3 (x, y, z)",
                        i + 1,
                        src.len()
                    ),
                });
            }
            dst.copy_from_slice(src);
        }
        Patch::new(v)
    }

    /// The vertices p1, p2, p3, p4.
    pub fn vertices(&self) -> &[Vector3<f64>; 4] {
        &self.vertices
    }

    /// The vertices p1, p2, p3, p4 as plain arrays.
    pub fn vertices_array(&self) -> [[f64; 3]; 4] {
        self.vertices.map(|v| [v.x, v.y, v.z])
    }

    /// Surface tangent `t_x = unit(p1 - p2)`.
    pub fn tx(&self) -> Vector3<f64> {
        self.tx
    }

    /// Surface tangent `t_y = n × t_x` (`unit(p2 - p3)` made exactly orthogonal to `t_x`).
    pub fn ty(&self) -> Vector3<f64> {
        self.ty
    }

    /// Unit normal `unit(t_x × unit(p2 - p3))`, with `n_z > 0.1`.
    pub fn normal(&self) -> Vector3<f64> {
        self.n
    }

    /// Orientation of the surface, columns `(t_x, t_y, n)`.
    pub fn rotation(&self) -> Matrix3<f64> {
        Matrix3::from_columns(&[self.tx, self.ty, self.n])
    }

    /// A world vector in surface coordinates, `Rᵀ v`.
    pub fn to_local(&self, v: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(self.tx.dot(v), self.ty.dot(v), self.n.dot(v))
    }

    /// Mean of the four vertices.
    pub fn centre(&self) -> Vector3<f64> {
        (self.vertices[0] + self.vertices[1] + self.vertices[2] + self.vertices[3]) * 0.25
    }

    /// Angle (rad) between the normal and `+z`.
    pub fn slope(&self) -> f64 {
        self.n.xy().norm().atan2(self.n.z)
    }

    /// Offset `e = n · p1` of the plane `n · x = e`.
    pub fn plane_offset(&self) -> f64 {
        self.n.dot(&self.vertices[0])
    }

    /// The 4 in-plane edge half-spaces a·x <= b (a unit, in the patch plane, pointing outward), for edges p1p2, p2p3, p3p4, p4p1; a point on the plane is inside the quadrilateral iff all hold.
    pub fn edge_halfspaces(&self) -> [(Vector3<f64>, f64); 4] {
        std::array::from_fn(|i| {
            let pi = self.vertices[i];
            let pj = self.vertices[(i + 1) % 4];
            let a = (pj - pi).cross(&self.n).normalize();
            (a, a.dot(&pi))
        })
    }

    /// The surface as the 20 numbers of the TO parameter vector (formulation 1.4, 3.4): `K` (4×3,
    /// row-major, the rows of [`Patch::edge_halfspaces`]), `E = n` (3), `k` (4), `e = n · p1` (1), meaning
    /// `K x ≤ k` and `E · x = e`.
    pub fn halfspace_vector(&self) -> [f64; 20] {
        let mut out = [0.0; 20];
        for (i, (a, b)) in self.edge_halfspaces().iter().enumerate() {
            out[3 * i..3 * i + 3].copy_from_slice(a.as_slice());
            out[15 + i] = *b;
        }
        out[12..15].copy_from_slice(self.n.as_slice());
        out[19] = self.plane_offset();
        out
    }

    /// How far q lies outside the patch (0 if inside): max of |plane distance| and positive edge distances.
    pub fn outside_distance(&self, q: &Vector3<f64>) -> f64 {
        let plane = (self.n.dot(q) - self.plane_offset()).abs();
        self.edge_halfspaces()
            .iter()
            .map(|(a, b)| a.dot(q) - b)
            .fold(plane, f64::max)
            .max(0.0)
    }

    /// Foot corner positions for a foot centred at p aligned with this patch's frame: FL p+0.11tx+0.06ty, FR p+0.11tx-0.06ty, RL p-0.11tx+0.06ty, RR p-0.11tx-0.06ty.
    pub fn foot_corners(&self, p: &Vector3<f64>) -> [Vector3<f64>; 4] {
        self.foot_corner_offsets().map(|d| p + d)
    }

    /// Constant offsets of those corners from p (same order).
    pub fn foot_corner_offsets(&self) -> [Vector3<f64>; 4] {
        let l = self.tx * FOOT_HALF_LENGTH;
        let w = self.ty * FOOT_HALF_WIDTH;
        [l + w, l - w, -l + w, -l - w]
    }

    /// On-surface coordinates (formulation 5.3): p = p3 + a1 (p1 - p2) + a2 (p2 - p3). Least-squares in the plane for general quads; exact for the rectangles.
    pub fn alpha(&self, p: &Vector3<f64>) -> [f64; 2] {
        let [p1, p2, p3, _] = &self.vertices;
        let r1 = p1 - p2;
        let r2 = p2 - p3;
        let d = p - p3;
        let g11 = r1.dot(&r1);
        let g22 = r2.dot(&r2);
        let g12 = r1.dot(&r2);
        let b1 = r1.dot(&d);
        let b2 = r2.dot(&d);
        if g12 == 0.0 {
            return [b1 / g11, b2 / g22];
        }
        // The corner at p2 is non-degenerate (checked in `new`), so det > 0.
        let det = g11 * g22 - g12 * g12;
        [(g22 * b1 - g12 * b2) / det, (g11 * b2 - g12 * b1) / det]
    }

    /// The point `p3 + a1 (p1 - p2) + a2 (p2 - p3)`.
    pub fn from_alpha(&self, a: [f64; 2]) -> Vector3<f64> {
        let [p1, p2, p3, _] = &self.vertices;
        p3 + (p1 - p2) * a[0] + (p2 - p3) * a[1]
    }

    /// The same patch expressed in another frame: vertices mapped by x -> R^T (x - origin).
    pub fn transformed_vertices(&self, origin: &Vector3<f64>, rot: &Matrix3<f64>) -> [[f64; 3]; 4] {
        self.vertices.map(|v| {
            let x = rot.tr_mul(&(v - origin));
            [x.x, x.y, x.z]
        })
    }
}

impl TryFrom<[[f64; 3]; 4]> for Patch {
    type Error = PatchError;
    fn try_from(v: [[f64; 3]; 4]) -> Result<Self, Self::Error> {
        Patch::new(v)
    }
}

impl From<Patch> for [[f64; 3]; 4] {
    fn from(p: Patch) -> Self {
        p.vertices_array()
    }
}

/// How a rectangular patch is inclined (formulation 3.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TiltKind {
    /// Horizontal, all vertices at z = 0.
    Flat,
    /// Rotated by `R_x(+θ)`: rises towards `+y`.
    XPositive,
    /// Rotated by `R_x(-θ)`: rises towards `-y`.
    XNegative,
    /// Rotated by `R_y(+θ)`: runs downhill towards `+x`.
    YPositive,
    /// Rotated by `R_y(-θ)`: runs uphill towards `+x`.
    YNegative,
}

impl TiltKind {
    /// The four inclined kinds the terrain generator draws from, in the formulation's order.
    pub const TILTED: [TiltKind; 4] = [
        TiltKind::XPositive,
        TiltKind::XNegative,
        TiltKind::YPositive,
        TiltKind::YNegative,
    ];

    /// The serialised name: `"flat"`, `"x_positive"`, `"x_negative"`, `"y_positive"`, `"y_negative"`.
    pub fn name(self) -> &'static str {
        match self {
            TiltKind::Flat => "flat",
            TiltKind::XPositive => "x_positive",
            TiltKind::XNegative => "x_negative",
            TiltKind::YPositive => "y_positive",
            TiltKind::YNegative => "y_negative",
        }
    }
}

impl fmt::Display for TiltKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for TiltKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        [TiltKind::Flat]
            .into_iter()
            .chain(TiltKind::TILTED)
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                format!(
                    "unknown tilt kind '{s}': expected one of \"flat\", \"x_positive\", \"x_negative\", \"y_positive\", \"y_negative\""
                )
            })
    }
}

/// The rectangle `[x_min, x_max] × [y_min, y_max]` tilted by `angle` (rad) as in formulation 3.2: vertices
/// moved vertically by the z offsets of the table in the crate documentation, centre at `z = 0`, slope
/// exactly `angle` for `0 ≤ angle < π/2`. `angle` is ignored for [`TiltKind::Flat`].
///
/// # Panics
///
/// If the result is not a valid patch: `x_min ≥ x_max`, `y_min ≥ y_max`, a non-finite input, or a slope
/// too steep for [`Patch::new`].
pub fn tilted_patch(
    x_min: f64,
    x_max: f64,
    y_min: f64,
    y_max: f64,
    kind: TiltKind,
    angle: f64,
) -> Patch {
    let dx = 0.5 * (x_max - x_min) * angle.tan();
    let dy = 0.5 * (y_max - y_min) * angle.tan();
    let z = match kind {
        TiltKind::Flat => [0.0; 4],
        TiltKind::XPositive => [dy, dy, -dy, -dy],
        TiltKind::XNegative => [-dy, -dy, dy, dy],
        TiltKind::YPositive => [-dx, dx, dx, -dx],
        TiltKind::YNegative => [dx, -dx, -dx, dx],
    };
    let v = [
        [x_max, y_max, z[0]],
        [x_min, y_max, z[1]],
        [x_min, y_min, z[2]],
        [x_max, y_min, z[3]],
    ];
    match Patch::new(v) {
        Ok(p) => p,
        Err(e) => panic!(
            "tilted_patch(x {x_min}..{x_max}, y {y_min}..{y_max}, {kind}, angle {angle}) is not a valid patch: {e}"
        ),
    }
}

pub mod file;
pub mod generate;
pub mod suite;

pub use file::{Terrain, TerrainFile, TerrainFileError};
pub use suite::{generate_file, load_terrains, GeneratorKind, Manifest, Split};

#[cfg(test)]
mod tests;
