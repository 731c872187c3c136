"""Whole-body inverse-dynamics controller: one weighted QP per control step, solved by Clarabel.

Unknowns ``x = (q̈, f)``: the generalised acceleration (38: free flyer + 32 joints) and the world-frame
forces of the four sole corners of every foot in contact (12 per foot, the plan's own parametrisation,
corners ``p ± 0.11 t_x ± 0.06 t_y``). Torques are not unknowns: they follow from the actuated rows of the
dynamics, ``τ = M_a q̈ + h_a − (Jᵀ G f)_a``.

Hard constraints:

* floating-base dynamics (6 rows): ``M_u q̈ + h_u = (Jᵀ G f)_u``, with ``J`` the sole's 6D Jacobian at its
  origin in world axes and ``G`` the 6x12 map from corner forces to the sole wrench;
* each stance sole: ``J q̈ + J̇ q̇ = −K_d v − K_p e`` (6 rows; Baumgarte terms towards the pose it had
  when it touched down, so it does not drift);
* each corner: unilateral ``f·n ≥ 0`` and the Coulomb cone of ``μ = 0.3``, ``‖(f·t_x, f·t_y)‖ ≤ μ f·n``
  (a second-order cone, native in Clarabel: the simulator's cone exactly; the planner's linearised
  square pyramid admits up to ``μ√2`` along its diagonals, the simulator does not);
* torque limits from the URDF, ``|τ_j| ≤ τ_max,j``.

Costs (weighted squares, all rows in acceleration units):

* centroidal momentum rate ``A_g q̈ + Ȧ_g q̇`` towards ``(m (c̈_ff + K_p e_c + K_d ė_c), L̇_ff + K_L e_L)``;
  ``c̈_ff`` and ``L̇_ff`` are the plan's forces' (see :mod:`.reference`);
* the swing sole (6D) on its arc: feed-forward acceleration + PD;
* the pelvis orientation upright (yaw of the feet) and the posture towards ``half_sitting``;
* the corner forces towards the plan's (scaled to the robot's mass): a small weight that distributes the
  wrench over the corners as the plan does;
* a tiny ``‖q̈‖²`` regulariser.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import clarabel
import numpy as np
import pinocchio as pin
from scipy import sparse

from ..swing import log3 as _log3
from ..swing import skew as _skew
from .reference import Ref
from .robot import CORNERS, FEET, MU, PinTalos

LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass
class Gains:
    """Gains and weights of the controller (one struct, defaults are the documented ones)."""

    com_kp: float = 60.0
    com_kd: float = 2.0 * np.sqrt(60.0)
    am_k: float = 5.0
    swing_kp: float = 400.0
    swing_kd: float = 40.0
    contact_kp: float = 30.0
    contact_kd: float = 2.0 * np.sqrt(30.0)
    base_kp: float = 100.0
    base_kd: float = 20.0
    post_kp: float = 30.0
    post_kd: float = 2.0 * np.sqrt(30.0)
    w_com: float = 1e3
    w_am: float = 1.0
    w_swing: float = 1e3
    w_base: float = 30.0
    w_post_upper: float = 1.0
    w_post_legs: float = 0.01
    w_force: float = 1e-1
    w_reg: float = 1e-5
    min_normal: float = 0.0
    friction_margin: float = 0.98


@dataclass
class Command:
    """The controller's output at one step."""

    tau: np.ndarray  # actuated joints, Pinocchio order
    forces: dict[str, np.ndarray]  # foot -> (4, 3) QP corner forces (zeros when not in contact)
    status: str
    saturated: np.ndarray  # bool per joint: |τ| at its limit
    qp_fallback: bool = False
    extra: dict = field(default_factory=dict)


