"""The swing foot's trajectory: one function for the viewer and the tracker (numpy; scipy's linear
program only for a shaped lift).

The plan has no swing trajectory (formulation 9.16): it gives the lift-off pose (the sole on its
patch), the landing pose and the swing's duration. :func:`plan_swing` makes the trajectory both the
viewer (:class:`lgrhp_viewer.record.ReferenceMotion`, drawn) and the tracker
(:mod:`lgrhp_viewer.track.reference`, tracked in MuJoCo) use:

* timing: the first and last ``LIFT_FRACTION`` of the swing lift and lower the sole almost
  vertically; in between it moves along the straight line from lift-off to landing with
  minimum-jerk timing ``σ((s − 0.15) / 0.7)`` and turns by ``R0 Exp(σ φ)`` (the geodesic from the
  lift-off orientation to the landing one);
* height: a bump ``H · 16 s² (1 − s)²`` along +z (zero velocity at both ends, apex at mid-swing);
* clearance: ``H`` is the smallest apex (at least ``SWING_MIN_HEIGHT``) that keeps the whole sole
  rectangle ``SWING_CLEARANCE`` above every patch it passes over, and ``OWN_CLEARANCE · b(s)`` above
  its lift-off and landing patches (which it leaves and reaches tangentially). A patch surface is the
  tilted rectangle of its 4 vertices, over its footprint seen from above (the simulator's patches are
  vertical prisms under it);
* where the bump would need more than ``SWING_MAX_HEIGHT`` (a sole leaving from the foot of a high
  edge, as onto the 22° patch of the large-slope demo, or landing at one), the lift is a combination
  of degree-8 Bernstein polynomials (zero with zero slope at both ends) with the same clearance,
  solved as a linear program, and the horizontal motion may start later or end earlier (the sole
  rises before it moves forward); the lowest-peaked of those is kept.

The sole is the plan's 0.22 × 0.12 m rectangle (:data:`lgrhp_viewer.record.FOOT_HALF_LENGTH`). Its
gap to a patch (:func:`sole_gap`) is exact: over the overlap of the two footprints both surfaces are
planes, so the smallest vertical distance is at a vertex of the overlap polygon (a sole corner over the
patch, a patch vertex under the sole, or where their edges cross). The lift moves the sole vertically
only, so at a given ``s`` the gap grows by exactly the lift: the apex (or the profile) is solved, not
searched. The clearance is imposed at 199 phases; the tests check 1001.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

FOOT_HALF_LENGTH = 0.11  # the plan's sole (formulation 1.1); record.py re-exports these
FOOT_HALF_WIDTH = 0.06
SWING_CLEARANCE = 0.05  # above patches other than the lift-off and landing patches (m)
OWN_CLEARANCE = 0.05  # times b(s), above the lift-off and landing patches (m)
SWING_MIN_HEIGHT = 0.06
SWING_MAX_HEIGHT = 0.30
# a patch counts only EDGE_INSET inside its edges: the planner lets a sole's edge lie on the edge of
# its patch, which is often the edge of a higher neighbour
EDGE_INSET = 0.0005
LIFT_FRACTION = 0.15
# phases at which the clearance is imposed (the ends are the rest poses on the own patches)
CLEARANCE_SAMPLES = np.linspace(0.005, 0.995, 199)
# sole corners in counter-clockwise order (seen from above): (+,+), (-,+), (-,-), (+,-)
_SOLE_CCW = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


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
    return 16 * s * s * (1 - s) ** 2, 32 * s * (1 - s) * (1 - 2 * s), 32 * (1 - 6 * s + 6 * s * s)


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def log3(r: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix."""
    c = np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    w = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    if th < 1e-9:
        return 0.5 * w
    return th / (2.0 * np.sin(th)) * w


def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix of a rotation vector."""
    th = float(np.linalg.norm(w))
    k = skew(w)
    if th < 1e-12:
        return np.eye(3) + k
    return np.eye(3) + np.sin(th) / th * k + (1 - np.cos(th)) / th**2 * (k @ k)


# --------------------------------------------------------------------------------------------
# geometry: sole rectangle against patch rectangles


def sole_corners(p: np.ndarray, r: np.ndarray) -> np.ndarray:
    """The sole's corners (4, 3) in counter-clockwise order seen from above."""
    p = np.asarray(p, dtype=float)
    return np.array([p + sx * FOOT_HALF_LENGTH * r[:, 0] + sy * FOOT_HALF_WIDTH * r[:, 1] for sx, sy in _SOLE_CCW])


