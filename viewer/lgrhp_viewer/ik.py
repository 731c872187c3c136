"""Talos (from the installed example-robot-data) and whole-body inverse kinematics with Pinocchio.

The robot files are read from the installed ``example-robot-data`` package (never copied into the
repository): ``<site-packages>/cmeel.prefix/share/example-robot-data/robots/talos_data/``.

The IK places the CoM and both soles:

* tasks: the CoM position (3), the pose of ``left_sole_link`` and of ``right_sole_link`` (6 each:
  the SE(3) log of the error, in the sole frame); the soles' frames are put on the planner's contact
  points with the orientation of the patch, columns ``(t_x, t_y, n)``;
* unknowns: the floating base, both legs and the torso (20 of Talos's 38 velocity dofs); arms, head
  and grippers stay in the ``half_sitting`` posture of the SRDF;
* damped least squares (Gauss-Newton) on the 15 task rows, with a posture term (towards
  ``half_sitting``, the base upright and turned like the feet) projected into the null space of the
  tasks, so that it does not bias the solution; joint limits are enforced by clamping after each step.

A target counts as **reached** when the CoM error is at most ``com_tol`` (1 mm), each sole's position
error at most ``pos_tol`` (1 mm) and its orientation error at most ``rot_tol`` (1°).

API::

    talos = Talos.load()                   # raises TalosNotFound with a readable message
    ik = WholeBodyIK(talos)
    res = ik.solve(com, {"left": (p_l, R_l), "right": (p_r, R_r)}, q0=None)
    res.q, res.reached, res.com_error, res.pos_error["left"], res.rot_error["left"]
    res = ik.solve_instant(instant, q0=previous.q)    # an Instant of lgrhp_viewer.record
"""

from __future__ import annotations

import importlib.metadata
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .geometry import yaw_matrix

FEET = ("left", "right")
SOLE_FRAMES = {"left": "left_sole_link", "right": "right_sole_link"}
# joints the IK moves besides the floating base
ACTIVE_JOINT_PREFIXES = ("leg_left_", "leg_right_", "torso_")
COM_TOL = 1e-3
POS_TOL = 1e-3
ROT_TOL = np.deg2rad(1.0)


class TalosNotFound(RuntimeError):
    """The Talos files of example-robot-data are not installed."""


@dataclass(frozen=True)
class TalosFiles:
    share: Path  # <cmeel.prefix>/share: the root of package:// URIs
    urdf: Path
    srdf: Path


