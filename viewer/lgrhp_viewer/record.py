"""Episode records and live cycles → a time-indexed reference motion.

This module is the viewer's (and the whole-body tracking check's) single reading of the planner's
output. It depends on numpy only.

What a cycle holds (the ``lgrhp episode --out`` record, docs/solver.md, formulation 1.2):

* a plan of ``n`` steps, each of 3 phases ``[pre-swing double support, swing, landing double
  support]`` with ``KNOTS_PER_PHASE = 8`` knots per phase and one final knot: ``24 n + 1`` knots, each
  with the CoM ``com``, its velocity ``com_vel``, the centroidal angular momentum ``ang_mom`` and the
  world-frame forces of the 4 sole corners of each foot (front-left, front-right, rear-left,
  rear-right: ``p ± 0.11 t_x ± 0.06 t_y`` in the frame of the patch the foot stands on);
* the feet at the start of the cycle and the patches they stand on, the swinging foot, the patches
  of the horizon (the first step lands on ``horizon[0]`` at ``plan.landings[0]``).

Only the first step of a cycle is executed: knots ``0..24`` of cycle ``r`` span ``[T_r, T_r +
motion_s]``, and cycle ``r + 1`` starts from knot 24 of cycle ``r``. Knot ``k`` of phase ``j`` (``k =
8 j + i``, ``i = 0..7``) is at ``T_r + sum(d_0..d_{j-1}) + i d_j / 8``; knot ``24`` at the end of the step.

The public API:

* :func:`load_record` / :func:`episode_from_json` → :class:`Episode` (raise :class:`RecordError`
  with the JSON path of the first malformed field);
* :func:`cycle_from_message` builds a :class:`Cycle` from a WebSocket ``cycle`` message and the
  session's :class:`Terrain`;
* :class:`ReferenceMotion` (``Episode.reference()`` or ``ReferenceMotion(cycles)``): the executed
  motion; ``sample(t)`` gives an :class:`Instant` (CoM, feet poses with the swing arc, contacts,
  forces, corner positions) at any time, ``knot_instants()`` one per executed knot, exactly at the
  planner's knots;
* the swing foot's trajectory comes from :mod:`lgrhp_viewer.swing` (the tracker's too):
  ``ReferenceMotion.swings`` holds one :class:`lgrhp_viewer.swing.Swing` per executed cycle.

Coordinates: world frame, ``z`` up, metres, seconds, newtons. Rotations are 3×3 matrices whose columns
are the sole's ``(t_x, t_y, n)``; :func:`lgrhp_viewer.geometry.quat_from_matrix` gives ``wxyz``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .geometry import unit
from .swing import FOOT_HALF_LENGTH, FOOT_HALF_WIDTH, Swing, plan_swing

KNOTS_PER_PHASE = 8
PHASES_PER_STEP = 3
KNOTS_PER_STEP = KNOTS_PER_PHASE * PHASES_PER_STEP  # 24
FEET = ("left", "right")
CORNER_NAMES = ("front-left", "front-right", "rear-left", "rear-right")
# (sign along t_x, sign along t_y) of the corners, in CORNER_NAMES order
CORNER_SIGNS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
PHASE_NAMES = ("pre_swing", "swing", "landing")
# statuses whose first step is executed (the planner's `converged` flag)
EXECUTING_STATUSES = ("converged", "near_optimal")


class RecordError(ValueError):
    """A record (or a protocol cycle) that cannot be read; the message names the field."""


# --------------------------------------------------------------------------------------------
# checked access to JSON


def _get(obj: Any, key: str, path: str) -> Any:
    if not isinstance(obj, dict):
        raise RecordError(f"{path}: expected an object, got {type(obj).__name__}")
    if key not in obj:
        raise RecordError(f"{path}: missing field \"{key}\"")
    return obj[key]


def _num(v: Any, path: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise RecordError(f"{path}: expected a number, got {json.dumps(v)[:60]}")
    f = float(v)
    if not math.isfinite(f):
        raise RecordError(f"{path}: not a finite number ({v})")
    return f


def _opt_num(v: Any, path: str) -> float | None:
    return None if v is None else _num(v, path)


def _vec(v: Any, n: int, path: str) -> np.ndarray:
    if not isinstance(v, list) or len(v) != n:
        raise RecordError(f"{path}: expected {n} numbers, got {json.dumps(v)[:60]}")
    return np.array([_num(x, f"{path}[{i}]") for i, x in enumerate(v)])


def _list(v: Any, path: str) -> list:
    if not isinstance(v, list):
        raise RecordError(f"{path}: expected an array, got {type(v).__name__}")
    return v


def _foot(v: Any, path: str) -> str:
    if v not in FEET:
        raise RecordError(f"{path}: expected \"left\" or \"right\", got {json.dumps(v)[:40]}")
    return v


# --------------------------------------------------------------------------------------------
# terrain


@dataclass(frozen=True)
class Patch:
    """A contact patch: 4 vertices p1 (x+,y+), p2 (x-,y+), p3 (x-,y-), p4 (x+,y-).

    Its frame is the terrain crate's: ``t_x = unit(p1 - p2)``, ``n = unit(t_x × unit(p2 - p3))``,
    ``t_y = n × t_x``; ``rotation`` has columns ``(t_x, t_y, n)``.
    """

    vertices: np.ndarray  # (4, 3)

    @staticmethod
    def from_json(v: Any, path: str) -> "Patch":
        vs = _list(v, path)
        if len(vs) != 4:
            raise RecordError(f"{path}: a patch needs 4 vertices, got {len(vs)}")
        verts = np.array([_vec(p, 3, f"{path}[{i}]") for i, p in enumerate(vs)])
        patch = Patch(verts)
        try:
            r = patch.rotation
        except ValueError as e:
            raise RecordError(f"{path}: degenerate patch ({e})") from None
        if r[2, 2] <= 0.1:
            raise RecordError(f"{path}: patch normal points down or is too steep")
        return patch

    @property
    def tx(self) -> np.ndarray:
        return unit(self.vertices[0] - self.vertices[1])

    @property
    def normal(self) -> np.ndarray:
        return unit(np.cross(self.tx, unit(self.vertices[1] - self.vertices[2])))

    @property
    def ty(self) -> np.ndarray:
        return np.cross(self.normal, self.tx)

    @property
    def rotation(self) -> np.ndarray:
        return np.column_stack([self.tx, self.ty, self.normal])

    @property
    def centre(self) -> np.ndarray:
        return self.vertices.mean(axis=0)

    @property
    def slope(self) -> float:
        """Angle (rad) between the patch normal and +z."""
        return float(np.arccos(np.clip(self.normal[2], -1.0, 1.0)))

    def foot_corners(self, p: np.ndarray) -> np.ndarray:
        """World positions (4, 3) of the sole corners of a foot centred at ``p`` on this patch."""
        return foot_corners(p, self.rotation)


def foot_corners(p: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Corners (4, 3), in CORNER_NAMES order, of a sole centred at ``p`` with orientation ``rotation``."""
    tx, ty = rotation[:, 0], rotation[:, 1]
    return np.array(
        [np.asarray(p) + sx * FOOT_HALF_LENGTH * tx + sy * FOOT_HALF_WIDTH * ty for sx, sy in CORNER_SIGNS]
    )