def _clip(poly: list[np.ndarray], a: np.ndarray, b: np.ndarray, inset: float) -> list[np.ndarray]:
    """Sutherland–Hodgman: the part of a convex polygon (2D points) left of the line a → b moved
    ``inset`` to its left."""
    e = b - a
    n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
    d = [float(n @ (q - a)) - inset for q in poly]
    out: list[np.ndarray] = []
    for i, q in enumerate(poly):
        j = (i + 1) % len(poly)
        if d[i] >= 0:
            out.append(q)
        if (d[i] >= 0) != (d[j] >= 0):
            out.append(q + (poly[j] - q) * (d[i] / (d[i] - d[j])))
    return out


def _plane_z(point: np.ndarray, normal: np.ndarray, xy: np.ndarray) -> float:
    return float(point[2] - (normal[0] * (xy[0] - point[0]) + normal[1] * (xy[1] - point[1])) / normal[2])


def sole_gap(p: np.ndarray, r: np.ndarray, patch, inset: float = 0.0) -> float | None:
    """Smallest height of the sole (centre ``p``, orientation ``r``) above ``patch``'s surface over
    the overlap of their footprints (the patch's shrunk by ``inset``); None without overlap. Negative:
    the sole is below the surface (in the patch's prism)."""
    v = patch.vertices
    poly = [c[:2] for c in sole_corners(p, r)]
    for i in range(4):
        poly = _clip(poly, v[i, :2], v[(i + 1) % 4, :2], inset)
        if not poly:
            return None
    n_sole, n_patch = r[:, 2], patch.normal
    return min(_plane_z(p, n_sole, q) - _plane_z(v[0], n_patch, q) for q in poly)


def point_gap(q: np.ndarray, patch, inset: float = 0.0) -> float | None:
    """Height of the point ``q`` above ``patch``'s surface when it is over the patch's footprint (at
    least ``inset`` inside its edges), else None."""
    v = patch.vertices
    for i in range(4):
        a, b = v[i, :2], v[(i + 1) % 4, :2]
        e = b - a
        if (e[0] * (q[1] - a[1]) - e[1] * (q[0] - a[0])) / np.linalg.norm(e) < inset - 1e-12:
            return None
    return float(q[2] - _plane_z(v[0], patch.normal, q[:2]))


def _same(a, b) -> bool:
    return a is b or np.allclose(a.vertices, b.vertices)


# --------------------------------------------------------------------------------------------
# the trajectory

# the lift profile h(s) (height above the straight line) is a polynomial in s, power-basis
# coefficients, lowest first; the default is the bump b(s) = 16 s² - 32 s³ + 16 s⁴
BUMP = np.array([0.0, 0.0, 16.0, -32.0, 16.0])
# where the bump would need more than SWING_MAX_HEIGHT (a sole leaving from, or landing at, the foot
# of a high edge), the profile is a combination of the degree-8 Bernstein polynomials B_k, k = 2..6
# (each zero with zero slope at both ends, peaks from s = 0.25 to 0.75), solved by a linear program
SHAPED_DEGREE = 8
# phases of the horizontal motion: the default, then for a shaped profile also a later start (the
# sole rises before it moves: lift-off at the foot of a high edge) or an earlier end (landing there)
TRAVEL = ((LIFT_FRACTION, 1.0 - LIFT_FRACTION), (0.3, 1.0 - LIFT_FRACTION), (LIFT_FRACTION, 0.7), (0.3, 0.7))


def _bernstein(k: int, n: int) -> np.ndarray:
    """Power-basis coefficients of C(n, k) s^k (1 - s)^(n - k)."""
    from math import comb

    return comb(n, k) * np.polynomial.polynomial.polymul(np.eye(k + 1)[k], np.polynomial.polynomial.polypow([1.0, -1.0], n - k))


SHAPED_BASIS = np.array([_bernstein(k, SHAPED_DEGREE) for k in range(2, SHAPED_DEGREE - 1)])


