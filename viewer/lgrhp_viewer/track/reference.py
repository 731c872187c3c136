"""The reference the whole-body controller tracks, built from an episode record.

The record is read by :mod:`lgrhp_viewer.record` (the viewer's single parser: :func:`load_record`,
:class:`Cycle`, :class:`Plan`, :class:`Patch`); this module is a small adapter that adds what a controller
needs and the viewer's :class:`ReferenceMotion` does not give: accelerations and the feed-forward wrench.

CoM. The planner integrates with forward Euler (formulation 1.6.2): over interval ``k`` of length ``h`` the
force ``f_k`` is constant, ``ċ_{k+1} = ċ_k + h a_k`` with ``a_k = Σf_k / m_plan − g e_z``, but
``c_{k+1} = c_k + h ċ_k``. The knot positions and the forces are therefore not exactly the same
continuous motion (they differ by up to 1–2 cm per step). The reference keeps both facts of the plan:
on each interval it is the quadratic

    c_ref(t) = c_k + (c_{k+1} − c_k) u + a_k h² (u² − u) / 2,   u = (t − t_k) / h,

which passes through every planned knot position and whose acceleration is exactly ``a_k``, the
acceleration the plan's forces produce. The controller's feed-forward is that acceleration (from the
forces, not from differentiated positions), so a plan whose forces do not explain its motion (forces
scaled by 0.5, say) is tracked with the wrong feed-forward and the simulated CoM leaves the plan.

Angular momentum: ``L`` linearly between knots, feed-forward ``L̇_k = Σ (P_i − c_k) × f_i,k`` from the
forces (the plan's own definition, 1.6.2). Everything the plan gives for 95 kg (forces, L) is scaled by
``m_robot / 95`` for the 90.27 kg model: the same accelerations.

Feet. A stance foot is at its planned contact point with the orientation of its patch. The swing foot
moves from lift-off to the planned landing with minimum-jerk timing ``σ((s − 0.15) / 0.7)`` along the
straight line (the first and last 15 % of the swing are lift and descent), plus a bump
``H · 16 s²(1 − s)²`` along +z; ``H`` is chosen per step so that the sole (its centre and
corners) stays ``SWING_CLEARANCE`` above every patch it passes over (steps between patches reach ~0.15
m); orientation by ``R0 Exp(σ φ)``. Positions, velocities and accelerations are analytic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import record as rec
from .robot import GRAVITY, PLAN_MASS

SWING_CLEARANCE = 0.05
SWING_MIN_HEIGHT = 0.06
OWN_CLEARANCE = 0.05
EDGE_INSET = 0.005
SWING_MAX_HEIGHT = 0.3
LANDING_DEPTH = 0.001
LIFT_FRACTION = 0.15
KPS = rec.KNOTS_PER_STEP
KPP = rec.KNOTS_PER_PHASE


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _log3(r: np.ndarray) -> np.ndarray:
    c = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if th < 1e-9:
        return 0.5 * w
    return th / (2.0 * np.sin(th)) * w


def _exp3(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    k = _skew(w)
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(th) / th * k + (1 - np.cos(th)) / th**2 * (k @ k)


def min_jerk(s: float) -> tuple[float, float, float]:
    """σ(s), σ'(s), σ''(s) of 10 s³ − 15 s⁴ + 6 s⁵ on [0, 1] (clamped)."""
    s = min(max(s, 0.0), 1.0)
    return (
        s**3 * (10 - 15 * s + 6 * s * s),
        30 * s * s * (1 - s) ** 2,
        60 * s * (1 - s) * (1 - 2 * s),
    )


def bump(s: float) -> tuple[float, float, float]:
    """b(s) = 16 s² (1 − s)² and its first two derivatives (peak 1 at s = 1/2, zero velocity at both
    ends; it rises faster than a sextic, which matters when a sole leaves from the foot of a step)."""
    s = min(max(s, 0.0), 1.0)
    b = 16 * s * s * (1 - s) ** 2
    db = 32 * s * (1 - s) * (1 - 2 * s)
    ddb = 32 * (1 - 6 * s + 6 * s * s)
    return b, db, ddb


