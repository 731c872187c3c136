"""Terrain patches as slabs (trimesh meshes), coloured by slope.

Every patch becomes a closed prism: its top face is the patch itself (vertices p1..p4,
counter-clockwise seen from above), extruded ``thickness`` metres straight down. The colour goes from
green (flat) through yellow (``SLOPE_MID``) to red (``SLOPE_MAX`` and steeper).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from .record import Patch, Terrain

SLAB_THICKNESS = 0.04
SLOPE_MID = np.deg2rad(12.0)
SLOPE_MAX = np.deg2rad(25.0)
_FLAT = np.array([70, 170, 90])
_MID = np.array([235, 200, 60])
_STEEP = np.array([215, 60, 50])


def slope_colour(slope: float) -> tuple[int, int, int]:
    """RGB (0-255) of a patch of the given slope (rad)."""
    s = max(float(slope), 0.0)
    if s <= SLOPE_MID:
        c = _FLAT + (s / SLOPE_MID) * (_MID - _FLAT)
    else:
        c = _MID + min((s - SLOPE_MID) / (SLOPE_MAX - SLOPE_MID), 1.0) * (_STEEP - _MID)
    return tuple(int(round(v)) for v in c)


def patch_slab(patch: Patch, thickness: float = SLAB_THICKNESS, colour: tuple[int, int, int] | None = None) -> trimesh.Trimesh:
    """The closed slab of one patch, faces coloured by its slope."""
    top = np.asarray(patch.vertices, dtype=float)
    bottom = top - np.array([0.0, 0.0, thickness])
    v = np.vstack([top, bottom])  # 0..3 top, 4..7 bottom
    faces = [[0, 1, 2], [0, 2, 3], [4, 6, 5], [4, 7, 6]]
    for i in range(4):
        j = (i + 1) % 4
        # outward side faces of a CCW (from above) outline
        faces += [[i, i + 4, j + 4], [i, j + 4, j]]
    mesh = trimesh.Trimesh(vertices=v, faces=np.array(faces), process=False)
    rgb = colour or slope_colour(patch.slope)
    mesh.visual.face_colors = np.tile(np.array([*rgb, 255], dtype=np.uint8), (len(faces), 1))
    return mesh


def terrain_meshes(terrain: Terrain, thickness: float = SLAB_THICKNESS) -> list[tuple[str, Patch, trimesh.Trimesh]]:
    """``(name, patch, slab)`` for the start patches and every contact patch."""
    return [(name, p, patch_slab(p, thickness)) for name, p in terrain.all_patches()]


def export_terrain_mesh(terrain: Terrain, path: str | Path, thickness: float = SLAB_THICKNESS) -> Path:
    """Write the terrain as one mesh file; the format follows the extension (``.glb``, ``.ply``,
    ``.obj``, ``.stl``, ...). GLB and PLY keep the slope colours."""
    path = Path(path)
    scene = trimesh.Scene()
    for name, _, mesh in terrain_meshes(terrain, thickness):
        scene.add_geometry(mesh, node_name=name, geom_name=name)
    if path.suffix.lower() in (".glb", ".gltf"):
        scene.export(str(path))
    else:
        trimesh.util.concatenate([m for _, _, m in terrain_meshes(terrain, thickness)]).export(str(path))
    return path
