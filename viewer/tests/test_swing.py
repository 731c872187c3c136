"""The swing foot (issue 32, item 4): one trajectory (lgrhp_viewer.swing) drawn by the viewer and
tracked by the tracker, and no sole corner below any patch surface along it.

A patch surface is the tilted rectangle of its 4 vertices over its footprint seen from above (the
simulator's patches are vertical prisms under it). A corner counts as over a patch when it is at
least ``INSIDE`` inside the patch's edges: the planner puts a resting sole's edge exactly on its patch's
edge, which is often the edge of a higher neighbour.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lgrhp_viewer import record as rec
from lgrhp_viewer import swing as sw

SAMPLES = 1001  # poses per swing
INSIDE = 0.001
TOL = 1e-9


@pytest.fixture(scope="module", params=["lg", "long", "slope"])
def episode(request, record_lg, record_long, record_slope):
    return rec.load_record({"lg": record_lg, "long": record_long, "slope": record_slope}[request.param])


def terrain_patches(terrain: rec.Terrain) -> list[rec.Patch]:
    return [p for _, p in terrain.all_patches()]


def viewer_swing(ref: rec.ReferenceMotion, c: rec.Cycle) -> list[tuple[np.ndarray, np.ndarray]]:
    """The swing foot's poses as the viewer draws them (``ReferenceMotion.sample``), lift-off to landing."""
    kt = c.plan.knot_times()
    t0 = ref.cycle_start[c.index]
    ts = np.linspace(t0 + kt[rec.KNOTS_PER_PHASE], t0 + kt[2 * rec.KNOTS_PER_PHASE], SAMPLES)
    return [(ins.feet[c.swing], ins.rotations[c.swing]) for ins in map(ref.sample, ts)]


def lowest_corner(poses, patches) -> tuple[float, int]:
    """The lowest height of a sole corner above a patch surface it is over, and the pose's index."""
    q = np.array([rec.foot_corners(p, r) for p, r in poses])  # (N, 4, 3)
    worst, at = np.inf, -1
    for pa in patches:
        v = pa.vertices
        inside = np.ones(q.shape[:2], dtype=bool)
        for i in range(4):
            a, e = v[i, :2], v[(i + 1) % 4, :2] - v[i, :2]
            inside &= (e[0] * (q[..., 1] - a[1]) - e[1] * (q[..., 0] - a[0])) / np.linalg.norm(e) >= INSIDE
        n = pa.normal
        z = v[0, 2] - (n[0] * (q[..., 0] - v[0, 0]) + n[1] * (q[..., 1] - v[0, 1])) / n[2]
        gap = np.where(inside, q[..., 2] - z, np.inf)
        if gap.min() < worst:
            worst, at = float(gap.min()), int(np.unravel_index(np.argmin(gap), gap.shape)[0])
    return worst, at


def lowest_sole(poses, patches) -> float:
    """The lowest height of the whole sole rectangle above a patch surface (exact, lgrhp_viewer.swing),
    at every 5th pose."""
    return min((g for p, r in poses[::5] for pa in patches if (g := sw.sole_gap(p, r, pa, INSIDE)) is not None), default=np.inf)


def steep_slab(p0: np.ndarray, p1: np.ndarray, angle: float = np.deg2rad(30.0), length: float = 0.16) -> rec.Patch:
    """A hand-made worst case: a slab ``length`` long and 0.4 m wide across the swing's line,
    centred between lift-off and landing, rising at ``angle`` towards the landing point from the
    lower of the two feet's heights (its high edge 9 cm above it at 30°)."""
    d = (p1 - p0)[:2]
    u = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d)
    v = np.array([-u[1], u[0], 0.0])
    mid = 0.5 * (p0 + p1)
    base = np.array([mid[0], mid[1], min(p0[2], p1[2])])
    rise = length * np.tan(angle)
    at = lambda s, w: base + s * u + w * v  # noqa: E731
    h = 0.5 * length
    verts = [at(h, 0.2) + [0, 0, rise], at(-h, 0.2), at(-h, -0.2), at(h, -0.2) + [0, 0, rise]]
    return rec.Patch(np.array(verts))


def with_slab(ep: rec.Episode) -> tuple[rec.Episode, rec.Cycle, rec.Patch]:
    """The episode with a steep slab added to its terrain across its longest swing, that swing's cycle, the slab."""
    ref = ep.reference()
    c = max(ref.cycles, key=lambda c: np.linalg.norm((c.plan.landings[0] - c.feet[c.swing])[:2]))
    slab = steep_slab(c.feet[c.swing], c.plan.landings[0])
    terrain = dataclasses.replace(ep.terrain, patches=list(ep.terrain.patches) + [slab])
    return dataclasses.replace(ep, terrain=terrain), c, slab