class WholeBodyController:
    def __init__(self, robot: PinTalos, gains: Gains | None = None, mu: float = MU):
        self.r = robot
        self.g = gains or Gains()
        self.m = robot.mass
        m = robot.model
        self.nv = m.nv
        self.na = m.nv - 6
        self.q_post = robot.q_half_sitting.copy()
        # posture weights: legs almost free, upper body held
        w = np.full(self.na, self.g.w_post_upper)
        for i, n in enumerate(robot.joint_names):
            if n.startswith("leg_"):
                w[i] = self.g.w_post_legs
        self.w_post = w
        self.settings = clarabel.DefaultSettings()
        self.settings.verbose = False
        self.settings.max_iter = 60
        self.settings.tol_gap_abs = 1e-7
        self.settings.tol_gap_rel = 1e-7
        self.settings.tol_feas = 1e-7
        self.mu_c = mu * self.g.friction_margin

    # ------------------------------------------------------------------------------------------
    def compute(
        self,
        q: np.ndarray,
        v: np.ndarray,
        ref: Ref,
        contact: dict[str, bool],
        anchors: dict[str, tuple[np.ndarray, np.ndarray]],
        swing_target: dict[str, tuple] | None = None,
    ) -> Command:
        """One control step. ``contact``: which soles are constrained; ``anchors``: their touch-down
        poses; ``swing_target``: overrides of the swing targets (p, R, v, ω, a, ω̇) by foot."""
        g = self.g
        r = self.r
        model, data = r.model, r.data
        nv, na = self.nv, self.na
        pin.computeAllTerms(model, data, q, v)
        M = np.triu(data.M) + np.triu(data.M, 1).T
        h = np.array(data.nle)
        Ag = np.array(data.Ag)
        pin.computeCentroidalMomentumTimeVariation(model, data, q, v, np.zeros(nv))
        dh_drift = np.concatenate([data.dhg.linear, data.dhg.angular])
        hg = np.concatenate([data.hg.linear, data.hg.angular])
        com = np.array(data.com[0])
        vcom = hg[:3] / self.m
        L = hg[3:]
        pin.updateFramePlacements(model, data)

        feet_c = [f for f in FEET if contact[f]]
        nf = 12 * len(feet_c)
        nx = nv + nf
        rows_cost: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (A, b, w per row)

        # centroidal momentum
        e_c = ref.com - com
        e_v = ref.com_vel - vcom
        acc_des = ref.com_acc + g.com_kp * e_c + g.com_kd * e_v
        ldot_des = ref.ang_mom_rate + g.am_k * (ref.ang_mom - L)
        A = np.zeros((6, nx))
        A[:, :nv] = Ag
        b = np.concatenate([self.m * acc_des, ldot_des]) - dh_drift
        A[:3] /= self.m
        b[:3] /= self.m
        rows_cost.append((A, b, np.array([g.w_com] * 3 + [g.w_am] * 3)))

        # frames
        J6, drift, pose = {}, {}, {}
        for f in FEET:
            fid = r.sole_ids[f]
            J6[f] = np.array(pin.getFrameJacobian(model, data, fid, LWA))
            a_cl = pin.getFrameClassicalAcceleration(model, data, fid, LWA)
            drift[f] = np.concatenate([a_cl.linear, a_cl.angular])
            oMf = data.oMf[fid]
            pose[f] = (np.array(oMf.translation), np.array(oMf.rotation))
        vel6 = {f: J6[f] @ v for f in FEET}

        # swing feet
        for f in FEET:
            if contact[f]:
                continue
            tgt = (swing_target or {}).get(f) or ref.feet[f]
            p_r, R_r, v_r, w_r, a_r, dw_r = tgt
            p, R = pose[f]
            a_lin = a_r + g.swing_kp * (p_r - p) + g.swing_kd * (v_r - vel6[f][:3])
            a_ang = dw_r + g.swing_kp * _log3(R_r @ R.T) + g.swing_kd * (w_r - vel6[f][3:])
            A = np.zeros((6, nx))
            A[:, :nv] = J6[f]
            rows_cost.append((A, np.concatenate([a_lin, a_ang]) - drift[f], np.full(6, g.w_swing)))

        # pelvis orientation: upright, yaw of the feet
        xs = sum(ref.feet[f][1][:, 0] for f in FEET)
        yaw = float(np.arctan2(xs[1], xs[0]))
        cy, sy = np.cos(yaw), np.sin(yaw)
        R_ref = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        R_b = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        e_b = _log3(R_b.T @ R_ref)  # local
        A = np.zeros((3, nx))
        A[:, 3:6] = np.eye(3)
        rows_cost.append((A, g.base_kp * e_b - g.base_kd * v[3:6], np.full(3, g.w_base)))

        # posture
        dq = pin.difference(model, q, self.q_post)[6:]
        A = np.zeros((na, nx))
        A[:, 6:nv] = np.eye(na)
        rows_cost.append((A, g.post_kp * dq - g.post_kd * v[6:], self.w_post))

        # forces towards the plan's
        Gmap = {}
        for i, f in enumerate(feet_c):
            p, R = pose[f]
            G = np.zeros((6, 12))
            for n in range(4):
                rw = R @ CORNERS[n]
                G[:3, 3 * n : 3 * n + 3] = np.eye(3)
                G[3:, 3 * n : 3 * n + 3] = _skew(rw)
            Gmap[f] = G
            A = np.zeros((12, nx))
            A[:, nv + 12 * i : nv + 12 * i + 12] = np.eye(12)
            j = FEET.index(f)
            f_ff = ref.forces[j].reshape(-1) if ref.contact[f] else np.zeros(12)
            rows_cost.append((A / self.m, f_ff / self.m, np.full(12, g.w_force)))

        # regulariser
        A = np.zeros((nv, nx))
        A[:, :nv] = np.eye(nv)
        rows_cost.append((A, np.zeros(nv), np.full(nv, g.w_reg)))

        P = np.zeros((nx, nx))
        c = np.zeros(nx)
        for A, b, w in rows_cost:
            Aw = A * w[:, None]
            P += A.T @ Aw
            c -= Aw.T @ b
        P[nv:, nv:] += 1e-9 * np.eye(nf)

        # generalised contact force: S f with S = Σ Jᵀ G
        S = np.zeros((nv, nf))
        for i, f in enumerate(feet_c):
            S[:, 12 * i : 12 * i + 12] = J6[f].T @ Gmap[f]

        # equalities
        eq_A, eq_b = [], []
        A = np.zeros((6, nx))
        A[:, :nv] = M[:6]
        A[:, nv:] = -S[:6]
        eq_A.append(A)
        eq_b.append(-h[:6])
        for f in feet_c:
            p, R = pose[f]
            p0, R0 = anchors[f]
            e_p = p - p0
            e_r = _log3(R @ R0.T)
            a_des = -g.contact_kp * np.concatenate([e_p, e_r]) - g.contact_kd * vel6[f]
            A = np.zeros((6, nx))
            A[:, :nv] = J6[f]
            eq_A.append(A)
            eq_b.append(a_des - drift[f])

        # inequalities A x <= b; Coulomb cones: (mu f.n, f.t_x, f.t_y) in the second-order cone
        in_A, in_b = [], []
        soc_A, soc_b = [], []
        for i, f in enumerate(feet_c):
            Rs = ref.surface[f]
            tx, ty, n = Rs[:, 0], Rs[:, 1], Rs[:, 2]
            for k in range(4):
                col = nv + 12 * i + 3 * k
                A = np.zeros((1, nx))
                A[0, col : col + 3] = -n
                in_A.append(A)
                in_b.append(np.array([-g.min_normal]))
                A = np.zeros((3, nx))
                A[0, col : col + 3] = -self.mu_c * n
                A[1, col : col + 3] = -tx
                A[2, col : col + 3] = -ty
                soc_A.append(A)
                soc_b.append(np.zeros(3))
        tau_max = r.effort
        A_tau = np.zeros((na, nx))
        A_tau[:, :nv] = M[6:]
        A_tau[:, nv:] = -S[6:]
        b_tau = h[6:]
        in_A_notau = list(in_A)
        in_b_notau = list(in_b)
        in_A += [A_tau, -A_tau]
        in_b += [tau_max - b_tau, tau_max + b_tau]

        x, status = self._solve(P, c, eq_A, eq_b, in_A, in_b, soc_A, soc_b)
        fallback = False
        if x is None:
            fallback = True
            x, status2 = self._solve(P, c, eq_A, eq_b, in_A_notau, in_b_notau, soc_A, soc_b)
            status = f"{status}; without torque limits: {status2}"
            if x is None:
                x = np.zeros(nx)
        qdd = x[:nv]
        fx = x[nv:]
        tau = M[6:] @ qdd + h[6:] - S[6:] @ fx
        tau = np.clip(tau, -tau_max, tau_max)
        sat = np.abs(tau) >= 0.99 * tau_max
        forces = {f: np.zeros((4, 3)) for f in FEET}
        for i, f in enumerate(feet_c):
            forces[f] = fx[12 * i : 12 * i + 12].reshape(4, 3)
        return Command(
            tau=tau,
            forces=forces,
            status=status,
            saturated=sat,
            qp_fallback=fallback,
            extra={"com": com, "com_vel": vcom, "ang_mom": L, "feet": pose, "feet_vel": vel6},
        )

    def _solve(self, P, c, eq_A, eq_b, in_A, in_b, soc_A, soc_b):
        A = np.vstack(eq_A + in_A + soc_A)
        b = np.concatenate(eq_b + in_b + soc_b)
        n_eq = sum(len(x) for x in eq_b)
        n_in = sum(len(x) for x in in_b)
        Ps = sparse.csc_matrix(np.triu(P))
        As = sparse.csc_matrix(A)
        cones = [clarabel.ZeroConeT(n_eq), clarabel.NonnegativeConeT(n_in)] + [clarabel.SecondOrderConeT(3) for _ in soc_b]
        solver = clarabel.DefaultSolver(Ps, c, As, b, cones, self.settings)
        sol = solver.solve()
        st = str(sol.status)
        ok = st.endswith("Solved") or st.endswith("AlmostSolved")
        if "Almost" in st:
            st = "AlmostSolved"
        elif ok:
            st = "Solved"
        return (np.array(sol.x) if ok else None), st
