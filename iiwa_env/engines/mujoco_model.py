"""The MuJoCo model of an arm: the URDF PyBullet loads, compiled by MuJoCo (extra `mujoco`).

What would make MuJoCo disagree with a rigid-body model of that URDF is removed (each measured against
Pinocchio in tests/test_mujoco.py):

- visual and collision elements dropped before compiling: the arm moves in free space with no contacts
  (as on PyBullet), and MuJoCo needs none of the meshes; rendering stays with the PyBullet backend; with
  no geoms left, the collision stage is switched off (`mjDSBL_CONTACT`), which saves its pass per step;
  with a scene, the collision meshes stay and the obstacles join them (`_add_scene`);
- `fusestatic="false"`: links on fixed joints stay bodies (a fused end-effector frame would vanish);
- `balanceinertia="false"`: the URDF's inertia as written;
- the URDF's joint damping and friction, which MuJoCo's URDF import reads, set to 0 (PyBullet's are switched
  off too); the episode's drawn damping and friction set them again;
- MuJoCo's semi-implicit Euler integrator (v+ = v + dt a, q+ = q + dt v+), the scheme PyBullet steps with,
  so that the two engines differ in their solvers and not in the integration rule.

A payload is a body of its own (`PAYLOAD_BODY`, a point mass welded at the end-effector body's centre of
mass, 0 kg until an episode draws one): the same rigid body as the mass added to the end-effector link, and
outside MuJoCo's gravity compensation, which must not know it.

With `BackgroundTorques` the model applies `Actuation`'s background itself at every physics step, as

    qfrc_actuator = clip(ctrl + g(q) - D dq, -tau_max, tau_max)

from one motor per joint (gear 1, ctrl = the policy's torque [N m]), one velocity actuator per damped
joint (kv = D, ctrl 0), gravity compensation of every arm body routed to the actuators (`gravcomp` 1,
`actuatorgravcomp`) and the joints' actuator force range (`actuatorfrcrange`), so that the clip covers
the sum as `Actuation.applied_torque`'s does; a `jointactuatorfrc` sensor per joint reads the applied torque.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from typing import Any

from iiwa_env.actuation import BackgroundTorques
from iiwa_env.robots import RobotSpec
from iiwa_env.scenes import Box, Cylinder, Scene
from iiwa_env.world import GRAVITY_MPS2

INSTALL_HINT = 'the MuJoCo backend needs the mujoco extra: pip install -e ".[mujoco]"'
PAYLOAD_BODY = "payload"
"""The payload's body: a child of the end-effector body at that body's centre of mass."""


def import_mujoco() -> Any:
    """The `mujoco` module, or an ImportError that names the extra to install."""
    try:
        import mujoco
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error
    return mujoco


def mujoco_xml(spec: RobotSpec, *, collision: bool = False) -> str:
    """`spec`'s URDF without visual elements and, unless `collision`, without collision elements, with the
    compiler settings of the docstring (and the URDF's folder as the meshes' folder)."""
    root = ET.parse(spec.urdf_path).getroot()
    for link in root.iter("link"):
        for tag in ("visual",) if collision else ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    extension = ET.SubElement(root, "mujoco")
    settings = {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "false"}
    if collision:
        settings["meshdir"] = os.path.dirname(os.path.abspath(spec.urdf_path))
    ET.SubElement(extension, "compiler", settings)
    return ET.tostring(root, encoding="unicode")


def compile_arm(
    spec: RobotSpec, time_step_s: float, background: BackgroundTorques | None = None, scene: Scene | None = None
) -> Any:
    """`spec`'s arm compiled by MuJoCo: no damping or friction, the spec's armature (its rotor inertia with
    `with_rotor_inertia`, else none), the payload body, gravity along -z, semi-implicit Euler at time_step_s,
    with `background` the actuators of the module docstring, and with `scene` the arm's collision meshes and
    the obstacles (`_add_scene`). Raises ValueError when the compiled joints are not the spec's or the
    end-effector link is not a body."""
    mujoco = import_mujoco()
    model_spec = mujoco.MjSpec.from_string(mujoco_xml(spec, collision=scene is not None))
    if scene is not None:
        _add_scene(mujoco, model_spec, scene)
    ee_body = model_spec.body(spec.ee_frame)
    if ee_body is None:
        raise ValueError(f"link {spec.ee_frame!r} is not a body of {spec.urdf_path} in MuJoCo")
    ee_body.add_body(name=PAYLOAD_BODY, pos=ee_body.ipos, ipos=[0.0, 0.0, 0.0], mass=0.0, inertia=[0.0, 0.0, 0.0])
    if background is not None:
        _add_background(mujoco, model_spec, background)
    model = model_spec.compile()
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(model.njnt)]
    hinge = int(mujoco.mjtJoint.mjJNT_HINGE)
    if model.nv != spec.n_joints or any(int(t) != hinge for t in model.jnt_type):
        raise ValueError(f"{spec.urdf_path} compiles to joints {names} in MuJoCo; the spec has {spec.n_joints} hinges")
    model.dof_damping[:] = 0.0
    model.dof_frictionloss[:] = 0.0
    model.dof_armature[:] = spec.armature_kgm2
    model.opt.gravity[:] = (0.0, 0.0, GRAVITY_MPS2)
    model.opt.timestep = float(time_step_s)
    model.opt.integrator = int(mujoco.mjtIntegrator.mjINT_EULER)
    if scene is None:
        model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)  # no geoms: skip collision detection
    return model


ARM_CONTYPE, OBSTACLE_CONTYPE = 1, 2
"""Contact bits of a scene's model: an arm geom (contype 1, conaffinity 2) meets an obstacle (2, 1), never
another arm geom, as on PyBullet."""
OBSTACLE_PREFIX = "obstacle_"


def _add_scene(mujoco: Any, model_spec: Any, scene: Scene) -> None:
    """The arm's collision geoms (the URDF's meshes, which MuJoCo collides as their convex hulls) set to meet
    obstacles only, and each primitive as a static world geom `obstacle_<index>`."""
    for geom in model_spec.geoms:
        geom.contype, geom.conaffinity = ARM_CONTYPE, OBSTACLE_CONTYPE
    for index, primitive in enumerate(scene.primitives):
        x, y, z, w = primitive.quat_xyzw
        if isinstance(primitive, Box):
            kind, size = mujoco.mjtGeom.mjGEOM_BOX, list(primitive.half_extents_m)
        elif isinstance(primitive, Cylinder):
            kind, size = mujoco.mjtGeom.mjGEOM_CYLINDER, [primitive.radius_m, primitive.half_length_m, 0.0]
        else:
            kind, size = mujoco.mjtGeom.mjGEOM_SPHERE, [primitive.radius_m, 0.0, 0.0]
        model_spec.worldbody.add_geom(
            name=f"{OBSTACLE_PREFIX}{index}",
            type=kind,
            size=size + [0.0] * (3 - len(size)),
            pos=list(primitive.centre_m),
            quat=[w, x, y, z],  # MuJoCo's order
            contype=OBSTACLE_CONTYPE,
            conaffinity=ARM_CONTYPE,
        )


def _add_background(mujoco: Any, model_spec: Any, background: BackgroundTorques) -> None:
    """The motors, damping actuators, gravity compensation, force ranges and torque sensors of the module
    docstring, added to `model_spec` (joints in the URDF's order, the spec's)."""
    joints = list(model_spec.joints)
    if len(joints) != len(background.tau_max_nm):
        raise ValueError(f"background torques for {len(background.tau_max_nm)} joints, the URDF has {len(joints)}")
    if background.gravity_compensation:
        for body in model_spec.bodies:
            if body.name != PAYLOAD_BODY:
                body.gravcomp = 1.0
    for joint, tau_max in zip(joints, background.tau_max_nm, strict=True):
        joint.actgravcomp = bool(background.gravity_compensation)
        joint.actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
        joint.actfrcrange = [-float(tau_max), float(tau_max)]
        motor = model_spec.add_actuator(name=f"motor_{joint.name}", target=joint.name)
        motor.trntype = mujoco.mjtTrn.mjTRN_JOINT
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for joint, damping in zip(joints, background.damping_nms, strict=True):
        if damping > 0:
            actuator = model_spec.add_actuator(name=f"damping_{joint.name}", target=joint.name)
            actuator.trntype = mujoco.mjtTrn.mjTRN_JOINT
            actuator.set_to_velocity(kv=float(damping))
    for joint in joints:
        sensor = model_spec.add_sensor(name=f"tau_{joint.name}", objname=joint.name)
        sensor.type = mujoco.mjtSensor.mjSENS_JOINTACTFRC
        sensor.objtype = mujoco.mjtObj.mjOBJ_JOINT