def test_sole_gap_is_exact():
    """sole_gap (the clearance's geometry) against a dense grid of sole points over a tilted patch."""
    patch = steep_slab(np.zeros(3), np.array([0.6, 0.0, 0.0]))
    rng = np.random.default_rng(5)
    for _ in range(40):
        p = np.array([rng.uniform(0.0, 0.6), rng.uniform(-0.3, 0.3), rng.uniform(0.0, 0.3)])
        r = sw.exp3(rng.uniform(-0.4, 0.4, 3))
        g = sw.sole_gap(p, r, patch, INSIDE)
        grid = [
            sw.point_gap(p + x * r[:, 0] + y * r[:, 1], patch, INSIDE)
            for x in np.linspace(-rec.FOOT_HALF_LENGTH, rec.FOOT_HALF_LENGTH, 45)
            for y in np.linspace(-rec.FOOT_HALF_WIDTH, rec.FOOT_HALF_WIDTH, 25)
        ]
        grid = [x for x in grid if x is not None]
        if not grid:
            continue
        assert g is not None and g <= min(grid) + 1e-9 and min(grid) - g < 0.01, (g, min(grid))


def test_no_corner_below_a_patch_on_records(episode):
    """Every executed swing of a real record, as the viewer draws it, sampled finely: no sole corner
    (and no point of the sole) below any patch surface of the terrain, and the lift-off and landing
    poses are the plan's."""
    ref = episode.reference()
    patches = terrain_patches(episode.terrain)
    for c in ref.cycles:
        poses = viewer_swing(ref, c)
        low, at = lowest_corner(poses, patches)
        assert low >= -TOL, f"cycle {c.index}: a corner {-low * 100:.2f} cm below a patch at pose {at}"
        assert lowest_sole(poses, patches) >= -TOL
        np.testing.assert_allclose(poses[0][0], c.feet[c.swing], atol=1e-9)
        np.testing.assert_allclose(poses[-1][0], c.plan.landings[0], atol=1e-9)


def test_no_corner_below_a_steep_slab(record_lg):
    """The hand-made worst case: a 30° slab between lift-off and landing (its high edge well above the
    straight line) on the record's longest swing. The viewer's swing clears it, by the design margin
    at the slab, and so does the tracker's."""
    ep, c, slab = with_slab(rec.load_record(record_lg))
    assert slab.slope == pytest.approx(np.deg2rad(30.0))
    ref = ep.reference()
    cc = next(x for x in ref.cycles if x.index == c.index)
    poses = viewer_swing(ref, cc)
    low, at = lowest_corner(poses, terrain_patches(ep.terrain))
    assert low >= -TOL, f"a corner {-low * 100:.2f} cm below a patch at pose {at}"
    # over the slab (not one of the own patches) the design clearance holds, up to the sampling
    over = [g for p, r in poses if (g := sw.sole_gap(p, r, slab, sw.EDGE_INSET)) is not None]
    assert over and min(over) >= sw.SWING_CLEARANCE - 0.005, min(over)
    assert ref.swings[c.index].height < sw.SWING_MAX_HEIGHT


def test_viewer_and_tracker_share_the_swing(record_lg, record_slope):
    """The tracker's swing is the viewer's (aimed LANDING_DEPTH below the landing patch): the same
    poses, within that depth, and no corner lower than that depth below any patch."""
    pytest.importorskip("pinocchio")
    pytest.importorskip("mujoco")
    from lgrhp_viewer.track.reference import LANDING_DEPTH, TrackingReference

    for ep in (rec.load_record(record_slope), with_slab(rec.load_record(record_lg))[0]):
        ref = ep.reference()
        track = TrackingReference(ep, 90.27)
        patches = terrain_patches(ep.terrain)
        for c, s in zip(track.cycles, track.swings):
            ts = np.linspace(s.t0, s.t1, 201)
            drawn = viewer_swing(ref, c)[:: (SAMPLES - 1) // 200]
            tracked = [track.at(t).feet[c.swing][:2] if t < s.t1 else s.pose(t)[:2] for t in ts]
            for (p, r), (q, rq) in zip(drawn, tracked):
                assert np.linalg.norm(p - q) <= LANDING_DEPTH + 1e-9
                assert np.abs(r - rq).max() < 1e-9
            assert s.height == ref.swings[c.index].height
            low, _ = lowest_corner([s.pose(t)[:2] for t in np.linspace(s.t0, s.t1, SAMPLES)], patches)
            assert low >= -LANDING_DEPTH / s.r1[2, 2] - TOL  # 1 mm along the landing patch's normal
