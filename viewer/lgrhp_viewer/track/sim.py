"""Simulate Talos in MuJoCo tracking an episode's plan with the whole-body controller.

Loop: MuJoCo steps at 1 kHz (``SIM_DT``); the controller runs every ``DECIMATION`` steps (500 Hz) on the
simulator's state, converted to Pinocchio's conventions, and its torques are held in between.

Contact schedule: the plan's. A foot leaves the ground at the planned lift-off. At the planned touch-down
the foot becomes a contact as soon as one of its corner spheres touches the terrain; if it has not yet
touched, it keeps descending along the patch normal at ``SEARCH_SPEED`` for at most ``SEARCH_MAX`` s.
A foot in contact is held where it touched down (Baumgarte terms towards that pose, not the planned
one: a controller cannot drag a loaded foot).

The robot **falls** when its CoM is more than ``FALL_DROP`` below the reference, its CoM is farther than
``FALL_DISTANCE`` from the reference, or the pelvis tilts more than ``FALL_TILT``; the run stops there.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin

from .. import record as rec
from .controller import Gains, WholeBodyController
from .reference import TrackingReference
from .robot import CORNERS, FEET, MU, build_mujoco, load_pinocchio

SIM_DT = 0.001
DECIMATION = 2
SEARCH_SPEED = 0.4
EARLY_TOUCH = 0.95  # fraction of the swing after which an early touch-down is accepted
EARLY_TOUCH_DISTANCE = 0.03  # ... if the sole is that close to the planned landing (m)
SEARCH_MAX = 0.15
FALL_DROP = 0.25
FALL_DISTANCE = 0.35
FALL_TILT = np.deg2rad(45.0)
LOG_EVERY = 5  # control steps between logged samples (100 Hz)
REPLAY_EVERY = 10  # control steps between stored configurations (50 Hz)


@dataclass
class SimOptions:
    force_scale: float = 1.0  # scale the plan's forces (1.0: as planned; 0.5: a deliberately infeasible plan)
    max_cycles: int | None = None
    settle: float = 0.0  # seconds of standing on the initial pose before the plan starts
    gains: Gains = field(default_factory=Gains)
    mu: float = MU  # friction coefficient of the simulated contacts and of the controller's cones
    # the controller's own friction coefficient (None: ``mu``), to vary it alone
    controller_mu: float | None = None
    # MuJoCo's contact model: friction cone ("elliptic" or "pyramidal"), frictional-to-normal
    # impedance ratio, iterations of the no-slip solver. impratio 10: with MuJoCo's default 1 the
    # soft friction constraint lets a loaded sole creep well inside the cone (1.1 cm of the 3.0 cm
    # slip of the large-slope cone plan, docs/journal/2026-12-22-slip.md)
    cone: str = "elliptic"
    impratio: float = 10.0
    noslip_iterations: int = 0
    progress: bool = False


@dataclass
class Landing:
    cycle: int
    foot: str
    t_planned: float
    planned: np.ndarray
    t_contact: float | None = None
    actual: np.ndarray | None = None
    searched: float = 0.0


class Tracker:
    """One tracking run: builds the models, poses the robot, steps the simulation, logs."""

    def __init__(self, episode: rec.Episode, options: SimOptions | None = None):
        self.opt = options or SimOptions()
        if self.opt.max_cycles is not None:
            episode = rec.Episode(
                cycles=episode.cycles[: self.opt.max_cycles],
                terrain=episode.terrain,
                method=episode.method,
                config=episode.config,
                summary=episode.summary,
                source=episode.source,
            )
        self.episode = episode
        self.robot = load_pinocchio()
        self.ref = TrackingReference(episode, self.robot.mass, self.opt.force_scale)
        terrain = episode.terrain
        self.patches = [terrain.start_patches["left"], terrain.start_patches["right"]] + list(terrain.patches)
        self.mj, self.idx = build_mujoco(self.patches, SIM_DT, self.opt.mu)
        cones = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
        if self.opt.cone not in cones:
            raise ValueError(f"cone: expected one of {sorted(cones)}, got {self.opt.cone!r}")
        self.mj.opt.cone = cones[self.opt.cone]
        self.mj.opt.impratio = self.opt.impratio
        self.mj.opt.noslip_iterations = self.opt.noslip_iterations
        self.d = mujoco.MjData(self.mj)
        mu_c = self.opt.mu if self.opt.controller_mu is None else self.opt.controller_mu
        self.ctrl = WholeBodyController(self.robot, self.opt.gains, mu_c)
        names = self.robot.joint_names
        self.qadr = np.array([self.idx["qpos"][n] for n in names])
        self.dadr = np.array([self.idx["dof"][n] for n in names])
        self.aadr = np.array([self.idx["act"][n] for n in names])
        self._leg_mask = np.array([n.startswith('leg_') for n in names])
        self.corner_geom = {}
        for f in FEET:
            for i, gid in enumerate(self.idx["corner_geoms"][f]):
                self.corner_geom[gid] = (f, i)

    # --- state conversion ----------------------------------------------------------------------
    def set_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        d = self.d
        d.qpos[:] = 0
        d.qpos[0:3] = q[0:3]
        d.qpos[3:7] = [q[6], q[3], q[4], q[5]]
        d.qpos[self.qadr] = q[7:]
        d.qvel[:] = 0
        if v is not None:
            R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
            d.qvel[0:3] = R @ v[0:3]
            d.qvel[3:6] = v[3:6]
            d.qvel[self.dadr] = v[6:]
        mujoco.mj_forward(self.mj, d)

    def get_state(self) -> tuple[np.ndarray, np.ndarray]:
        d = self.d
        q = np.zeros(self.robot.model.nq)
        v = np.zeros(self.robot.model.nv)
        q[0:3] = d.qpos[0:3]
        w, x, y, z = d.qpos[3:7]
        nq = np.sqrt(w * w + x * x + y * y + z * z)
        q[3:7] = np.array([x, y, z, w]) / nq
        q[7:] = d.qpos[self.qadr]
        R = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        v[0:3] = R.T @ d.qvel[0:3]
        v[3:6] = d.qvel[3:6]
        v[6:] = d.qvel[self.dadr]
        return q, v

    def contact_forces(self) -> tuple[dict[str, np.ndarray], dict[str, bool]]:
        """World-frame force on each sole corner from the terrain, and whether each foot touches."""
        out = {f: np.zeros((4, 3)) for f in FEET}
        touch = {f: False for f in FEET}
        buf = np.zeros(6)
        for i in range(self.d.ncon):
            con = self.d.contact[i]
            g1, g2 = int(con.geom1), int(con.geom2)
            if g2 in self.corner_geom:
                foot, k = self.corner_geom[g2]
                sign = 1.0
            elif g1 in self.corner_geom:
                foot, k = self.corner_geom[g1]
                sign = -1.0
            else:
                continue
            mujoco.mj_contactForce(self.mj, self.d, i, buf)
            frame = np.array(con.frame).reshape(3, 3)
            out[foot][k] += sign * (frame.T @ buf[:3])
            touch[foot] = True
        return out, touch

    # --- initial pose --------------------------------------------------------------------------
    def initial_configuration(self) -> np.ndarray:
        """The episode's initial state posed by the viewer's IK (:mod:`lgrhp_viewer.ik`), then refined
        so that the pelvis is also upright (a hard task here: the viewer's IK keeps it upright only
        through a null-space posture term, which leaves it pitched by ~14 degrees at a 0.75 m CoM; the
        controller would spend the first second rotating it back)."""
        from ..ik import Talos, WholeBodyIK

        r0 = self.ref.at(0.0)
        ik = WholeBodyIK(Talos.load())
        feet = {f: (np.asarray(r0.feet[f][0]), np.asarray(r0.feet[f][1])) for f in FEET}
        res = ik.solve(r0.com, feet)
        q0 = res.q.copy()
        q0[7:] = np.where(self._leg_mask, q0[7:], self.robot.q_half_sitting[7:])
        q = self._upright_ik(q0, r0.com, feet)
        return q

    def _upright_ik(self, q: np.ndarray, com_t: np.ndarray, feet: dict) -> np.ndarray:
        """Gauss-Newton on CoM (3) + soles (6 + 6) + pelvis orientation (3) over the base and the legs
        (18 unknowns, 18 rows); torso, arms and head stay at half-sitting."""
        m, d = self.robot.model, self.robot.data
        active = list(range(6))
        for j in range(2, m.njoints):
            if m.names[j].startswith("leg_"):
                active.append(m.joints[j].idx_v)
        active = np.array(active)
        xs = sum(feet[f][1][:, 0] for f in FEET)
        yaw = float(np.arctan2(xs[1], xs[0]))
        R_up = pin.utils.rotate("z", yaw)
        for _ in range(100):
            pin.computeJointJacobians(m, d, q)
            pin.framesForwardKinematics(m, d, q)
            com = pin.centerOfMass(m, d, q, False)
            Jc = pin.jacobianCenterOfMass(m, d, q, False)
            rows, errs = [Jc], [com_t - com]
            for f in FEET:
                p_t, R_t = feet[f]
                oMf = d.oMf[self.robot.sole_ids[f]]
                rows.append(pin.getFrameJacobian(m, d, self.robot.sole_ids[f], pin.LOCAL_WORLD_ALIGNED))
                errs.append(np.concatenate([p_t - oMf.translation, pin.log3(R_t @ oMf.rotation.T)]))
            R_b = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
            Jb = np.zeros((3, m.nv))
            Jb[:, 3:6] = R_b  # world angular velocity of the pelvis
            rows.append(Jb)
            errs.append(pin.log3(R_up @ R_b.T))
            J = np.vstack(rows)[:, active]
            e = np.concatenate(errs)
            if np.max(np.abs(e)) < 1e-10:
                break
            dv = np.zeros(m.nv)
            dv[active] = np.linalg.lstsq(J, e, rcond=None)[0]
            q = pin.integrate(m, q, dv)
        if np.max(np.abs(e)) > 1e-6:
            raise RuntimeError(f"initial IK did not converge (residual {np.max(np.abs(e)):.2e})")
        lo, hi = m.lowerPositionLimit[7:], m.upperPositionLimit[7:]
        if np.any(q[7:] < lo - 1e-9) or np.any(q[7:] > hi + 1e-9):
            raise RuntimeError("initial IK: a joint is outside its limits")
        return q

    # --- run -------------------------------------------------------------------------------------
    def run(self) -> dict:
        opt = self.opt
        ref = self.ref
        q0 = self.initial_configuration()
        self.set_state(q0)
        self.q0 = q0
        contact = {f: True for f in FEET}
        anchors = {}
        pose0 = self._sole_poses(q0)
        for f in FEET:
            anchors[f] = pose0[f]
        landings = [Landing(l["cycle"], l["foot"], l["t"], np.array(l["planned"])) for l in ref.landings()]
        landing_by_cycle = {l.cycle: l for l in landings}
        stance_log = []  # slip per stance period
        stance_start = {f: (0.0, None) for f in FEET}
        slip_max = {f: 0.0 for f in FEET}
        # per stance, diagnostics of the slip: the contact points' own slip (the sole origin's also
        # moves when the sole tilts or turns), the largest corner friction ratio |f_t|/f_n of the
        # simulated contact forces and of the controller's, and the cycle it starts in
        corners0: dict = {f: None for f in FEET}
        diag = {f: {"max_corner_slip": 0.0, "max_friction_sim": 0.0, "max_friction_qp": 0.0, "cycle": 0} for f in FEET}

        def stance_entry(f, t0, t1):
            return {"foot": f, "t0": t0, "t1": t1, "max_slip": slip_max[f], **diag[f]}

        def friction_ratio(forces, n):
            fn = forces @ n
            ft = np.linalg.norm(forces - fn[:, None] * n[None, :], axis=1)
            loaded = fn > 10.0
            return float(np.max(ft[loaded] / fn[loaded])) if loaded.any() else 0.0
        landed_early: dict = {}

        log: dict[str, list] = {k: [] for k in (
            "t", "com", "com_ref", "com_vel", "com_vel_ref", "ang_mom", "ang_mom_ref", "feet", "feet_ref",
            "force_plan", "force_sim", "force_qp", "tau", "contact", "contact_plan", "slip",
        )}
        replay = {"t": [], "q": []}
        sat_steps = 0
        sat_joint_steps = np.zeros(self.ctrl.na, dtype=int)
        qp_fail = 0
        statuses: dict[str, int] = {}
        fall = None
        ctrl_steps = 0
        t_total = ref.duration + opt.settle
        n_steps = int(round(t_total / SIM_DT))
        wall0 = time.perf_counter()
        qp_time = 0.0
        cmd = None

        def touch_down(f, lnd, searched):
            """Foot f takes contact where it is now (q, t of the current control step)."""
            contact[f] = True
            p, R = self._sole_poses(q)[f]
            anchors[f] = (p, R)
            stance_start[f] = (t, p)
            slip_max[f] = 0.0
            corners0[f] = p[:, None] + R @ CORNERS.T
            diag[f] = {"max_corner_slip": 0.0, "max_friction_sim": 0.0, "max_friction_qp": 0.0, "cycle": int(r.cycle)}
            if lnd is not None and lnd.t_contact is None:
                lnd.t_contact = t
                lnd.actual = p
                if searched is not None:
                    lnd.searched = searched

        for step in range(n_steps + 1):
            t_sim = step * SIM_DT
            t = max(t_sim - opt.settle, 0.0)
            if step % DECIMATION == 0:
                q, v = self.get_state()
                r = ref.at(t)
                f_sim, touch = self.contact_forces()
                swing_target = {}
                # contact schedule
                for f in FEET:
                    if contact[f] and not r.contact[f] and t_sim >= opt.settle and not landed_early.get((r.cycle, f)):
                        contact[f] = False
                        t0, _ = stance_start[f]
                        stance_log.append(stance_entry(f, t0, t))
                    elif not contact[f] and r.contact[f]:
                        lnd = landing_by_cycle.get(r.cycle) if r.swing == f else None
                        waited = t - (lnd.t_planned if lnd else t)
                        if touch[f] or waited >= SEARCH_MAX:
                            touch_down(f, lnd, waited)
                        else:
                            p1, R1 = r.feet[f][0], r.feet[f][1]
                            n = R1[:, 2]
                            z3 = np.zeros(3)
                            swing_target[f] = (p1 - n * SEARCH_SPEED * waited, R1, -n * SEARCH_SPEED, z3, z3, z3)
                    elif not contact[f] and not r.contact[f] and r.swing == f:
                        # early touch-down near the end of the swing: accept it
                        sw = ref.swings[[c.index for c in ref.cycles].index(r.cycle)]
                        s = (t - sw.t0) / (sw.t1 - sw.t0)
                        near = np.linalg.norm(self._sole_poses(q)[f][0] - sw.p1) < EARLY_TOUCH_DISTANCE
                        if touch[f] and s > EARLY_TOUCH and near:
                            landed_early[(r.cycle, f)] = True
                            touch_down(f, landing_by_cycle.get(r.cycle), None)
                w0 = time.perf_counter()
                cmd = self.ctrl.compute(q, v, r, contact, anchors, swing_target)
                qp_time += time.perf_counter() - w0
                statuses[cmd.status] = statuses.get(cmd.status, 0) + 1
                if cmd.qp_fallback:
                    qp_fail += 1
                if cmd.saturated.any():
                    sat_steps += 1
                    sat_joint_steps += cmd.saturated
                self.d.ctrl[self.aadr] = cmd.tau
                com = cmd.extra["com"]
                poses = cmd.extra["feet"]
                for f in FEET:
                    if contact[f] and stance_start[f][1] is not None:
                        p0 = stance_start[f][1]
                        n = r.surface[f][:, 2]
                        dp = poses[f][0] - p0
                        dp = dp - n * (dp @ n)
                        slip_max[f] = max(slip_max[f], float(np.linalg.norm(dp)))
                        dc = poses[f][0][:, None] + poses[f][1] @ CORNERS.T - corners0[f]
                        dc = dc - np.outer(n, n @ dc)
                        dg = diag[f]
                        dg["max_corner_slip"] = max(dg["max_corner_slip"], float(np.linalg.norm(dc, axis=0).max()))
                        dg["max_friction_sim"] = max(dg["max_friction_sim"], friction_ratio(f_sim[f], n))
                        dg["max_friction_qp"] = max(dg["max_friction_qp"], friction_ratio(cmd.forces[f], n))
                    elif contact[f] and stance_start[f][1] is None:
                        stance_start[f] = (stance_start[f][0], poses[f][0])
                        corners0[f] = poses[f][0][:, None] + poses[f][1] @ CORNERS.T
                if ctrl_steps % LOG_EVERY == 0:
                    log["t"].append(t)
                    log["com"].append(com.tolist())
                    log["com_ref"].append(r.com.tolist())
                    log["com_vel"].append(cmd.extra["com_vel"].tolist())
                    log["com_vel_ref"].append(r.com_vel.tolist())
                    log["ang_mom"].append(cmd.extra["ang_mom"].tolist())
                    log["ang_mom_ref"].append(r.ang_mom.tolist())
                    log["feet"].append([poses[f][0].tolist() for f in FEET])
                    log["feet_ref"].append([np.asarray(r.feet[f][0]).tolist() for f in FEET])
                    log["force_plan"].append([r.forces[j].sum(axis=0).tolist() if r.contact[f] else [0, 0, 0] for j, f in enumerate(FEET)])
                    log["force_sim"].append([f_sim[f].sum(axis=0).tolist() for f in FEET])
                    log["force_qp"].append([cmd.forces[f].sum(axis=0).tolist() for f in FEET])
                    log["tau"].append((np.abs(cmd.tau) / self.robot.effort).max())
                    log["contact"].append([bool(contact[f]) for f in FEET])
                    log["contact_plan"].append([bool(r.contact[f]) for f in FEET])
                    log["slip"].append([slip_max[f] if contact[f] else 0.0 for f in FEET])
                if ctrl_steps % REPLAY_EVERY == 0:
                    replay["t"].append(t)
                    replay["q"].append(q.tolist())
                ctrl_steps += 1
                # fall detection
                R_b = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
                tilt = float(np.arccos(np.clip(R_b[2, 2], -1, 1)))
                err = r.com - com
                if err[2] > FALL_DROP or np.linalg.norm(err) > FALL_DISTANCE or tilt > FALL_TILT or not np.all(np.isfinite(q)):
                    why = "com_drop" if err[2] > FALL_DROP else "com_distance" if np.linalg.norm(err) > FALL_DISTANCE else "tilt" if tilt > FALL_TILT else "nan"
                    fall = {"t": t, "cycle": r.cycle, "reason": why, "com_error": float(np.linalg.norm(err)), "tilt_deg": float(np.rad2deg(tilt))}
                    break
                if opt.progress and ctrl_steps % 500 == 0:
                    print(f"  t = {t:6.2f} s / {ref.duration:.2f}  CoM error {np.linalg.norm(err) * 100:5.2f} cm", flush=True)
            mujoco.mj_step(self.mj, self.d)
        wall = time.perf_counter() - wall0
        for f in FEET:
            if contact[f]:
                stance_log.append(stance_entry(f, stance_start[f][0], log["t"][-1] if log["t"] else 0.0))
        return {
            "log": log,
            "replay": replay,
            "landings": landings,
            "stances": stance_log,
            "fall": fall,
            "saturation": {
                "steps": sat_steps,
                "fraction": sat_steps / max(ctrl_steps, 1),
                "by_joint": {n: int(c) for n, c in zip(self.robot.joint_names, sat_joint_steps) if c > 0},
            },
            "qp": {"steps": ctrl_steps, "fallbacks": qp_fail, "statuses": statuses, "mean_ms": 1e3 * qp_time / max(ctrl_steps, 1)},
            "wall_s": wall,
            "sim_s": (step * SIM_DT),
            "duration_s": ref.duration,
            "plan_consistency": ref.plan_consistency(),
            "robot_mass": self.robot.mass,
            "control_hz": 1.0 / (SIM_DT * DECIMATION),
        }

    def _sole_poses(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        m, d = self.robot.model, self.robot.data
        pin.framesForwardKinematics(m, d, q)
        return {f: (np.array(d.oMf[self.robot.sole_ids[f]].translation), np.array(d.oMf[self.robot.sole_ids[f]].rotation)) for f in FEET}
