"""Talos for the tracking check: the Pinocchio model the controller uses and the MuJoCo model it drives.

Both come from the same file, ``talos_reduced.urdf`` of the installed ``example-robot-data`` package (it is
read from site-packages at run time, never copied into the repository: its licence forbids modified copies).

MuJoCo model (built in memory with ``mujoco.MjSpec``):

* the URDF text with ``package://`` replaced by the absolute share path and a ``<mujoco><compiler/></mujoco>``
  block (mesh basenames collide, so ``strippath="false"``);
* a free joint on ``base_link`` and one torque motor per revolute joint, its control range the URDF effort
  limit;
* the URDF's joint damping and dry friction are zeroed and every joint gets the same armature as the
  Pinocchio model (``ARMATURE``): the simulated robot is the ideal torque-controlled rigid-body model the
  controller knows, so what the check measures is the plan, not a model mismatch;
* every mesh collides with nothing; each sole gets four small spheres (radius 5 mm) at the corners of
  the planner's 0.22 m x 0.12 m foot (formulation 1.1) moved 1 cm inwards (``CONTACT_INSET``), the
  bottom of each sphere on the sole plane: the plan's four contact points, on a 0.20 m x 0.10 m
  rectangle;
* the terrain patches are vertical prisms (convex meshes), their top face the patch, friction
  ``MU = 0.3`` (the planner's), elliptic (true Coulomb) cones (``impratio`` is set by the
  simulation's options, :class:`lgrhp_viewer.track.sim.SimOptions`).
"""

from __future__ import annotations

import importlib.metadata
import re
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

# Planner constants (crates/ocp/src/robot.rs, formulation 1.1).
PLAN_MASS = 95.0
GRAVITY = 9.80665
MU = 0.3
FOOT_HALF_LENGTH = 0.11
FOOT_HALF_WIDTH = 0.06
# Contact points of the simulated sole and of the controller: the corners of the plan's 0.22 m x 0.12 m
# sole (formulation 1.1) moved CONTACT_INSET inwards. The planner often puts a sole's edge exactly on a
# patch edge next to a higher patch; with contact points on the very edge the simulated toe rests on the
# neighbouring patch. The support rectangle is 0.20 m x 0.10 m: a little smaller than the plan's.
CONTACT_INSET = 0.01
# Corner order of the plan's forces: front-left, front-right, rear-left, rear-right (formulation 1.1).
CORNERS = np.array(
    [
        [FOOT_HALF_LENGTH - CONTACT_INSET, FOOT_HALF_WIDTH - CONTACT_INSET, 0.0],
        [FOOT_HALF_LENGTH - CONTACT_INSET, -(FOOT_HALF_WIDTH - CONTACT_INSET), 0.0],
        [-(FOOT_HALF_LENGTH - CONTACT_INSET), FOOT_HALF_WIDTH - CONTACT_INSET, 0.0],
        [-(FOOT_HALF_LENGTH - CONTACT_INSET), -(FOOT_HALF_WIDTH - CONTACT_INSET), 0.0],
    ]
)
FEET = ("left", "right")
SOLE_FRAMES = {"left": "left_sole_link", "right": "right_sole_link"}
# Reflected rotor inertia given to every joint, in both models (kg m²).
ARMATURE = 0.05
# Radius of the contact spheres at the sole corners (m).
CORNER_RADIUS = 0.005
TERRAIN_THICKNESS = 0.3


def talos_share() -> Path:
    """``<site-packages>/cmeel.prefix/share`` of the installed example-robot-data (the package:// root)."""
    dist = importlib.metadata.distribution("example-robot-data")
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    if not (share / "example-robot-data/robots/talos_data/robots/talos_reduced.urdf").is_file():
        raise FileNotFoundError(f"talos_reduced.urdf not found under {share}")
    return share


def talos_paths() -> tuple[Path, Path, Path]:
    """(share dir, URDF, SRDF) of Talos."""
    share = talos_share()
    root = share / "example-robot-data/robots/talos_data"
    return share, root / "robots/talos_reduced.urdf", root / "srdf/talos.srdf"


@dataclass
class PinTalos:
    """The controller's model: Pinocchio Talos with a free flyer, the half-sitting posture, torque limits."""

    model: pin.Model
    data: pin.Data
    q_half_sitting: np.ndarray
    sole_ids: dict[str, int]
    effort: np.ndarray  # torque limit per actuated joint (nv - 6), from the URDF
    joint_names: list[str]  # actuated joints in Pinocchio's order

    @property
    def mass(self) -> float:
        return float(sum(i.mass for i in self.model.inertias))


