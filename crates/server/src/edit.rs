//! Terrain edits: move a contact patch, change its tilt kind and angle, set its vertices, insert
//! or delete a patch. An edit gives a new terrain file, which the caller validates as a whole.
//!
//! Patches below `locked` (those the robot already stepped on, or is stepping on in the cycle
//! being planned) cannot change: edits apply to the patches not yet planned.

use lgrhp_terrain::file::{TerrainFile, TiltJson};
use lgrhp_terrain::{tilted_patch, Patch, TiltKind};
use serde::{Deserialize, Serialize};

/// Steepest tilt an edit may ask for (rad, about 80°; patches must stay below about 84°).
pub const MAX_TILT: f64 = 1.4;

/// One edit of the contact patches (`patches[k]` of the terrain file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case", deny_unknown_fields)]
pub enum Edit {
    /// Translate patch `patch` by `offset` (m).
    Move { patch: usize, offset: [f64; 3] },
    /// Re-tilt patch `patch` about its centre, keeping its footprint (its x-y bounding box) and
    /// its centre's height: `kind` is `flat`, `X_positive`, `X_negative`, `Y_positive` or
    /// `Y_negative` (or the lower-case names), `angle` in rad within [0, 1.4].
    Tilt {
        patch: usize,
        kind: String,
        angle: f64,
    },
    /// Replace the 4 vertices of patch `patch` (order p1 (x+,y+), p2 (x−,y+), p3 (x−,y−),
    /// p4 (x+,y−)).
    SetVertices {
        patch: usize,
        vertices: Vec<Vec<f64>>,
    },
    /// Insert a patch before index `index` (`index` = the count appends); without `vertices`, a
    /// copy of the patch two before (the same foot's previous one) moved forward by its length.
    Insert {
        index: usize,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        vertices: Option<Vec<Vec<f64>>>,
    },
    /// Delete patch `patch`.
    Delete { patch: usize },
}

impl Edit {
    /// The lowest patch index the edit changes (all later ones shift for insert and delete).
    pub fn first_index(&self) -> usize {
        match self {
            Edit::Move { patch, .. }
            | Edit::Tilt { patch, .. }
            | Edit::SetVertices { patch, .. }
            | Edit::Delete { patch } => *patch,
            Edit::Insert { index, .. } => *index,
        }
    }
}

fn parse_kind(name: &str) -> Result<TiltKind, String> {
    TiltJson::parse_kind(name)
        .or_else(|| name.parse::<TiltKind>().ok())
        .ok_or_else(|| {
            format!(
                "kind: unknown tilt kind `{name}` (flat, X_positive, X_negative, Y_positive or Y_negative)"
            )
        })
}

/// The kind and angle of a patch if it is one of the generator's tilts about x or y, else `None`.
pub fn infer_tilt(p: &Patch) -> Option<(TiltKind, f64)> {
    let n = p.normal();
    let eps = 1e-9;
    let angle = p.slope();
    if n.x.abs() < eps && n.y.abs() < eps {
        Some((TiltKind::Flat, 0.0))
    } else if n.x.abs() < eps {
        Some((
            if n.y < 0.0 {
                TiltKind::XPositive
            } else {
                TiltKind::XNegative
            },
            angle,
        ))
    } else if n.y.abs() < eps {
        Some((
            if n.x > 0.0 {
                TiltKind::YPositive
            } else {
                TiltKind::YNegative
            },
            angle,
        ))
    } else {
        None
    }
}

fn patch_of(v: &[Vec<f64>], what: &str) -> Result<Patch, String> {
    Patch::from_vecs(v).map_err(|e| format!("{what}: {e}"))
}

fn vecs(p: &Patch) -> Vec<Vec<f64>> {
    p.vertices_array().iter().map(|v| v.to_vec()).collect()
}