@dataclass
class Terrain:
    """A terrain file: the start (patches and feet), the row of contact patches, the goal."""

    name: str
    patches: list[Patch]
    start_patches: dict[str, Patch]
    start_feet: dict[str, np.ndarray]
    start_swing: str
    start_com: np.ndarray
    goal: np.ndarray

    @staticmethod
    def from_json(t: Any, path: str = "terrain") -> "Terrain":
        start = _get(t, "start", path)
        sp = f"{path}.start"
        feet = _get(start, "feet", sp)
        name = t.get("name", "") if isinstance(t, dict) else ""
        return Terrain(
            name=str(name),
            patches=[Patch.from_json(p, f"{path}.patches[{i}]") for i, p in enumerate(_list(_get(t, "patches", path), f"{path}.patches"))],
            start_patches={f: Patch.from_json(_get(start, f"{f}_patch", sp), f"{sp}.{f}_patch") for f in FEET},
            start_feet={f: _vec(_get(feet, f, f"{sp}.feet"), 3, f"{sp}.feet.{f}") for f in FEET},
            start_swing=_foot(start.get("swing", "left"), f"{sp}.swing"),
            start_com=_vec(start.get("com", [0.0, 0.0, 0.75]), 3, f"{sp}.com"),
            goal=np.array([_num(x, f"{path}.goal[{i}]") for i, x in enumerate(_list(_get(t, "goal", path), f"{path}.goal"))]),
        )

    def patch_list(self) -> list[Patch]:
        """The start patches and the row."""
        return [p for _, p in self.all_patches()]

    def all_patches(self) -> list[tuple[str, Patch]]:
        """``(name, patch)`` of the start patches and the row, named as in the scene."""
        out = [("start_left", self.start_patches["left"]), ("start_right", self.start_patches["right"])]
        out += [(f"patch_{i:03d}", p) for i, p in enumerate(self.patches)]
        return out

    def support_patches(self, cycle: int, swing: str) -> dict[str, Patch]:
        """The patches the feet stand on at the start of cycle ``cycle`` (the swing foot lifts off
        patch ``cycle - 2``, the stance foot stands on ``cycle - 1``; the start patches before that)."""
        stance = other(swing)
        out = {}
        for foot, idx in ((swing, cycle - 2), (stance, cycle - 1)):
            if idx >= 0:
                if idx >= len(self.patches):
                    raise RecordError(f"cycle {cycle}: the terrain has no patch {idx}")
                out[foot] = self.patches[idx]
            else:
                out[foot] = self.start_patches[foot]
        return out