@dataclass(frozen=True)
class Swing:
    """One swing of one foot: lift-off ``(p0, r0)`` at ``t0``, landing ``(p1, r1)`` at ``t1``; the
    lift profile ``lift`` (power-basis coefficients in s, :data:`BUMP` × apex by default), its
    largest value ``height``; ``clearance``: the smallest sole gap to a patch other than the lift-off
    and landing patches at the imposed phases (inf if it passes over none)."""

    foot: str
    t0: float
    t1: float
    p0: np.ndarray
    r0: np.ndarray
    p1: np.ndarray
    r1: np.ndarray
    height: float
    clearance: float = float("nan")
    lift: np.ndarray | None = None  # None: the bump with apex ``height``
    travel: tuple[float, float] = (LIFT_FRACTION, 1.0 - LIFT_FRACTION)  # phases of the horizontal motion

    @property
    def phi(self) -> np.ndarray:
        return log3(self.r0.T @ self.r1)

    def phase(self, t: float) -> float:
        """Progress s in [0, 1] of the swing at time ``t``."""
        return min(max((t - self.t0) / (self.t1 - self.t0), 0.0), 1.0)

    def vertical(self, s: float) -> tuple[float, float, float]:
        """h(s), h'(s), h''(s): the lift above the straight line."""
        s = min(max(s, 0.0), 1.0)
        c = self.height * BUMP if self.lift is None else self.lift
        P = np.polynomial.polynomial
        return float(P.polyval(s, c)), float(P.polyval(s, P.polyder(c))), float(P.polyval(s, P.polyder(c, 2)))

    def at_phase(self, s: float):
        """(p, R, dp/ds, ω/ṡ, d²p/ds², ω̇/ṡ²) at progress ``s`` (derivatives with respect to s)."""
        a, b = self.travel
        w = b - a
        sg, dsg, ddsg = min_jerk((s - a) / w)
        dsg, ddsg = dsg / w, ddsg / (w * w)
        h, dh, ddh = self.vertical(s)
        d = self.p1 - self.p0
        ez = np.array([0.0, 0.0, 1.0])
        phi = self.phi
        w_axis = self.r0 @ phi
        return (
            self.p0 + sg * d + h * ez,
            self.r0 @ exp3(sg * phi),
            dsg * d + dh * ez,
            w_axis * dsg,
            ddsg * d + ddh * ez,
            w_axis * ddsg,
        )

    def pose(self, t: float):
        """(p, R, v, ω, a, ω̇) in the world frame at time ``t``."""
        T = self.t1 - self.t0
        p, r, dp, w, ddp, dw = self.at_phase((t - self.t0) / T)
        return p, r, dp / T, w / T, ddp / T**2, dw / T**2

    def lowered(self, depth: float) -> "Swing":
        """The same swing aiming ``depth`` below the landing patch along its normal (the tracker's:
        the sole meets the patch at, or just before, the planned touch-down instead of hovering)."""
        return replace(self, p1=np.asarray(self.p1) - depth * self.r1[:, 2])


def _shaped(samples: np.ndarray, need: np.ndarray) -> np.ndarray | None:
    """The Bernstein profile (power-basis coefficients) with the smallest largest coefficient (a bound
    on its height) and h(s_i) >= need_i; None if the linear program fails."""
    from scipy.optimize import linprog

    P = np.polynomial.polynomial
    B = np.array([P.polyval(samples, b) for b in SHAPED_BASIS]).T  # (samples, basis)
    nb = B.shape[1]
    # unknowns (c_2..c_6, t): min t + 1e-3 Σc  s.t.  B c >= need,  c_k <= t,  c >= 0
    cost = np.concatenate([np.full(nb, 1e-3), [1.0]])
    A = np.vstack([np.hstack([-B, np.zeros((len(samples), 1))]), np.hstack([np.eye(nb), -np.ones((nb, 1))])])
    b = np.concatenate([-need, np.zeros(nb)])
    res = linprog(cost, A_ub=A, b_ub=b, bounds=[(0, None)] * (nb + 1), method="highs")
    if not res.success:
        return None
    return res.x[:nb] @ SHAPED_BASIS