def patch_height(patch: rec.Patch, x: float, y: float, inset: float = 0.0) -> float | None:
    """z of the patch's plane at (x, y) when (x, y) lies in its footprint (seen from above) at least
    ``inset`` from its edges, else None."""
    v = patch.vertices
    for i in range(4):
        a, b = v[i, :2], v[(i + 1) % 4, :2]
        e = b - a
        if ((e[0]) * (y - a[1]) - (e[1]) * (x - a[0])) / np.linalg.norm(e) < inset - 1e-9:
            return None
    n = patch.normal
    return float(v[0, 2] - (n[0] * (x - v[0, 0]) + n[1] * (y - v[0, 1])) / n[2])


def terrain_height(patches: list[rec.Patch], x: float, y: float) -> float:
    hs = [h for p in patches if (h := patch_height(p, x, y)) is not None]
    return max(hs) if hs else -np.inf


@dataclass
class Swing:
    """One swing of one foot: lift-off (p0, r0) at t0, landing (p1, r1) at t1, apex H."""

    foot: str
    t0: float
    t1: float
    p0: np.ndarray
    r0: np.ndarray
    p1: np.ndarray
    r1: np.ndarray
    height: float

    def __post_init__(self) -> None:
        self.phi = _log3(self.r0.T @ self.r1)

    def pose(self, t: float):
        """(p, R, v, ω, a, ω̇) in the world frame at time t."""
        T = self.t1 - self.t0
        s = (t - self.t0) / T
        # horizontal motion and rotation start after LIFT_FRACTION of the swing and end
        # LIFT_FRACTION before touch-down: the sole first rises, last descends, almost vertically
        w = 1.0 - 2.0 * LIFT_FRACTION
        sg, dsg, ddsg = min_jerk((s - LIFT_FRACTION) / w)
        dsg, ddsg = dsg / w, ddsg / (w * w)
        b, db, ddb = bump(s)
        d = self.p1 - self.p0
        ez = np.array([0.0, 0.0, 1.0])
        p = self.p0 + sg * d + self.height * b * ez
        v = (dsg * d + self.height * db * ez) / T
        a = (ddsg * d + self.height * ddb * ez) / T**2
        r = self.r0 @ _exp3(sg * self.phi)
        w_axis = self.r0 @ self.phi
        return p, r, v, w_axis * dsg / T, a, w_axis * ddsg / T**2


def swing_height(patches: list[rec.Patch], p0, r0, p1, r1, own: tuple[rec.Patch, ...] = ()) -> float:
    """Smallest bump apex keeping the sole (centre and corners) ``SWING_CLEARANCE`` above every patch
    it passes over, other than ``own`` (the lift-off and landing patches, which the sole leaves and
    reaches tangentially: over those it only has to stay above the plane); at least
    ``SWING_MIN_HEIGHT``."""
    need = SWING_MIN_HEIGHT
    tmp = Swing("x", 0.0, 1.0, np.asarray(p0), np.asarray(r0), np.asarray(p1), np.asarray(r1), 0.0)
    for s in np.linspace(0.05, 0.95, 37):
        p, r, *_ = tmp.pose(s)
        b = bump(s)[0]
        for q in [p] + list(rec.foot_corners(p, r)):
            for patch in patches:
                own_patch = any(np.allclose(patch.vertices, o.vertices) for o in own)
                # a corner exactly on the edge of a neighbouring patch (the planner lets a sole touch
                # its patch's edge) counts once it is EDGE_INSET inside that neighbour
                h = patch_height(patch, q[0], q[1], 0.0 if own_patch else EDGE_INSET)
                if h is None:
                    continue
                margin = OWN_CLEARANCE * b if own_patch else SWING_CLEARANCE
                need = max(need, (h + margin - q[2]) / b)
    return float(min(need, SWING_MAX_HEIGHT))