def other(foot: str) -> str:
    """The other foot."""
    return "right" if foot == "left" else "left"


# --------------------------------------------------------------------------------------------
# plans and cycles


@dataclass
class Plan:
    """A cycle's plan: ``3 n`` phase durations, ``n`` landings, ``24 n + 1`` knots."""

    durations: np.ndarray  # (3n,)
    landings: np.ndarray  # (n, 3)
    com: np.ndarray  # (K, 3)
    com_vel: np.ndarray  # (K, 3)
    ang_mom: np.ndarray  # (K, 3)
    forces: np.ndarray  # (K, 2, 4, 3): [knot, foot (0 left, 1 right), corner, xyz]

    @property
    def steps(self) -> int:
        return len(self.landings)

    @staticmethod
    def from_json(p: Any, path: str) -> "Plan":
        durs = np.array([_num(d, f"{path}.durations[{i}]") for i, d in enumerate(_list(_get(p, "durations", path), f"{path}.durations"))])
        lands = _list(_get(p, "landings", path), f"{path}.landings")
        knots = _list(_get(p, "knots", path), f"{path}.knots")
        n = len(lands)
        if n < 1:
            raise RecordError(f"{path}.landings: a plan has at least one step")
        if len(durs) != 3 * n:
            raise RecordError(f"{path}.durations: {len(durs)} durations for {n} steps (expected {3 * n})")
        if len(knots) != KNOTS_PER_STEP * n + 1:
            raise RecordError(f"{path}.knots: {len(knots)} knots for {n} steps (expected {KNOTS_PER_STEP * n + 1})")
        if np.any(durs <= 0):
            raise RecordError(f"{path}.durations: every phase duration must be positive")
        K = len(knots)
        com = np.zeros((K, 3))
        vel = np.zeros((K, 3))
        am = np.zeros((K, 3))
        forces = np.zeros((K, 2, 4, 3))
        for k, kn in enumerate(knots):
            kp = f"{path}.knots[{k}]"
            com[k] = _vec(_get(kn, "com", kp), 3, f"{kp}.com")
            vel[k] = _vec(_get(kn, "com_vel", kp), 3, f"{kp}.com_vel")
            am[k] = _vec(_get(kn, "ang_mom", kp), 3, f"{kp}.ang_mom")
            fo = _get(kn, "forces", kp)
            for j, foot in enumerate(FEET):
                fl = _list(_get(fo, foot, f"{kp}.forces"), f"{kp}.forces.{foot}")
                if len(fl) not in (0, 4):
                    raise RecordError(f"{kp}.forces.{foot}: expected 4 corner forces (or none), got {len(fl)}")
                for c, f in enumerate(fl):
                    forces[k, j, c] = _vec(f, 3, f"{kp}.forces.{foot}[{c}]")
        return Plan(
            durations=durs,
            landings=np.array([_vec(l, 3, f"{path}.landings[{i}]") for i, l in enumerate(lands)]),
            com=com,
            com_vel=vel,
            ang_mom=am,
            forces=forces,
        )

    def knot_times(self) -> np.ndarray:
        """Times (s) of the knots from the start of the cycle."""
        starts = np.concatenate([[0.0], np.cumsum(self.durations)])
        t = np.empty(len(self.com))
        for j, d in enumerate(self.durations):
            for i in range(KNOTS_PER_PHASE):
                t[j * KNOTS_PER_PHASE + i] = starts[j] + i * d / KNOTS_PER_PHASE
        t[-1] = starts[-1]
        return t

    def step_duration(self, step: int = 0) -> float:
        return float(np.sum(self.durations[3 * step : 3 * step + 3]))