def swing_height(p0, r0, p1, r1, patches: Sequence, own: Sequence = ()) -> tuple:
    """``(height, clearance, lift, travel)``: the lift profile keeping the sole ``SWING_CLEARANCE`` above every
    patch of ``patches`` other than ``own`` and ``OWN_CLEARANCE · b(s)`` above the ``own`` ones (the
    lift-off and landing patches), its apex at least ``SWING_MIN_HEIGHT``: the bump with the smallest
    such apex (``lift`` None) if that is at most ``SWING_MAX_HEIGHT``, else the shaped profile
    (:func:`_shaped`) with the lowest peak over the ``TRAVEL`` windows (the bump capped at
    ``SWING_MAX_HEIGHT`` if that fails). ``clearance``: the
    smallest sole gap to a patch other than ``own`` over the imposed phases (inf if none)."""
    p0, r0, p1, r1 = (np.asarray(x, dtype=float) for x in (p0, r0, p1, r1))
    # only patches whose footprint comes near the swing's (a bounding-box test)
    lo = np.minimum(p0, p1)[:2] - 0.2
    hi = np.maximum(p0, p1)[:2] + 0.2
    near = [(pa, any(_same(pa, o) for o in own)) for pa in patches
            if np.all(pa.vertices[:, :2].max(axis=0) >= lo) and np.all(pa.vertices[:, :2].min(axis=0) <= hi)]
    key = (p0.tobytes(), r0.tobytes(), p1.tobytes(), r1.tobytes(), tuple((pa.vertices.tobytes(), o) for pa, o in near))
    if key in _HEIGHTS:
        return _HEIGHTS[key]
    S = CLEARANCE_SAMPLES
    bs = np.array([bump(s)[0] for s in S])

    def needs(travel):
        """The lift needed at each sample, and (sample, gap without lift) over non-own patches."""
        flat = Swing("", 0.0, 1.0, p0, r0, p1, r1, 0.0, travel=travel)
        need = np.full(len(S), -np.inf)
        others = []
        for i, s in enumerate(S):
            p, r, *_ = flat.at_phase(s)
            for pa, own_patch in near:
                g = sole_gap(p, r, pa, EDGE_INSET)
                if g is None:
                    continue
                if not own_patch:
                    others.append((i, g))
                need[i] = max(need[i], (OWN_CLEARANCE * bs[i] if own_patch else SWING_CLEARANCE) - g)
        return need, others

    P = np.polynomial.polynomial
    travel = TRAVEL[0]
    need, others = needs(travel)
    apex = max(SWING_MIN_HEIGHT, float(np.max(need / bs)))
    lift = None
    c = apex * BUMP
    if apex > SWING_MAX_HEIGHT:
        best = None
        mid = np.argmin(np.abs(S - 0.5))
        for tr in TRAVEL:
            nd, ot = needs(tr)
            nd[mid] = max(nd[mid], SWING_MIN_HEIGHT)
            cc = _shaped(S, np.maximum(nd, 0.0))
            if cc is not None:
                peak = float(np.max(P.polyval(np.linspace(0.0, 1.0, 201), cc)))
                if best is None or peak < best[0]:
                    best = (peak, cc, tr, ot)
        if best is not None:
            _, lift, travel, others = best
            c = lift
        else:
            c = SWING_MAX_HEIGHT * BUMP
    hs = P.polyval(S, c)
    height = float(max(np.max(P.polyval(np.linspace(0.0, 1.0, 201), c)), 0.0))
    out = (height, float(min((g + hs[i] for i, g in others), default=float("inf"))), lift, travel)
    if len(_HEIGHTS) > 4096:
        _HEIGHTS.clear()
    _HEIGHTS[key] = out
    return out


# swing_height's results by their inputs: the live viewer rebuilds its motion at every cycle
_HEIGHTS: dict[tuple, tuple] = {}


def plan_swing(foot: str, t0: float, t1: float, p0, r0, p1, r1, patches: Sequence, own: Sequence = ()) -> Swing:
    """The swing from lift-off ``(p0, r0)`` at ``t0`` to landing ``(p1, r1)`` at ``t1`` over
    ``patches``; ``own``: its lift-off and landing patches."""
    h, clearance, lift, travel = swing_height(p0, r0, p1, r1, patches, own)
    return Swing(foot, float(t0), float(t1), np.asarray(p0, float), np.asarray(r0, float), np.asarray(p1, float),
                 np.asarray(r1, float), h, clearance, lift, travel)
