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
follows the viewer's swing (:mod:`lgrhp_viewer.swing`, the one function both use: the same lift, line,
clearance-aware bump over the terrain's patches), aimed ``LANDING_DEPTH`` below the landing patch;
positions, velocities and accelerations are analytic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import record as rec
from ..swing import Swing
from .robot import GRAVITY, PLAN_MASS

LANDING_DEPTH = 0.001
KPS = rec.KNOTS_PER_STEP
KPP = rec.KNOTS_PER_PHASE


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
        # the viewer's motion over the terrain's patches: its swings are the ones drawn
        self.motion = episode.reference()
        self.cycles = self.motion.cycles
        if not self.cycles:
            raise ValueError("the episode has no executed cycle")
        self.ratio = robot_mass / PLAN_MASS
        self.force_scale = force_scale
        self.patches = self.motion.patches
        self.starts = [self.motion.cycle_start[c.index] for c in self.cycles]
        self.knot_t = [self.starts[i] + c.plan.knot_times()[: KPS + 1] for i, c in enumerate(self.cycles)]
        self.duration = self.motion.duration
        # aim LANDING_DEPTH below the patch so that the sole meets it at (or just before) the planned
        # touch-down instead of hovering on it
        self.swings: list[Swing] = [self.motion.swings[c.index].lowered(LANDING_DEPTH) for c in self.cycles]
        self.landing_points: list[np.ndarray] = [np.asarray(c.plan.landings[0]) for c in self.cycles]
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