@dataclass
class LocalObjective:
    """The oracle's prediction for an LG-RHP cycle: the state at the end of the first step, its
    landing point and phase durations."""

    com: np.ndarray
    com_vel: np.ndarray
    landing: np.ndarray
    durations: np.ndarray | None = None

    @staticmethod
    def from_json(v: Any, path: str) -> "LocalObjective | None":
        if v is None:
            return None
        d = v.get("durations") if isinstance(v, dict) else None
        return LocalObjective(
            com=_vec(_get(v, "com", path), 3, f"{path}.com"),
            com_vel=_vec(_get(v, "com_vel", path), 3, f"{path}.com_vel"),
            landing=_vec(_get(v, "landing", path), 3, f"{path}.landing"),
            durations=None if d is None else np.array([_num(x, f"{path}.durations[{i}]") for i, x in enumerate(_list(d, f"{path}.durations"))]),
        )


@dataclass
class Cycle:
    """One planned cycle, from a record or from a WebSocket ``cycle`` message."""

    index: int
    swing: str
    feet: dict[str, np.ndarray]  # foot positions at the start of the cycle
    patches: dict[str, Patch]  # patches the feet stand on at the start of the cycle
    horizon: list[Patch]  # patches of the horizon; the first step lands on horizon[0]
    status: str
    plan: Plan | None
    compute_s: float
    budget_s: float | None
    online: bool | None
    motion_s: float
    local_objective: LocalObjective | None = None
    horizon_indices: list[int] | None = None
    iterations: int | None = None
    extra: dict = field(default_factory=dict)

    @property
    def stance(self) -> str:
        return other(self.swing)

    @property
    def executes(self) -> bool:
        """Whether the first step of the plan is executed."""
        return self.plan is not None and self.status in EXECUTING_STATUSES

    @property
    def over_budget(self) -> bool:
        """Scored and slower than its budget."""
        return self.budget_s is not None and self.compute_s > self.budget_s

    @property
    def landing(self) -> np.ndarray | None:
        """The TO's landing point of the executed step."""
        return None if self.plan is None else self.plan.landings[0]