@dataclass
class Ref:
    """The reference at one instant."""

    t: float
    cycle: int
    phase: int  # 0 pre-swing DS, 1 swing, 2 landing DS
    knot: int
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray  # feed-forward, from the plan's forces
    ang_mom: np.ndarray  # scaled to the robot's mass
    ang_mom_rate: np.ndarray  # feed-forward, from the plan's forces, scaled
    forces: np.ndarray  # (2, 4, 3), scaled to the robot's mass
    contact: dict[str, bool]
    feet: dict[str, tuple]  # foot -> (p, R, v, ω, a, ω̇)
    surface: dict[str, np.ndarray]  # foot -> rotation (t_x, t_y, n) of the patch it stands / lands on
    swing: str
    t_touchdown: float | None


class TrackingReference:
    """The executed motion of an episode, for the controller: :meth:`at` gives a :class:`Ref`."""

    def __init__(self, episode: rec.Episode, robot_mass: float, force_scale: float = 1.0):
        self.episode = episode
        self.motion = rec.ReferenceMotion(episode.cycles)
        self.cycles = self.motion.cycles
        if not self.cycles:
            raise ValueError("the episode has no executed cycle")
        self.ratio = robot_mass / PLAN_MASS
        self.force_scale = force_scale
        terrain = episode.terrain
        self.patches = list(terrain.start_patches.values()) + list(terrain.patches)
        self.starts = [self.motion.cycle_start[c.index] for c in self.cycles]
        self.knot_t = [self.starts[i] + c.plan.knot_times()[: KPS + 1] for i, c in enumerate(self.cycles)]
        self.duration = self.motion.duration
        self.swings: list[Swing] = []
        self.landing_points: list[np.ndarray] = []
        for i, c in enumerate(self.cycles):
            kt = self.knot_t[i]
            sw = c.swing
            land_r = c.horizon[0].rotation if c.horizon else c.patches[sw].rotation
            p0, r0, p1 = c.feet[sw], c.patches[sw].rotation, c.plan.landings[0]
            h = swing_height(self.patches, p0, r0, p1, land_r, own=(c.patches[sw],) + ((c.horizon[0],) if c.horizon else ()))
            # aim LANDING_DEPTH below the patch so that the sole meets it at (or just before) the
            # planned touch-down instead of hovering on it
            aim = p1 - LANDING_DEPTH * land_r[:, 2]
            self.swings.append(Swing(sw, kt[KPP], kt[2 * KPP], p0, r0, aim, land_r, h))
            self.landing_points.append(np.asarray(p1))
        # per-interval acceleration and angular-momentum rate from the forces
        self.acc, self.ldot = [], []
        g = np.array([0.0, 0.0, -GRAVITY])
        for c in self.cycles:
            plan = c.plan
            acc = np.zeros((KPS + 1, 3))
            ldot = np.zeros((KPS + 1, 3))
            corners = self._corners(c)
            for k in range(KPS + 1):
                f = plan.forces[k] * force_scale
                acc[k] = f.sum(axis=(0, 1)) / PLAN_MASS + g
                ldot[k] = sum(np.cross(corners[k][j, n] - plan.com[k], f[j, n]) for j in range(2) for n in range(4))
            self.acc.append(acc)
            self.ldot.append(ldot)

    def _corners(self, c: rec.Cycle) -> list[np.ndarray]:
        """Corner positions (2, 4, 3) of both feet at each executed knot (the plan's contact points)."""
        sw = c.swing
        out = []
        land_r = c.horizon[0].rotation if c.horizon else c.patches[sw].rotation
        for k in range(KPS + 1):
            arr = np.zeros((2, 4, 3))
            for j, foot in enumerate(rec.FEET):
                if foot == sw and k >= 2 * KPP:
                    arr[j] = rec.foot_corners(c.plan.landings[0], land_r)
                else:
                    arr[j] = rec.foot_corners(c.feet[foot], c.patches[foot].rotation)
            out.append(arr)
        return out

    def _locate(self, t: float) -> tuple[int, int, float, float]:
        t = min(max(t, 0.0), self.duration)
        i = 0
        for n, s in enumerate(self.starts):
            if s <= t + 1e-12:
                i = n
        kt = self.knot_t[i]
        k = int(np.searchsorted(kt, t, side="right") - 1)
        k = min(max(k, 0), KPS - 1)
        h = kt[k + 1] - kt[k]
        return i, k, h, (t - kt[k])

    def at(self, t: float) -> Ref:
        i, k, h, tau = self._locate(t)
        c = self.cycles[i]
        plan = c.plan
        u = tau / h
        a = self.acc[i][k]
        c0, c1 = plan.com[k], plan.com[k + 1]
        com = c0 + (c1 - c0) * u + a * h * h * (u * u - u) / 2
        vel = (c1 - c0) / h + a * h * (2 * u - 1) / 2
        am = ((1 - u) * plan.ang_mom[k] + u * plan.ang_mom[k + 1]) * self.ratio
        ldot = self.ldot[i][k] * self.ratio
        forces = plan.forces[k] * self.force_scale * self.ratio
        phase = k // KPP
        sw, st = c.swing, c.stance
        land_r = c.horizon[0].rotation if c.horizon else c.patches[sw].rotation
        z3 = np.zeros(3)
        feet = {st: (c.feet[st], c.patches[st].rotation, z3, z3, z3, z3)}
        surface = {st: c.patches[st].rotation, sw: c.patches[sw].rotation if phase == 0 else land_r}
        swing = self.swings[i]
        if phase == 0:
            feet[sw] = (c.feet[sw], c.patches[sw].rotation, z3, z3, z3, z3)
            contact = {sw: True, st: True}
        elif phase == 1:
            feet[sw] = swing.pose(t)
            contact = {sw: False, st: True}
        else:
            feet[sw] = (plan.landings[0], land_r, z3, z3, z3, z3)
            contact = {sw: True, st: True}
        return Ref(
            t=t,
            cycle=c.index,
            phase=phase,
            knot=k,
            com=com,
            com_vel=vel,
            com_acc=a,
            ang_mom=am,
            ang_mom_rate=ldot,
            forces=forces,
            contact=contact,
            feet=feet,
            surface=surface,
            swing=sw,
            t_touchdown=swing.t1,
        )

    def landings(self) -> list[dict]:
        """One entry per executed step: foot, planned touchdown time and landing point."""
        return [
            {"cycle": c.index, "foot": s.foot, "t": s.t1, "planned": p.tolist(), "swing_height": s.height}
            for c, s, p in zip(self.cycles, self.swings, self.landing_points)
        ]

    def plan_consistency(self) -> dict:
        """How well the plan's forces explain its own motion (formulation 1.6.2), over executed intervals:
        max |ċ_{k+1} − ċ_k − h a_k| (m/s) and max |L_{k+1} − L_k − h L̇_k| (kg m²/s), where a_k and L̇_k
        come from the forces. Also the largest friction ratio |f_t| / f_n of a loaded corner (Coulomb,
        the simulator's cone: the planner's square pyramid admits up to μ√2)."""
        dv, dl, fr = 0.0, 0.0, 0.0
        for i, c in enumerate(self.cycles):
            plan = c.plan
            kt = self.knot_t[i]
            for k in range(KPS):
                h = kt[k + 1] - kt[k]
                dv = max(dv, float(np.max(np.abs(plan.com_vel[k + 1] - plan.com_vel[k] - h * self.acc[i][k]))))
                dl = max(dl, float(np.max(np.abs(plan.ang_mom[k + 1] - plan.ang_mom[k] - h * self.ldot[i][k]))))
                ref = self.at(0.5 * (kt[k] + kt[k + 1]))
                for j, foot in enumerate(rec.FEET):
                    if not ref.contact[foot]:
                        continue
                    n = ref.surface[foot][:, 2]
                    for f in plan.forces[k, j]:
                        fn = float(f @ n)
                        if fn > 5.0:
                            fr = max(fr, float(np.linalg.norm(f - fn * n)) / fn)
        return {"max_velocity_residual": dv, "max_ang_mom_residual": dl, "max_friction_ratio": fr}