def load_pinocchio() -> PinTalos:
    share, urdf, srdf = talos_paths()
    model = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    pin.loadReferenceConfigurations(model, str(srdf), False)
    q_hs = np.array(model.referenceConfigurations["half_sitting"])
    model.armature = np.concatenate([np.zeros(6), np.full(model.nv - 6, ARMATURE)])
    data = model.createData()
    sole_ids = {f: model.getFrameId(SOLE_FRAMES[f]) for f in FEET}
    names = [model.names[j] for j in range(2, model.njoints)]
    effort = np.array(model.effortLimit[6:])
    return PinTalos(model, data, q_hs, sole_ids, effort, names)


def _urdf_for_mujoco(urdf: Path, share: Path) -> str:
    text = urdf.read_text()
    text = text.replace("package://", str(share) + "/")
    block = '<mujoco><compiler strippath="false" discardvisual="false" fusestatic="false"/></mujoco>'
    text, n = re.subn(r"(<robot\b[^>]*>)", r"\1" + block, text, count=1)
    if n != 1:
        raise ValueError("no <robot> element in the Talos URDF")
    return text


def build_mujoco(patches: list, timestep: float = 0.001, mu: float = MU) -> tuple[mujoco.MjModel, dict]:
    """The MuJoCo model: Talos (free joint, motors, corner contact spheres) on the terrain patches
    (:class:`lgrhp_viewer.record.Patch`: ``vertices``, ``rotation``, ``centre``)."""
    share, urdf, _ = talos_paths()
    spec = mujoco.MjSpec.from_string(_urdf_for_mujoco(urdf, share))
    spec.option.timestep = timestep
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    base = spec.body("base_link")
    base.add_freejoint()
    for g in spec.geoms:
        g.contype = 0
        g.conaffinity = 0
    names = []
    for j in spec.joints:
        if j.type == mujoco.mjtJoint.mjJNT_HINGE:
            j.damping = [0.0, 0.0, 0.0]
            j.frictionloss = 0.0
            j.armature = ARMATURE
            names.append(j.name)
    pin_effort = {}
    pt = load_pinocchio()
    for n, e in zip(pt.joint_names, pt.effort):
        pin_effort[n] = e
    for n in names:
        a = spec.add_actuator()
        a.name = n
        a.target = n
        a.trntype = mujoco.mjtTrn.mjTRN_JOINT
        a.ctrllimited = 1
        a.ctrlrange = [-pin_effort[n], pin_effort[n]]
    # The sole frames are fixed links fused into leg_*_6_link or kept as bodies (fusestatic=false).
    for foot in FEET:
        body = spec.body(SOLE_FRAMES[foot])
        for i, c in enumerate(CORNERS):
            g = body.add_geom()
            g.name = f"{foot}_corner_{i}"
            g.type = mujoco.mjtGeom.mjGEOM_SPHERE
            g.size = [CORNER_RADIUS, 0, 0]
            g.pos = [c[0], c[1], CORNER_RADIUS]
            g.contype = 1
            g.conaffinity = 0
            g.condim = 3
            g.friction = [mu, 0.005, 0.0001]
            g.solref = [0.004, 1.0]
            g.rgba = [1, 0.2, 0.2, 1]
    world = spec.worldbody
    for i, p in enumerate(patches):
        # a vertical prism under the patch (its convex hull): no overhang under a neighbouring,
        # lower patch, which a box tilted with the patch would have
        top = np.asarray(p.vertices, dtype=float)
        bottom = top.copy()
        bottom[:, 2] = top[:, 2].min() - TERRAIN_THICKNESS
        mesh = spec.add_mesh()
        mesh.name = f"patch_mesh_{i:02d}"
        mesh.uservert = np.concatenate([top, bottom]).flatten().tolist()
        g = world.add_geom()
        g.name = f"patch_{i:02d}"
        g.type = mujoco.mjtGeom.mjGEOM_MESH
        g.meshname = mesh.name
        g.contype = 0
        g.conaffinity = 1
        g.condim = 3
        g.friction = [mu, 0.005, 0.0001]
        g.solref = [0.004, 1.0]
        g.rgba = [0.6, 0.6, 0.55 + 0.1 * (i % 2), 1]
    model = spec.compile()
    idx = {
        "qpos": {n: model.jnt_qposadr[model.joint(n).id] for n in names},
        "dof": {n: model.jnt_dofadr[model.joint(n).id] for n in names},
        "act": {n: model.actuator(n).id for n in names},
        "base": model.body("base_link").id,
        "free_qpos": model.jnt_qposadr[model.body("base_link").jntadr[0]],
        "free_dof": model.jnt_dofadr[model.body("base_link").jntadr[0]],
        "corner_geoms": {
            foot: [model.geom(f"{foot}_corner_{i}").id for i in range(4)] for foot in FEET
        },
        "patch_geoms": [model.geom(f"patch_{i:02d}").id for i in range(len(patches))],
    }
    return model, idx