def _cycle_from_record(c: Any, path: str) -> Cycle:
    prob = _get(c, "problem", path)
    res = _get(c, "result", path)
    pp, rp = f"{path}.problem", f"{path}.result"
    status = _get(res, "status", rp)
    if not isinstance(status, str):
        raise RecordError(f"{rp}.status: expected a string")
    plan_json = res.get("plan") if isinstance(res, dict) else None
    online = c.get("online")
    if online is not None and not isinstance(online, bool):
        raise RecordError(f"{path}.online: expected true, false or null")
    feet = _get(prob, "feet", pp)
    idx = _get(c, "index", path)
    if not isinstance(idx, int) or isinstance(idx, bool) or idx < 0:
        raise RecordError(f"{path}.index: expected a non-negative integer")
    return Cycle(
        index=idx,
        swing=_foot(_get(prob, "swing", pp), f"{pp}.swing"),
        feet={f: _vec(_get(feet, f, f"{pp}.feet"), 3, f"{pp}.feet.{f}") for f in FEET},
        patches={f: Patch.from_json(_get(prob, f"{f}_patch", pp), f"{pp}.{f}_patch") for f in FEET},
        horizon=[Patch.from_json(h, f"{pp}.horizon[{i}]") for i, h in enumerate(_list(_get(prob, "horizon", pp), f"{pp}.horizon"))],
        status=status,
        plan=None if plan_json is None else Plan.from_json(plan_json, f"{rp}.plan"),
        compute_s=_num(_get(c, "compute_s", path), f"{path}.compute_s"),
        budget_s=_opt_num(c.get("budget_s"), f"{path}.budget_s"),
        online=online,
        motion_s=_num(c.get("motion_s", 0.0), f"{path}.motion_s"),
        local_objective=LocalObjective.from_json(prob.get("local_objective"), f"{pp}.local_objective"),
        iterations=res.get("iterations") if isinstance(res.get("iterations"), int) else None,
    )


def cycle_from_message(c: Any, terrain: Terrain, path: str = "cycle") -> Cycle:
    """A :class:`Cycle` from the ``cycle`` object of a WebSocket ``cycle`` message (or of the
    ``cycles`` of a ``session`` message) and the session's terrain at that time."""
    idx = _get(c, "index", path)
    if not isinstance(idx, int) or isinstance(idx, bool) or idx < 0:
        raise RecordError(f"{path}.index: expected a non-negative integer")
    swing = _foot(_get(c, "swing", path), f"{path}.swing")
    horizon_idx = [int(_num(h, f"{path}.horizon[{i}]")) for i, h in enumerate(_list(_get(c, "horizon", path), f"{path}.horizon"))]
    for h in horizon_idx:
        if not 0 <= h < len(terrain.patches):
            raise RecordError(f"{path}.horizon: patch {h} is not in the terrain ({len(terrain.patches)} patches)")
    feet = _get(c, "feet", path)
    status = _get(c, "status", path)
    plan_json = c.get("plan")
    converged = c.get("converged")
    plan = None if plan_json is None else Plan.from_json(plan_json, f"{path}.plan")
    if converged is False:
        # the server's flag is authoritative: a non-converged plan is shown but not executed
        status = status if status not in EXECUTING_STATUSES else "not_converged"
    return Cycle(
        index=idx,
        swing=swing,
        feet={f: _vec(_get(feet, f, f"{path}.feet"), 3, f"{path}.feet.{f}") for f in FEET},
        patches=terrain.support_patches(idx, swing),
        horizon=[terrain.patches[h] for h in horizon_idx],
        status=str(status),
        plan=plan,
        compute_s=_num(_get(c, "compute_s", path), f"{path}.compute_s"),
        budget_s=_opt_num(c.get("budget_s"), f"{path}.budget_s"),
        online=c.get("online"),
        motion_s=_num(c.get("motion_s", 0.0), f"{path}.motion_s"),
        horizon_indices=horizon_idx,
        iterations=c.get("iterations") if isinstance(c.get("iterations"), int) else None,
        extra={k: c.get(k) for k in ("queue_s", "work_s", "predict_s") if k in c},
        local_objective=LocalObjective.from_json(c.get("local_objective"), f"{path}.local_objective"),
    )


@dataclass
class Episode:
    """An episode record (``lgrhp episode --out``)."""

    cycles: list[Cycle]
    terrain: Terrain
    method: str
    config: dict
    summary: dict
    source: str = ""

    def reference(self) -> "ReferenceMotion":
        """The executed motion of the episode (swings clear of every patch of the terrain)."""
        return ReferenceMotion(self.cycles, self.terrain.patch_list())


