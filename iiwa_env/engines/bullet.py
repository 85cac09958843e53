"""PyBullet simulation of fixed-base arms, one or several in one world, torque-controlled.

Every `BulletSim` connects its own physics server and passes its id to every call (never the
module-global default client), so any number of them can live in one process without sharing state.
`pybullet_utils.bullet_client.BulletClient` does the same but wraps every call through `__getattr__`,
which adds microseconds to every call of the hot loop; hence the explicit id.

The setup removes the defaults that make PyBullet disagree with a rigid-body model of the URDF
(each measured against Pinocchio in tests/test_sim.py):

- inertia from the URDF (`URDF_USE_INERTIA_FROM_FILE`), not recomputed from collision shapes;
- joint damping and link damping set to zero unless asked for;
- the default velocity motors switched off, so the torque sent is the only actuation;
- no ground plane and no self-collision: the arm moves in free space;
- joint speeds clamped at `MAX_JOINT_SPEED_RADPS` (PyBullet's own default clamp, made explicit).
"""

from __future__ import annotations

import contextlib
import os
import sys
from dataclasses import dataclass

import numpy as np
import pybullet

from iiwa_env.perturbations import Dynamics
from iiwa_env.robots import RobotSpec
from iiwa_env.scenes import Box, Cylinder, Primitive, Scene
from iiwa_env.world import (
    DEFAULT_WORLD,
    GOAL_COLOURS_RGBA,
    GRAVITY_MPS2,
    MAX_JOINT_SPEED_RADPS,
    SimWorld,
    arm_base_positions,
)


@dataclass(frozen=True)
class ArmBody:
    """One arm loaded in a PyBullet world: its body id, revolute joint indices, end-effector link
    and that link's URDF mass and inertia (which a payload is added to), and the URDF masses and principal
    inertias of each joint's child link (which `link_mass_scale` scales)."""

    robot_id: int
    joint_indices: list[int]
    ee_link_index: int
    base_position_m: tuple[float, float, float]
    ee_link_mass_kg: float
    ee_link_inertia: list[float]
    link_masses_kg: tuple[float, ...] = ()
    link_inertias: tuple[tuple[float, float, float], ...] = ()


def _load_arm(cid: int, spec: RobotSpec, base_position_m: tuple[float, float, float]) -> ArmBody:
    """Load `spec`'s URDF as a fixed-base body at `base_position_m` and remove PyBullet's defaults
    (see the module docstring); its links collide with nothing."""
    robot_id = pybullet.loadURDF(
        spec.urdf_path,
        basePosition=list(base_position_m),
        useFixedBase=True,
        flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
        physicsClientId=cid,
    )
    n_links = pybullet.getNumJoints(robot_id, physicsClientId=cid)
    joint_infos = [pybullet.getJointInfo(robot_id, j, physicsClientId=cid) for j in range(n_links)]
    joint_indices = [info[0] for info in joint_infos if info[2] == pybullet.JOINT_REVOLUTE]
    if len(joint_indices) != spec.n_joints:
        raise ValueError(f"{spec.urdf_path} has {len(joint_indices)} revolute joints, the spec says {spec.n_joints}")
    link_names = [info[12].decode() for info in joint_infos]
    if spec.ee_frame not in link_names:
        raise ValueError(f"link {spec.ee_frame!r} is not in {spec.urdf_path}")
    ee_link_index = link_names.index(spec.ee_frame)
    for link in range(-1, n_links):
        # Two calls on purpose: with maxJointVelocity in the same call, pybullet 3.2.7 silently
        # keeps the URDF's joint damping (0.5 N m s/rad here). tests/test_sim.py catches that.
        pybullet.changeDynamics(
            robot_id, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=cid
        )
        pybullet.changeDynamics(robot_id, link, maxJointVelocity=MAX_JOINT_SPEED_RADPS, physicsClientId=cid)
        # No contacts anywhere (the docstring's free space): group and mask 0 keep every link out
        # of the collision pairs, also between the arms of one world.
        pybullet.setCollisionFilterGroupMask(robot_id, link, 0, 0, physicsClientId=cid)
    pybullet.setJointMotorControlArray(
        robot_id,
        joint_indices,
        pybullet.VELOCITY_CONTROL,
        targetVelocities=[0.0] * spec.n_joints,
        forces=[0.0] * spec.n_joints,
        physicsClientId=cid,
    )
    ee_dynamics = pybullet.getDynamicsInfo(robot_id, ee_link_index, physicsClientId=cid)
    links = [pybullet.getDynamicsInfo(robot_id, j, physicsClientId=cid) for j in joint_indices]
    return ArmBody(
        robot_id,
        joint_indices,
        ee_link_index,
        base_position_m,
        ee_dynamics[0],
        list(ee_dynamics[2]),
        link_masses_kg=tuple(info[0] for info in links),
        link_inertias=tuple(tuple(info[2]) for info in links),
    )