def talos_files() -> TalosFiles:
    """Where the installed example-robot-data keeps Talos (``talos_reduced.urdf``)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise TalosNotFound(
            "the Python package example-robot-data is not installed (pip install example-robot-data==6.0.0)"
        ) from None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    root = share / "example-robot-data" / "robots" / "talos_data"
    files = TalosFiles(share, root / "robots" / "talos_reduced.urdf", root / "srdf" / "talos.srdf")
    for p in (files.urdf, files.srdf):
        if not p.is_file():
            raise TalosNotFound(f"example-robot-data is installed but {p} is missing")
    return files


class Talos:
    """Pinocchio models of Talos (reduced): kinematics, visuals, the half-sitting posture."""

    def __init__(self, files: TalosFiles):
        import pinocchio as pin

        self.pin = pin
        self.files = files
        self.model, self.collision_model, self.visual_model = pin.buildModelsFromUrdf(
            str(files.urdf), package_dirs=[str(files.share)], root_joint=pin.JointModelFreeFlyer()
        )
        pin.loadReferenceConfigurations(self.model, str(files.srdf), False)
        self.q_half_sitting = np.array(self.model.referenceConfigurations["half_sitting"])
        self.data = self.model.createData()
        self.visual_data = self.visual_model.createData() if hasattr(self.visual_model, "createData") else pin.GeometryData(self.visual_model)
        self.sole_ids = {f: self.model.getFrameId(SOLE_FRAMES[f]) for f in FEET}
        # the base height and CoM offset of the half-sitting posture, soles on z = 0
        pin.forwardKinematics(self.model, self.data, self.q_half_sitting)
        pin.updateFramePlacements(self.model, self.data)
        self.com_half_sitting = np.array(pin.centerOfMass(self.model, self.data, self.q_half_sitting))
        sole_z = np.mean([self.data.oMf[i].translation[2] for i in self.sole_ids.values()])
        self.base_above_com = float(self.q_half_sitting[2] - self.com_half_sitting[2])
        self.com_height_half_sitting = float(self.com_half_sitting[2] - sole_z)
        # velocity indices of the dofs the IK moves
        idx = list(range(6))
        for j in range(2, self.model.njoints):
            name = self.model.names[j]
            if name.startswith(ACTIVE_JOINT_PREFIXES):
                jm = self.model.joints[j]
                idx.extend(range(jm.idx_v, jm.idx_v + jm.nv))
        self.active_v = np.array(sorted(idx))

    @staticmethod
    def load() -> "Talos":
        return Talos(talos_files())

    @property
    def mass(self) -> float:
        return float(sum(i.mass for i in self.model.inertias))

    def sole_placement(self, q: np.ndarray, foot: str) -> tuple[np.ndarray, np.ndarray]:
        """``(position, rotation)`` of a sole frame at configuration ``q``."""
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        m = self.data.oMf[self.sole_ids[foot]]
        return np.array(m.translation), np.array(m.rotation)

    def com(self, q: np.ndarray) -> np.ndarray:
        return np.array(self.pin.centerOfMass(self.model, self.data, q))

    def visual_placements(self, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """World ``(position, rotation)`` of every visual geometry at ``q`` (visual_model order)."""
        pin = self.pin
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateGeometryPlacements(self.model, self.data, self.visual_model, self.visual_data)
        return [(np.array(m.translation), np.array(m.rotation)) for m in self.visual_data.oMg]


@dataclass
class IKResult:
    q: np.ndarray
    com_error: float  # |c(q) - c*| (m)
    pos_error: dict[str, float]  # sole position error (m)
    rot_error: dict[str, float]  # sole orientation error (rad)
    iterations: int
    reached: bool  # within the tolerances
    clamped: list[str] = field(default_factory=list)  # joints held at a limit at the end

    @property
    def max_pos_error(self) -> float:
        return max(self.com_error, *self.pos_error.values())

    @property
    def max_rot_error(self) -> float:
        return max(self.rot_error.values())


class WholeBodyIK:
    """Damped least-squares whole-body IK on the CoM and both soles (see the module docs)."""

    def __init__(
        self,
        talos: Talos | None = None,
        *,
        damping: float = 1e-10,
        max_iterations: int = 80,
        stop_error: float = 1e-9,
        posture_gain: float = 0.3,
        posture_tol: float = 1e-4,
        base_tilt_weight: float = 30.0,
        torso_weight: float = 10.0,
        com_tol: float = COM_TOL,
        pos_tol: float = POS_TOL,
        rot_tol: float = ROT_TOL,
    ):
        self.talos = talos or Talos.load()
        self.damping = damping
        self.max_iterations = max_iterations
        self.stop_error = stop_error
        self.posture_gain = posture_gain
        self.posture_tol = posture_tol
        self.com_tol, self.pos_tol, self.rot_tol = com_tol, pos_tol, rot_tol
        m = self.talos.model
        self._lo = np.array(m.lowerPositionLimit)
        self._hi = np.array(m.upperPositionLimit)
        self._lo[:7] = -np.inf
        self._hi[:7] = np.inf
        # cost of moving each active dof (the base's roll and pitch and the torso are expensive, so
        # the legs do the work); velocity order: base xyz, base rotation, legs, torso
        w = np.ones(len(self.talos.active_v))
        w[3:5] = base_tilt_weight
        names = [self._dof_name(v) for v in self.talos.active_v]
        for i, n in enumerate(names):
            if n.startswith("torso_"):
                w[i] = torso_weight
        self._w_isqrt = 1.0 / np.sqrt(w)

    def _dof_name(self, v: int) -> str:
        m = self.talos.model
        for j in range(1, m.njoints):
            jm = m.joints[j]
            if jm.idx_v <= v < jm.idx_v + jm.nv:
                return m.names[j]
        return ""

    def _update_limits(self, q: np.ndarray) -> None:
        """Velocity-indexed flags of the 1-dof joints at their lower / upper limit."""
        m = self.talos.model
        lo = np.zeros(m.nv, dtype=bool)
        hi = np.zeros(m.nv, dtype=bool)
        for j in range(2, m.njoints):
            jm = m.joints[j]
            if jm.nq == 1 and jm.nv == 1:
                lo[jm.idx_v] = q[jm.idx_q] <= self._lo[jm.idx_q] + 1e-9
                hi[jm.idx_v] = q[jm.idx_q] >= self._hi[jm.idx_q] - 1e-9
        self._at_lo, self._at_hi = lo, hi

    def initial_guess(self, com: np.ndarray, feet: dict[str, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """Half-sitting with the base above the target CoM, turned like the feet."""
        q = self.talos.q_half_sitting.copy()
        q[0:2] = com[0:2]
        q[2] = com[2] + self.talos.base_above_com
        q[3:7] = self._base_quat_xyzw(feet)
        return q

    @staticmethod
    def _feet_yaw(feet: dict[str, tuple[np.ndarray, np.ndarray]]) -> float:
        x = sum(r[:, 0] for _, r in feet.values())
        return float(np.arctan2(x[1], x[0]))

    def _base_quat_xyzw(self, feet) -> np.ndarray:
        pin = self.talos.pin
        return np.array(pin.Quaternion(yaw_matrix(self._feet_yaw(feet))).coeffs())

    def _errors(self, q, com_t, feet):
        pin = self.talos.pin
        t = self.talos
        pin.forwardKinematics(t.model, t.data, q)
        pin.updateFramePlacements(t.model, t.data)
        com = pin.centerOfMass(t.model, t.data, q, False)
        e_com = np.asarray(com_t) - com
        errs = {}
        for f in FEET:
            p, r = feet[f]
            target = pin.SE3(np.asarray(r, dtype=float), np.asarray(p, dtype=float))
            err_m = t.data.oMf[t.sole_ids[f]].actInv(target)  # current⁻¹ · target
            errs[f] = (err_m, np.array(pin.log6(err_m).vector))
        return e_com, errs

    def _measure(self, q, com_t, feet):
        e_com, errs = self._errors(q, com_t, feet)
        pos = {f: float(np.linalg.norm(errs[f][0].translation)) for f in FEET}
        rot = {f: float(np.linalg.norm(self.talos.pin.log3(errs[f][0].rotation))) for f in FEET}
        return float(np.linalg.norm(e_com)), pos, rot

    def solve(
        self,
        com: np.ndarray,
        feet: dict[str, tuple[np.ndarray, np.ndarray]],
        q0: np.ndarray | None = None,
    ) -> IKResult:
        """IK for a CoM target and sole targets ``{foot: (position, rotation)}``; warm-started from
        ``q0`` when given (the previous instant's solution), else from :meth:`initial_guess`."""
        pin = self.talos.pin
        t = self.talos
        m = t.model
        com = np.asarray(com, dtype=float)
        q = self.initial_guess(com, feet) if q0 is None else np.array(q0, dtype=float)
        q_ref = self.initial_guess(com, feet)
        a = t.active_v
        self._update_limits(q)
        it = 0
        for it in range(1, self.max_iterations + 1):
            e_com, errs = self._errors(q, com, feet)
            jc = pin.jacobianCenterOfMass(m, t.data, q, False)
            rows_j = [jc[:, a]]
            rows_e = [e_com]
            pin.computeJointJacobians(m, t.data, q)
            for f in FEET:
                err_m, e6 = errs[f]
                jf = pin.getFrameJacobian(m, t.data, t.sole_ids[f], pin.ReferenceFrame.LOCAL)
                # d log6(M⁻¹ T) / dv = -Jlog6(M⁻¹ T) · Ad(T⁻¹ M)... in the local frame: -Jlog6(E) · J_local
                # acting on the error E = M⁻¹ T; solving J dq = e drives log6(E) to zero.
                jl = np.array(pin.Jlog6(err_m.inverse())) @ jf
                rows_j.append(jl[:, a])
                rows_e.append(e6)
            # weighted least squares in the scaled variables y = sqrt(W) dq: J_w = J W^-1/2
            J_all = np.vstack(rows_j) * self._w_isqrt
            e = np.concatenate(rows_e)
            post_all = np.zeros(len(a))
            if self.posture_gain > 0:
                post_all = self.posture_gain * pin.difference(m, q, q_ref)[a] / self._w_isqrt
            # active set: a joint at a limit whose step would push it further is frozen and the
            # step is recomputed with the others (so they compensate instead of stalling)
            free = np.ones(len(a), dtype=bool)
            for _ in range(len(a)):
                J = J_all * free
                jjt = J @ J.T + self.damping * np.eye(J.shape[0])
                y = J.T @ np.linalg.solve(jjt, e)
                post = post_all * free
                y_post = post - J.T @ np.linalg.solve(jjt, J @ post)
                step = (y + y_post) * self._w_isqrt
                viol = free & (((self._at_lo[a] & (step < 0)) | (self._at_hi[a] & (step > 0))))
                if not viol.any():
                    break
                free &= ~viol
            if float(np.max(np.abs(e))) < self.stop_error and float(np.max(np.abs(y_post * self._w_isqrt))) < self.posture_tol:
                break
            dv = np.zeros(m.nv)
            dv[a] = step
            q = pin.integrate(m, q, dv)
            q = np.minimum(np.maximum(q, self._lo), self._hi)
            self._update_limits(q)
        com_err, pos, rot = self._measure(q, com, feet)
        clamped = []
        for j in range(2, m.njoints):
            jm = m.joints[j]
            if jm.nq == 1 and (q[jm.idx_q] <= self._lo[jm.idx_q] + 1e-9 or q[jm.idx_q] >= self._hi[jm.idx_q] - 1e-9):
                clamped.append(m.names[j])
        reached = com_err <= self.com_tol and all(pos[f] <= self.pos_tol and rot[f] <= self.rot_tol for f in FEET)
        return IKResult(q=q, com_error=com_err, pos_error=pos, rot_error=rot, iterations=it, reached=reached, clamped=clamped)

    def solve_instant(self, instant, q0: np.ndarray | None = None) -> IKResult:
        """IK for an :class:`lgrhp_viewer.record.Instant`: CoM on the planned CoM, soles on the feet."""
        feet = {f: (instant.feet[f], instant.rotations[f]) for f in FEET}
        return self.solve(instant.com, feet, q0)

    def solve_sequence(self, instants, q0: np.ndarray | None = None) -> list[IKResult]:
        """IK along a sequence of instants, each warm-started from the previous solution."""
        out = []
        q = q0
        for ins in instants:
            r = self.solve_instant(ins, q)
            out.append(r)
            q = r.q
        return out


def configure_threads() -> None:
    """Keep numpy's BLAS single-threaded (the machines this runs on are small and shared)."""
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(k, "1")