def episode_from_json(obj: Any, source: str = "record") -> Episode:
    """Read an episode record (already parsed JSON). Raises :class:`RecordError`."""
    if not isinstance(obj, dict):
        raise RecordError(f"{source}: an episode record is a JSON object, got {type(obj).__name__}")
    if "cycles" not in obj and "record" in obj and isinstance(obj["record"], dict):
        obj = obj["record"]  # GET /api/episodes/{id} wraps the record
    version = _get(obj, "version", "record")
    if version != 1:
        raise RecordError(f"record.version: this viewer reads version 1 records, got {json.dumps(version)}")
    cycles = [_cycle_from_record(c, f"record.cycles[{i}]") for i, c in enumerate(_list(_get(obj, "cycles", "record"), "record.cycles"))]
    for i, c in enumerate(cycles):
        if c.index != i:
            raise RecordError(f"record.cycles[{i}].index: expected {i}, got {c.index}")
    method = obj.get("method", "")
    return Episode(
        cycles=cycles,
        terrain=Terrain.from_json(_get(obj, "terrain", "record"), "record.terrain"),
        method=method if isinstance(method, str) else json.dumps(method),
        config=obj.get("config") if isinstance(obj.get("config"), dict) else {},
        summary=obj.get("summary") if isinstance(obj.get("summary"), dict) else {},
        source=source,
    )