ARM_GROUP, OBSTACLE_GROUP = 1, 2
"""Collision filter groups of a scene's world: the arm's links and the obstacles."""
OBSTACLE_RGBA = (0.55, 0.5, 0.45, 1.0)
"""The colour of a scene's obstacles in PyBullet's renderer."""


def _bullet_shape(primitive: Primitive) -> dict:
    """PyBullet's shape keywords of a primitive (its cylinders take the full length)."""
    if isinstance(primitive, Box):
        return {"shapeType": pybullet.GEOM_BOX, "halfExtents": list(primitive.half_extents_m)}
    if isinstance(primitive, Cylinder):
        return {
            "shapeType": pybullet.GEOM_CYLINDER,
            "radius": primitive.radius_m,
            "length": 2.0 * primitive.half_length_m,
        }
    return {"shapeType": pybullet.GEOM_SPHERE, "radius": primitive.radius_m}


class BulletSim:
    """`world.n_arms` copies of one arm in one PyBullet world stepped at `world.time_step_s`,
    `world.steps_per_call` steps per `step`.

    Arm 0 stands at the origin and is the arm of the single-arm methods (`step`, `joint_state`,
    `reset_state`, ...); the `*_rows` methods and the `arm=` arguments address every arm of a world
    of several, whose bases stand `ARM_SPACING_M` apart. The arms never touch (no collision pairs)
    and PyBullet solves each fixed-base arm as its own island, so each arm's motion is the one it
    would have alone in a world, to the bit (tests/test_sim.py).

    Args:
        spec: the robot to load.
        world: the physics step (0.001 s for 1 kHz); `gui` opens PyBullet's GUI window instead of the
            headless DIRECT mode and needs a display; `steps_per_call` physics steps advance with the same
            torque in one `step` (a zero-order hold done inside PyBullet through its numSubSteps,
            bit-identical to calling `step` that many times with steps_per_call=1, and faster).
    """

    def __init__(self, spec: RobotSpec, world: SimWorld = DEFAULT_WORLD) -> None:
        if world.gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            raise RuntimeError(
                "render_mode='human' needs a display (PyBullet GUI), but DISPLAY is not set; "
                "use render_mode='rgb_array' for headless rendering"
            )
        if spec.with_rotor_inertia:
            raise ValueError("rotor_inertia needs backend='mujoco': PyBullet has no joint armature")
        self.spec = spec
        self.time_step_s = float(world.time_step_s)
        self._cid = pybullet.connect(pybullet.GUI if world.gui else pybullet.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not connect to a PyBullet physics server")
        self._open = True
        cid = self._cid
        pybullet.setGravity(0.0, 0.0, GRAVITY_MPS2, physicsClientId=cid)
        self.steps_per_call = int(world.steps_per_call)
        pybullet.setPhysicsEngineParameter(
            fixedTimeStep=self.time_step_s * self.steps_per_call,
            numSubSteps=self.steps_per_call if self.steps_per_call > 1 else 0,
            physicsClientId=cid,
        )
        try:
            self.arms = [_load_arm(cid, spec, base) for base in arm_base_positions(world.n_arms)]
        except Exception:
            self.close()
            raise
        self._n = spec.n_joints
        arm = self.arms[0]
        self.robot_id, self.joint_indices, self.ee_link_index = arm.robot_id, arm.joint_indices, arm.ee_link_index
        self._marker_ids: list[int] = []
        self._obstacle_ids: list[int] = []
        self._obstacle_index: dict[int, int] = {}  # body id -> its primitive's index in the scene
        self._link_scales: list[np.ndarray | None] = [None] * self.n_arms  # None: the URDF's masses

    @property
    def n_arms(self) -> int:
        """Arms in this world."""
        return len(self.arms)

    def apply_dynamics(self, dynamics: Dynamics, arm: int = 0) -> None:
        """Give an episode's drawn link masses, payload, joint damping and joint friction to arm `arm`."""
        if dynamics.link_mass_scale is not None or self._link_scales[arm] is not None:
            self.set_link_mass_scale(dynamics.link_mass_scale, arm=arm)
        self.set_payload_mass(dynamics.payload_mass, arm=arm)
        self.set_joint_damping(dynamics.joint_damping, arm=arm)
        self.set_joint_friction(dynamics.joint_friction, arm=arm)

    def set_link_mass_scale(self, scale: np.ndarray | None, arm: int = 0) -> None:
        """Each joint's child link's URDF mass and principal inertias times scale[j] (None restores the URDF's);
        the payload, if any, is set again on top (`set_payload_mass`)."""
        cid, body = self.client_id, self.arms[arm]
        factors = np.ones(self._n) if scale is None else np.asarray(scale, dtype=np.float64)
        for j, factor, mass_kg, inertia in zip(
            body.joint_indices, factors.tolist(), body.link_masses_kg, body.link_inertias, strict=True
        ):
            pybullet.changeDynamics(body.robot_id, j, mass=mass_kg * factor, physicsClientId=cid)
            scaled = [i * factor for i in inertia]
            pybullet.changeDynamics(body.robot_id, j, localInertiaDiagonal=scaled, physicsClientId=cid)
        self._link_scales[arm] = None if scale is None else factors

    def set_payload_mass(self, payload_kg: float, arm: int = 0) -> None:
        """Add a point mass [kg] at the end-effector link's centre of mass of `arm` (0 restores the URDF).

        The inertia about the centre of mass is set again in a second call on purpose: a new mass
        makes pybullet 3.2.7 recompute it from the collision mesh (tests/test_robustness.py).
        """
        cid, body = self.client_id, self.arms[arm]
        mass_kg, inertia = body.ee_link_mass_kg, body.ee_link_inertia
        scales = self._link_scales[arm]
        if scales is not None and body.ee_link_index in body.joint_indices:
            factor = float(scales[body.joint_indices.index(body.ee_link_index)])
            mass_kg, inertia = mass_kg * factor, [i * factor for i in inertia]
        pybullet.changeDynamics(
            body.robot_id, body.ee_link_index, mass=mass_kg + float(payload_kg), physicsClientId=cid
        )
        pybullet.changeDynamics(body.robot_id, body.ee_link_index, localInertiaDiagonal=inertia, physicsClientId=cid)

    def set_joint_damping(self, damping: np.ndarray, arm: int = 0) -> None:
        """Viscous damping per joint [N m s/rad] of `arm` (0 in the nominal setup)."""
        cid, body = self.client_id, self.arms[arm]
        for j, d in zip(body.joint_indices, damping, strict=True):
            pybullet.changeDynamics(body.robot_id, j, jointDamping=float(d), physicsClientId=cid)

    def set_joint_friction(self, friction_nm: np.ndarray, arm: int = 0) -> None:
        """Coulomb friction per joint [N m] of `arm`, as PyBullet models it: a velocity motor with target
        0 and that maximum force, solved with the other constraints (approximate; 0 switches it off)."""
        body = self.arms[arm]
        pybullet.setJointMotorControlArray(
            body.robot_id,
            body.joint_indices,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[0.0] * self._n,
            forces=[float(f) for f in friction_nm],
            physicsClientId=self.client_id,
        )

    @property
    def client_id(self) -> int:
        """The PyBullet physics client id (for PyBullet's own calls); raises once the simulation is closed."""
        self.check_open()
        return self._cid

    def check_open(self) -> None:
        """RuntimeError once `close` has run."""
        if not self._open:
            raise RuntimeError("the simulation is closed")

    @property
    def applies_background(self) -> bool:
        """False: on PyBullet the env adds the background torques (g(q), -D dq) at each physics step."""
        return False

    @property
    def is_open(self) -> bool:
        """False once `close` has run."""
        return self._open

    def reset_state(self, q: np.ndarray, dq: np.ndarray, arm: int = 0) -> None:
        """Set `arm`'s joint positions [rad] and velocities [rad/s] directly (no dynamics)."""
        cid, body = self.client_id, self.arms[arm]
        for j, qj, dqj in zip(body.joint_indices, q, dq, strict=True):
            pybullet.resetJointState(body.robot_id, j, float(qj), float(dqj), physicsClientId=cid)

    def step_rows(self, tau_nm: np.ndarray) -> None:
        """Apply joint torques tau_nm (n_arms, n) [N m], row i to arm i, and advance the whole world
        by `steps_per_call` physics steps in one `stepSimulation`."""
        cid = self.client_id
        torque_control = pybullet.TORQUE_CONTROL
        for body, tau_row in zip(self.arms, tau_nm.tolist(), strict=True):
            pybullet.setJointMotorControlArray(
                body.robot_id, body.joint_indices, torque_control, forces=tau_row, physicsClientId=cid
            )
        pybullet.stepSimulation(physicsClientId=cid)

    def step_background_rows(self, tau_policy_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Not offered: on PyBullet the env's `Actuation` adds the background torques at each physics step."""
        raise RuntimeError("this simulation has no background torques: step it with step_rows")

    def joint_states_rows(self) -> np.ndarray:
        """Every arm's joint state as rows (n_arms, 2 n): q [rad] then dq [rad/s]."""
        cid = self.client_id
        rows = []
        for body in self.arms:
            q, dq, _, _ = zip(
                *pybullet.getJointStates(body.robot_id, body.joint_indices, physicsClientId=cid), strict=True
            )
            rows.append(q + dq)
        return np.array(rows)

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques tau [N m] for `steps_per_call` physics steps.

        A torque command in PyBullet lasts a single `stepSimulation` (all of its internal
        substeps), so callers re-send it at every call.
        """
        cid = self.client_id
        pybullet.setJointMotorControlArray(
            self.robot_id, self.joint_indices, pybullet.TORQUE_CONTROL, forces=tau.tolist(), physicsClientId=cid
        )
        pybullet.stepSimulation(physicsClientId=cid)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions q [rad] and velocities dq [rad/s], shape (n,) each."""
        q, dq = self.joint_state_lists()
        return np.array(q), np.array(dq)

    def joint_state_lists(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """`joint_state` as tuples of Python floats, for callers that build their own arrays."""
        states = pybullet.getJointStates(self.robot_id, self.joint_indices, physicsClientId=self.client_id)
        q, dq, _, _ = zip(*states, strict=True)  # per joint: position, velocity, reaction wrench, torque
        return q, dq

    def count_bodies(self) -> int:
        """Number of bodies in this world (the arm plus any goal markers)."""
        return int(pybullet.getNumBodies(physicsClientId=self.client_id))

    def load_scene(self, scene: Scene | None) -> None:
        """Replace the world's obstacles with `scene`'s: static bodies (mass 0) with one collision and one
        visual shape each, around arm 0; None removes them."""
        cid = self.client_id
        if self.n_arms > 1 and scene is not None:
            raise ValueError("scenes need a world of one arm (the vector env has no scenes)")
        for body in self._obstacle_ids:
            pybullet.removeBody(body, physicsClientId=cid)
        self._obstacle_ids, self._obstacle_index = [], {}
        # The arm's links collide with the obstacles only (group 1 meets mask 2), never with themselves; without
        # a scene, with nothing (group and mask 0, as loaded).
        arm_group, arm_mask = (0, 0) if scene is None else (ARM_GROUP, OBSTACLE_GROUP)
        for link in range(-1, pybullet.getNumJoints(self.robot_id, physicsClientId=cid)):
            pybullet.setCollisionFilterGroupMask(self.robot_id, link, arm_group, arm_mask, physicsClientId=cid)
        for primitive in () if scene is None else scene.primitives:
            shape = _bullet_shape(primitive)
            if "length" in shape:  # a cylinder: its collision shape names the length "height"
                collision = pybullet.createCollisionShape(
                    shapeType=shape["shapeType"], radius=shape["radius"], height=shape["length"], physicsClientId=cid
                )
            else:
                collision = pybullet.createCollisionShape(**shape, physicsClientId=cid)
            visual = pybullet.createVisualShape(**shape, rgbaColor=OBSTACLE_RGBA, physicsClientId=cid)
            body = pybullet.createMultiBody(
                baseMass=0.0,
                baseCollisionShapeIndex=collision,
                baseVisualShapeIndex=visual,
                basePosition=list(primitive.centre_m),
                baseOrientation=list(primitive.quat_xyzw),
                physicsClientId=cid,
            )
            pybullet.setCollisionFilterGroupMask(body, -1, OBSTACLE_GROUP, ARM_GROUP, physicsClientId=cid)
            self._obstacle_index[body] = len(self._obstacle_ids)
            self._obstacle_ids.append(body)

    def obstacle_contact(self) -> tuple[str, int] | None:
        """A contact between arm 0 and the scene after the last step, as (the URDF link's name, the obstacle's
        index in the scene), or None. A contact is a point at a distance <= 0: PyBullet also keeps manifold points
        that are still apart, up to its contact processing threshold (millimetres), which are no touch."""
        if not self._obstacle_ids:
            return None
        cid = self.client_id
        for point in pybullet.getContactPoints(bodyA=self.robot_id, physicsClientId=cid):
            if point[2] in self._obstacle_index and point[8] <= 0.0:  # point[8]: contactDistance [m]
                link = point[3]
                if link < 0:
                    name = pybullet.getBodyInfo(self.robot_id, physicsClientId=cid)[0].decode()
                else:
                    name = pybullet.getJointInfo(self.robot_id, link, physicsClientId=cid)[12].decode()
                return name, self._obstacle_index[point[2]]
        return None

    def show_goals(self, goals: np.ndarray, radius_m: float = 0.03) -> None:
        """Draw the goals as visual-only spheres (no collision, no mass), reusing earlier markers."""
        cid = self.client_id
        hidden = [0.0, 0.0, -10.0]
        for i in range(len(self._marker_ids), len(goals)):
            shape = pybullet.createVisualShape(
                pybullet.GEOM_SPHERE,
                radius=radius_m,
                rgbaColor=GOAL_COLOURS_RGBA[i % len(GOAL_COLOURS_RGBA)],
                physicsClientId=cid,
            )
            self._marker_ids.append(
                pybullet.createMultiBody(
                    baseMass=0.0, baseCollisionShapeIndex=-1, baseVisualShapeIndex=shape, physicsClientId=cid
                )
            )
        for i, marker in enumerate(self._marker_ids):
            position = list(map(float, goals[i])) if i < len(goals) else hidden
            pybullet.resetBasePositionAndOrientation(marker, position, [0.0, 0.0, 0.0, 1.0], physicsClientId=cid)

    def render_rgb(self, width: int, height: int) -> np.ndarray:
        """An RGB frame, uint8 of shape (height, width, 3), from PyBullet's software renderer."""
        cid = self.client_id
        view = pybullet.computeViewMatrixFromYawPitchRoll(
            cameraTargetPosition=[0.3, 0.15, 0.6], distance=2.0, yaw=60.0, pitch=-20.0, roll=0.0, upAxisIndex=2
        )
        projection = pybullet.computeProjectionMatrixFOV(fov=50.0, aspect=width / height, nearVal=0.05, farVal=10.0)
        _, _, rgba, _, _ = pybullet.getCameraImage(
            width,
            height,
            viewMatrix=view,
            projectionMatrix=projection,
            renderer=pybullet.ER_TINY_RENDERER,
            physicsClientId=cid,
        )
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()

    def close(self) -> None:
        """Disconnect this physics server; calling it again does nothing."""
        if self._open:
            self._open = False
            pybullet.disconnect(physicsClientId=self._cid)

    def __del__(self) -> None:
        with contextlib.suppress(Exception):  # at interpreter exit pybullet may be gone already
            self.close()