/// Applies `edit` to `file`; an error names what is wrong. The `tilts` list follows the edit
/// when it had one entry per patch (and is dropped when a patch is no longer a simple tilt).
pub fn apply(file: &TerrainFile, edit: &Edit, locked: usize) -> Result<TerrainFile, String> {
    let count = file.patches.len();
    let k = edit.first_index();
    if k < locked {
        return Err(format!(
            "patch {k} is already planned or stepped on (patches 0..{locked} are fixed now); edit a later one"
        ));
    }
    let in_range = |k: usize| {
        if k < count {
            Ok(())
        } else {
            Err(format!(
                "patch: {k} is out of range (the terrain has {count} contact patches)"
            ))
        }
    };
    let mut out = file.clone();
    let mut tilts = file.tilts.clone().filter(|t| t.len() == count);
    let tilt_of = |p: &Patch| {
        infer_tilt(p).map(|(kind, angle)| TiltJson {
            kind: TiltJson::kind_name(kind).to_string(),
            angle,
        })
    };
    match edit {
        Edit::Move { patch, offset } => {
            in_range(*patch)?;
            if offset.iter().any(|x| !x.is_finite()) {
                return Err("offset: every number must be finite".into());
            }
            for v in &mut out.patches[*patch] {
                for (c, d) in v.iter_mut().zip(offset) {
                    *c += d;
                }
            }
        }
        Edit::Tilt { patch, kind, angle } => {
            in_range(*patch)?;
            let kind = parse_kind(kind)?;
            if !(angle.is_finite() && (0.0..=MAX_TILT).contains(angle)) {
                return Err(format!("angle: {angle} rad is outside [0, {MAX_TILT}]"));
            }
            let p = patch_of(&file.patches[*patch], &format!("patches[{patch}]"))?;
            let xs = p.vertices().iter().map(|v| v.x);
            let ys = p.vertices().iter().map(|v| v.y);
            let (x0, x1) = (
                xs.clone().fold(f64::INFINITY, f64::min),
                xs.fold(f64::NEG_INFINITY, f64::max),
            );
            let (y0, y1) = (
                ys.clone().fold(f64::INFINITY, f64::min),
                ys.fold(f64::NEG_INFINITY, f64::max),
            );
            if !(x1 - x0 > 1e-3 && y1 - y0 > 1e-3) {
                return Err(format!("patches[{patch}]: the footprint is degenerate"));
            }
            let z = p.centre().z;
            let t = tilted_patch(x0, x1, y0, y1, kind, *angle);
            out.patches[*patch] = t
                .vertices_array()
                .iter()
                .map(|v| vec![v[0], v[1], v[2] + z])
                .collect();
            if let Some(t) = &mut tilts {
                t[*patch] = TiltJson {
                    kind: TiltJson::kind_name(kind).to_string(),
                    angle: if kind == TiltKind::Flat { 0.0 } else { *angle },
                };
            }
        }
        Edit::SetVertices { patch, vertices } => {
            in_range(*patch)?;
            let p = patch_of(vertices, "vertices")?;
            out.patches[*patch] = vecs(&p);
            if let Some(t) = &mut tilts {
                match tilt_of(&p) {
                    Some(tj) => t[*patch] = tj,
                    None => tilts = None,
                }
            }
        }
        Edit::Insert { index, vertices } => {
            if *index > count {
                return Err(format!(
                    "index: {index} is out of range (0..={count}, {count} appends)"
                ));
            }
            let p = match vertices {
                Some(v) => patch_of(v, "vertices")?,
                None => {
                    let src = index
                        .checked_sub(2)
                        .or(index.checked_sub(1))
                        .filter(|&s| s < count)
                        .ok_or("vertices: needed to insert into a terrain without a patch before the index")?;
                    let q = patch_of(&file.patches[src], &format!("patches[{src}]"))?;
                    let xs = q.vertices().iter().map(|v| v.x);
                    let len = xs.clone().fold(f64::NEG_INFINITY, f64::max)
                        - xs.fold(f64::INFINITY, f64::min);
                    let shifted: Vec<Vec<f64>> = vecs(&q)
                        .into_iter()
                        .map(|v| vec![v[0] + len, v[1], v[2]])
                        .collect();
                    patch_of(&shifted, "vertices")?
                }
            };
            out.patches.insert(*index, vecs(&p));
            if let Some(t) = &mut tilts {
                match tilt_of(&p) {
                    Some(tj) => t.insert(*index, tj),
                    None => tilts = None,
                }
            }
        }
        Edit::Delete { patch } => {
            in_range(*patch)?;
            if count == 1 {
                return Err("patch: cannot delete the only contact patch".into());
            }
            out.patches.remove(*patch);
            if let Some(t) = &mut tilts {
                t.remove(*patch);
            }
        }
    }
    out.tilts = if file.tilts.is_some() { tilts } else { None };
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use lgrhp_terrain::{generate_file, GeneratorKind};

    fn terrain() -> TerrainFile {
        generate_file(GeneratorKind::Moderate, 3, 12)
    }

    #[test]
    fn tilt_keeps_footprint_and_sets_slope() {
        let f = terrain();
        let e = Edit::Tilt {
            patch: 4,
            kind: "Y_negative".into(),
            angle: 0.3,
        };
        let g = apply(&f, &e, 0).unwrap();
        let t = g.validate().unwrap();
        assert!((t.patches[4].slope() - 0.3).abs() < 1e-12);
        assert_eq!(g.tilts.as_ref().unwrap()[4].kind, "Y_negative");
        assert_eq!(infer_tilt(&t.patches[4]).unwrap().0, TiltKind::YNegative);
        // footprint unchanged
        for (a, b) in g.patches[4].iter().zip(&f.patches[4]) {
            assert_eq!((a[0], a[1]), (b[0], b[1]));
        }
    }

    #[test]
    fn locked_and_out_of_range_patches_are_refused() {
        let f = terrain();
        let e = Edit::Delete { patch: 2 };
        assert!(apply(&f, &e, 3).unwrap_err().contains("already planned"));
        let e = Edit::Move {
            patch: 40,
            offset: [0.0, 0.0, 0.1],
        };
        assert!(apply(&f, &e, 0).unwrap_err().contains("out of range"));
    }

    #[test]
    fn insert_and_delete_keep_tilts_aligned() {
        let f = terrain();
        let g = apply(
            &f,
            &Edit::Insert {
                index: 5,
                vertices: None,
            },
            0,
        )
        .unwrap();
        assert_eq!(g.patches.len(), 13);
        assert_eq!(g.tilts.as_ref().unwrap().len(), 13);
        g.validate().unwrap();
        let h = apply(&g, &Edit::Delete { patch: 5 }, 0).unwrap();
        assert_eq!(h.patches, f.patches);
        assert_eq!(h.tilts, f.tilts);
    }

    #[test]
    fn a_non_planar_patch_is_an_error() {
        let f = terrain();
        let mut v = f.patches[3].clone();
        v[0][2] += 0.05;
        let e = Edit::SetVertices {
            patch: 3,
            vertices: v,
        };
        let err = apply(&f, &e, 0).unwrap_err();
        assert!(err.starts_with("vertices:"), "{err}");
    }
}