def load_record(path: str | Path) -> Episode:
    """Read an episode record file. Raises :class:`RecordError` with a readable message."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise RecordError(f"cannot read the record {p}: {e.strerror or e}") from None
    except UnicodeDecodeError:
        raise RecordError(f"{p}: not a UTF-8 text file") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as e:
        raise RecordError(f"{p}: not valid JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    return episode_from_json(obj, source=str(p))


# --------------------------------------------------------------------------------------------
# the reference motion


@dataclass
class Instant:
    """The reference at one time: what the whole-body IK and the scene need."""

    t: float
    cycle: int  # index of the cycle whose executed step contains t
    phase: str  # one of PHASE_NAMES
    knot: float  # knot coordinate within the cycle's step, in [0, 24]
    com: np.ndarray
    com_vel: np.ndarray
    ang_mom: np.ndarray
    feet: dict[str, np.ndarray]  # sole centre positions
    rotations: dict[str, np.ndarray]  # sole orientations, columns (t_x, t_y, n)
    contact: dict[str, bool]  # foot in contact
    forces: np.ndarray  # (2, 4, 3), world frame, left then right
    swing: str
    swing_s: float | None  # progress of the swing in [0, 1], None in double support

    def corners(self) -> np.ndarray:
        """Corner positions (2, 4, 3) of both soles."""
        return np.array([foot_corners(self.feet[f], self.rotations[f]) for f in FEET])


class ReferenceMotion:
    """The executed motion of a sequence of cycles (their first steps, back to back).

    Attributes (over the executed knots, the shared knot between two cycles kept once, the later
    cycle's): ``times`` (N,), ``com``, ``com_vel``, ``ang_mom`` (N, 3), ``forces`` (N, 2, 4, 3),
    ``cycle_of`` (N,), ``knot_of`` (N,), ``cycle_start`` (dict: cycle index → start time) and
    ``swings`` (dict: cycle index → :class:`lgrhp_viewer.swing.Swing`, clear of ``patches``: the
    terrain's, or without them every patch the cycles name).
    """

    def __init__(self, cycles: Sequence[Cycle], patches: Sequence[Patch] | None = None):
        self.cycles: list[Cycle] = []
        for c in cycles:
            if not c.executes:
                break
            self.cycles.append(c)
        self.cycle_start: dict[int, float] = {}
        self._knot_t: dict[int, np.ndarray] = {}
        times, com, vel, am, forces, cyc, kn = [], [], [], [], [], [], []
        t0 = 0.0
        for n, c in enumerate(self.cycles):
            assert c.plan is not None
            kt = c.plan.knot_times()[: KNOTS_PER_STEP + 1]
            self.cycle_start[c.index] = t0
            self._knot_t[c.index] = t0 + kt
            last = n == len(self.cycles) - 1
            upto = KNOTS_PER_STEP + 1 if last else KNOTS_PER_STEP
            for k in range(upto):
                times.append(t0 + kt[k])
                com.append(c.plan.com[k])
                vel.append(c.plan.com_vel[k])
                am.append(c.plan.ang_mom[k])
                forces.append(c.plan.forces[k])
                cyc.append(c.index)
                kn.append(k)
            t0 += kt[-1]
        self.times = np.array(times)
        self.com = np.array(com).reshape(-1, 3)
        self.com_vel = np.array(vel).reshape(-1, 3)
        self.ang_mom = np.array(am).reshape(-1, 3)
        self.forces = np.array(forces).reshape(-1, 2, 4, 3)
        self.cycle_of = np.array(cyc, dtype=int)
        self.knot_of = np.array(kn, dtype=int)
        self.duration = t0
        if patches is None:
            patches = _cycle_patches(self.cycles)
        self.patches = list(patches)
        self.swings: dict[int, Swing] = {}
        for c in self.cycles:
            sw = c.swing
            land = c.horizon[0] if c.horizon else c.patches[sw]
            kt = self._knot_t[c.index]
            self.swings[c.index] = plan_swing(
                sw, kt[KNOTS_PER_PHASE], kt[2 * KNOTS_PER_PHASE], c.feet[sw], c.patches[sw].rotation,
                c.plan.landings[0], land.rotation, self.patches, own=(c.patches[sw], land),
            )

    def __len__(self) -> int:
        return len(self.cycles)

    @property
    def empty(self) -> bool:
        return not self.cycles

    def cycle_at(self, t: float) -> Cycle:
        """The cycle whose executed step contains ``t`` (clamped to the motion)."""
        if self.empty:
            raise ValueError("the motion has no executed cycle")
        chosen = self.cycles[0]
        for c in self.cycles:
            if self.cycle_start[c.index] <= t + 1e-12:
                chosen = c
        return chosen

    def _by_index(self, index: int) -> Cycle:
        for c in self.cycles:
            if c.index == index:
                return c
        raise KeyError(f"cycle {index} is not executed in this motion")

    def instant_at_knot(self, cycle_index: int, k: int) -> Instant:
        """The reference exactly at knot ``k`` (0..24) of an executed cycle."""
        c = self._by_index(cycle_index)
        assert c.plan is not None
        if not 0 <= k <= KNOTS_PER_STEP:
            raise ValueError(f"knot {k} is not in the executed step (0..{KNOTS_PER_STEP})")
        return self._instant(c, float(k), float(self._knot_t[c.index][k]), c.plan.com[k], c.plan.com_vel[k], c.plan.ang_mom[k], c.plan.forces[k])

    def knot_instants(self) -> list[Instant]:
        """One instant per executed knot: 25 per cycle (knot 24 of a cycle and knot 0 of the next
        are the same time, both kept)."""
        return [self.instant_at_knot(c.index, k) for c in self.cycles for k in range(KNOTS_PER_STEP + 1)]

    def sample(self, t: float) -> Instant:
        """The reference at time ``t`` (clamped to ``[0, duration]``): CoM by cubic Hermite
        interpolation of the knots' positions and velocities, forces linearly, feet from the contact
        schedule and the swing arc."""
        c = self.cycle_at(t)
        assert c.plan is not None
        kt = self._knot_t[c.index]
        t = float(min(max(t, kt[0]), kt[-1]))
        k = int(np.searchsorted(kt, t, side="right") - 1)
        k = min(max(k, 0), KNOTS_PER_STEP - 1)
        h = kt[k + 1] - kt[k]
        u = 0.0 if h <= 0 else (t - kt[k]) / h
        p0, p1 = c.plan.com[k], c.plan.com[k + 1]
        v0, v1 = c.plan.com_vel[k], c.plan.com_vel[k + 1]
        h00 = 2 * u**3 - 3 * u**2 + 1
        h10 = u**3 - 2 * u**2 + u
        h01 = -2 * u**3 + 3 * u**2
        h11 = u**3 - u**2
        com = h00 * p0 + h10 * h * v0 + h01 * p1 + h11 * h * v1
        dh00 = (6 * u**2 - 6 * u) / h if h > 0 else 0.0
        dh10 = 3 * u**2 - 4 * u + 1
        dh01 = (-6 * u**2 + 6 * u) / h if h > 0 else 0.0
        dh11 = 3 * u**2 - 2 * u
        vel = dh00 * p0 + dh10 * v0 + dh01 * p1 + dh11 * v1
        am = (1 - u) * c.plan.ang_mom[k] + u * c.plan.ang_mom[k + 1]
        # forces are held within a phase's contact set: interpolate only between knots of the same phase
        same_phase = (k // KNOTS_PER_PHASE) == ((k + 1) // KNOTS_PER_PHASE) or k + 1 == KNOTS_PER_STEP
        f = (1 - u) * c.plan.forces[k] + u * c.plan.forces[k + 1] if same_phase else c.plan.forces[k]
        return self._instant(c, k + u, t, com, vel, am, f)

    def _instant(self, c: Cycle, knot: float, t: float, com, vel, am, forces) -> Instant:
        assert c.plan is not None
        phase_i = min(int(knot // KNOTS_PER_PHASE), PHASES_PER_STEP - 1)
        sw, st = c.swing, c.stance
        feet = {st: c.feet[st].copy()}
        rots = {st: c.patches[st].rotation}
        land_p = c.plan.landings[0]
        land_r = c.horizon[0].rotation if c.horizon else c.patches[sw].rotation
        swing_s = None
        if phase_i == 0:
            feet[sw], rots[sw] = c.feet[sw].copy(), c.patches[sw].rotation
            contact = {sw: True, st: True}
        elif phase_i == 1:
            # the swing phase covers knot coordinates [8, 16); 16 is landing
            swing = self.swings[c.index]
            swing_s = swing.phase(t)
            feet[sw], rots[sw] = swing.at_phase(swing_s)[:2]
            contact = {sw: False, st: True}
        else:
            feet[sw], rots[sw] = np.array(land_p, dtype=float), land_r
            contact = {sw: True, st: True}
        return Instant(
            t=float(t),
            cycle=c.index,
            phase=PHASE_NAMES[phase_i],
            knot=float(knot),
            com=np.asarray(com, dtype=float),
            com_vel=np.asarray(vel, dtype=float),
            ang_mom=np.asarray(am, dtype=float),
            feet=feet,
            rotations=rots,
            contact=contact,
            forces=np.asarray(forces, dtype=float),
            swing=sw,
            swing_s=swing_s,
        )

    def times_for(self, rate_hz: float) -> np.ndarray:
        """Evenly spaced times over the motion at ``rate_hz`` (the last one at the end)."""
        if self.empty:
            return np.zeros(0)
        n = max(int(math.ceil(self.duration * rate_hz)), 1)
        return np.linspace(0.0, self.duration, n + 1)


def _cycle_patches(cycles: Iterable[Cycle]) -> list[Patch]:
    """Every patch the cycles name (feet's and horizons'), each once."""
    out: list[Patch] = []
    for c in cycles:
        for p in list(c.patches.values()) + list(c.horizon):
            if not any(np.array_equal(p.vertices, q.vertices) for q in out):
                out.append(p)
    return out


def planned_com(cycle: Cycle) -> np.ndarray:
    """The CoM (K, 3) over the whole planned horizon of a cycle (empty without a plan)."""
    return np.zeros((0, 3)) if cycle.plan is None else cycle.plan.com


def iter_executed(cycles: Iterable[Cycle]) -> Iterable[Cycle]:
    """The cycles up to (not including) the first one that does not execute."""
    for c in cycles:
        if not c.executes:
            return
        yield c
