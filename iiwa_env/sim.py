"""PyBullet simulation of one fixed-base arm, torque-controlled, with its own physics client.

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

import numpy as np
import pybullet

from iiwa_env.robot import RobotSpec

GRAVITY_MPS2 = -9.81
MAX_JOINT_SPEED_RADPS = 100.0
"""PyBullet clamps every joint's speed to this (its own default, set explicitly here) [rad/s]."""

GOAL_COLOURS_RGBA = (
    (1.0, 0.41, 0.71, 0.8),  # goal 1: pink, as in the report
    (1.0, 0.85, 0.0, 0.8),  # goal 2: yellow
    (0.2, 0.8, 0.9, 0.8),
    (0.5, 0.9, 0.3, 0.8),
)


class BulletSim:
    """One arm in one PyBullet world stepped at `time_step_s`, `steps_per_call` steps per `step`.

    Args:
        spec: the robot to load.
        time_step_s: physics step [s]; 0.001 for 1 kHz.
        steps_per_call: physics steps that one `step` call advances with the same torque (a
            zero-order hold done inside PyBullet through its numSubSteps, bit-identical to calling
            `step` that many times with steps_per_call=1, and faster).
        gui: open PyBullet's GUI window instead of the headless DIRECT mode. Needs a display.
    """

    def __init__(self, spec: RobotSpec, time_step_s: float = 1e-3, gui: bool = False, steps_per_call: int = 1) -> None:
        if gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            raise RuntimeError(
                "render_mode='human' needs a display (PyBullet GUI), but DISPLAY is not set; "
                "use render_mode='rgb_array' for headless rendering"
            )
        self.spec = spec
        self.time_step_s = float(time_step_s)
        self._cid = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not connect to a PyBullet physics server")
        self._open = True
        cid = self._cid
        pybullet.setGravity(0.0, 0.0, GRAVITY_MPS2, physicsClientId=cid)
        if steps_per_call < 1:
            raise ValueError(f"steps_per_call must be >= 1, got {steps_per_call}")
        self.steps_per_call = int(steps_per_call)
        pybullet.setPhysicsEngineParameter(
            fixedTimeStep=self.time_step_s * self.steps_per_call,
            numSubSteps=self.steps_per_call if self.steps_per_call > 1 else 0,
            physicsClientId=cid,
        )
        self.robot_id = pybullet.loadURDF(
            spec.urdf_path,
            basePosition=[0.0, 0.0, 0.0],
            useFixedBase=True,
            flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        n_links = pybullet.getNumJoints(self.robot_id, physicsClientId=cid)
        joint_infos = [pybullet.getJointInfo(self.robot_id, j, physicsClientId=cid) for j in range(n_links)]
        self.joint_indices = [info[0] for info in joint_infos if info[2] == pybullet.JOINT_REVOLUTE]
        if len(self.joint_indices) != spec.n_joints:
            raise ValueError(
                f"{spec.urdf_path} has {len(self.joint_indices)} revolute joints, the spec says {spec.n_joints}"
            )
        link_names = [info[12].decode() for info in joint_infos]
        if spec.ee_frame not in link_names:
            raise ValueError(f"link {spec.ee_frame!r} is not in {spec.urdf_path}")
        self.ee_link_index = link_names.index(spec.ee_frame)
        self._n = spec.n_joints
        for link in range(-1, n_links):
            # Two calls on purpose: with maxJointVelocity in the same call, pybullet 3.2.7 silently
            # keeps the URDF's joint damping (0.5 N m s/rad here). tests/test_sim.py catches that.
            pybullet.changeDynamics(
                self.robot_id, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=cid
            )
            pybullet.changeDynamics(self.robot_id, link, maxJointVelocity=MAX_JOINT_SPEED_RADPS, physicsClientId=cid)
        pybullet.setJointMotorControlArray(
            self.robot_id,
            self.joint_indices,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[0.0] * self._n,
            forces=[0.0] * self._n,
            physicsClientId=cid,
        )
        self._marker_ids: list[int] = []
        ee_dynamics = pybullet.getDynamicsInfo(self.robot_id, self.ee_link_index, physicsClientId=cid)
        self._ee_link_mass_kg, self._ee_link_inertia = ee_dynamics[0], list(ee_dynamics[2])

    def set_payload_mass(self, payload_kg: float) -> None:
        """Add a point mass [kg] at the end-effector link's centre of mass (0 restores the URDF).

        The inertia about the centre of mass is set again in a second call on purpose: a new mass
        makes pybullet 3.2.7 recompute it from the collision mesh (tests/test_robustness.py).
        """
        cid = self.client_id
        mass_kg = self._ee_link_mass_kg + float(payload_kg)
        pybullet.changeDynamics(self.robot_id, self.ee_link_index, mass=mass_kg, physicsClientId=cid)
        pybullet.changeDynamics(
            self.robot_id, self.ee_link_index, localInertiaDiagonal=self._ee_link_inertia, physicsClientId=cid
        )

    def set_joint_damping(self, damping: np.ndarray) -> None:
        """Viscous damping per joint [N m s/rad] (0 in the nominal setup)."""
        cid = self.client_id
        for j, d in zip(self.joint_indices, damping, strict=True):
            pybullet.changeDynamics(self.robot_id, j, jointDamping=float(d), physicsClientId=cid)

    def set_joint_friction(self, friction_nm: np.ndarray) -> None:
        """Coulomb friction per joint [N m], as PyBullet models it: a velocity motor with target 0 and
        that maximum force, solved with the other constraints (approximate; 0 switches it off)."""
        pybullet.setJointMotorControlArray(
            self.robot_id,
            self.joint_indices,
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[0.0] * self._n,
            forces=[float(f) for f in friction_nm],
            physicsClientId=self.client_id,
        )

    @property
    def client_id(self) -> int:
        """The PyBullet physics client id; raises once the simulation is closed."""
        if not self._open:
            raise RuntimeError("the simulation is closed")
        return self._cid

    @property
    def is_open(self) -> bool:
        """False once `close` has run."""
        return self._open

    def reset_state(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Set joint positions [rad] and velocities [rad/s] directly (no dynamics)."""
        cid = self.client_id
        for j, qj, dqj in zip(self.joint_indices, q, dq, strict=True):
            pybullet.resetJointState(self.robot_id, j, float(qj), float(dqj), physicsClientId=cid)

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

    def ee_position(self) -> np.ndarray:
        """PyBullet's own world position of the end-effector link frame [m] (for cross-checks)."""
        state = pybullet.getLinkState(
            self.robot_id, self.ee_link_index, computeForwardKinematics=True, physicsClientId=self.client_id
        )
        return np.asarray(state[4], dtype=np.float64)

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """PyBullet's inverse dynamics [N m] on this body (for cross-checks against Pinocchio)."""
        tau = pybullet.calculateInverseDynamics(
            self.robot_id,
            list(map(float, q)),
            list(map(float, dq)),
            list(map(float, ddq)),
            physicsClientId=self.client_id,
        )
        return np.asarray(tau, dtype=np.float64)

    def count_bodies(self) -> int:
        """Number of bodies in this world (the arm plus any goal markers)."""
        return int(pybullet.getNumBodies(physicsClientId=self.client_id))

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
