"""MuJoCo simulation of fixed-base arms with `BulletSim`'s interface: the second physics engine (extra `mujoco`).

MuJoCo compiles the same URDF PyBullet loads, with what would make it disagree with a rigid-body model
of that URDF removed (each measured against Pinocchio in tests/test_mujoco.py):

- visual and collision elements dropped before compiling: the arm moves in free space with no contacts
  (as on PyBullet), and MuJoCo needs none of the meshes; rendering stays with the PyBullet backend;
- `fusestatic="false"`: links on fixed joints stay bodies (a fused end-effector frame would vanish);
- `balanceinertia="false"`: the URDF's inertia as written;
- the URDF's joint damping and friction, which MuJoCo's URDF import reads, set to 0 (PyBullet's are switched
  off too); the episode's drawn damping and friction set them again;
- MuJoCo's semi-implicit Euler integrator (v+ = v + dt a, q+ = q + dt v+), the scheme PyBullet steps with,
  so that the two engines differ in their solvers and not in the integration rule.

Torques go into `qfrc_applied` (generalised forces, no actuator model), as PyBullet's torque control.
Each arm has its own `MjModel` and `MjData` (an episode's payload or damping changes one arm's model).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np

from iiwa_env.perturbations import Dynamics
from iiwa_env.robots import RobotSpec
from iiwa_env.sim import GRAVITY_MPS2, check_world

INSTALL_HINT = 'the MuJoCo backend needs the mujoco extra: pip install -e ".[mujoco]"'


def import_mujoco() -> Any:
    """The `mujoco` module, or an ImportError that names the extra to install."""
    try:
        import mujoco
    except ImportError as error:
        raise ImportError(INSTALL_HINT) from error
    return mujoco


def mujoco_xml(spec: RobotSpec) -> str:
    """`spec`'s URDF without visual and collision elements, with the compiler settings of the docstring."""
    root = ET.parse(spec.urdf_path).getroot()
    for link in root.iter("link"):
        for tag in ("visual", "collision"):
            for element in link.findall(tag):
                link.remove(element)
    extension = ET.SubElement(root, "mujoco")
    ET.SubElement(extension, "compiler", {"fusestatic": "false", "discardvisual": "true", "balanceinertia": "false"})
    return ET.tostring(root, encoding="unicode")


def compile_arm(spec: RobotSpec, time_step_s: float) -> Any:
    """`spec`'s arm compiled by MuJoCo: no damping or friction, the spec's armature (its rotor inertia with
    `with_rotor_inertia`, else none), gravity along -z, semi-implicit Euler at time_step_s. Raises
    ValueError when the compiled joints are not the spec's."""
    mujoco = import_mujoco()
    model = mujoco.MjModel.from_xml_string(mujoco_xml(spec))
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
    return model


class MujocoSim:
    """`n_arms` copies of one arm, each its own MuJoCo model and data, stepped at `time_step_s`,
    `steps_per_call` steps per `step` (the torque held over them). The arguments and methods are
    `BulletSim`'s; `gui` (a window) and rendering are not offered on this backend.

    Raises ImportError naming the `mujoco` extra when MuJoCo is not installed.
    """

    def __init__(
        self,
        spec: RobotSpec,
        time_step_s: float = 1e-3,
        gui: bool = False,
        steps_per_call: int = 1,
        n_arms: int = 1,
    ) -> None:
        if gui:
            raise ValueError("render_mode='human' needs backend='pybullet': the MuJoCo backend has no window")
        check_world(steps_per_call=steps_per_call, n_arms=n_arms)
        self._mujoco = import_mujoco()
        self.spec = spec
        self.time_step_s = float(time_step_s)
        self.steps_per_call = int(steps_per_call)
        first = compile_arm(spec, self.time_step_s)
        self.models = [first] + [compile_arm(spec, self.time_step_s) for _ in range(n_arms - 1)]
        self.datas = [self._mujoco.MjData(model) for model in self.models]
        ee_body = self._mujoco.mj_name2id(first, self._mujoco.mjtObj.mjOBJ_BODY, spec.ee_frame)
        if ee_body < 0:
            raise ValueError(f"link {spec.ee_frame!r} is not a body of {spec.urdf_path} in MuJoCo")
        self.ee_body = ee_body
        self._ee_mass_kg = float(first.body_mass[ee_body])
        self._open = True

    @property
    def n_arms(self) -> int:
        """Arms in this world."""
        return len(self.models)

    @property
    def is_open(self) -> bool:
        """False once `close` has run."""
        return self._open

    @property
    def client_id(self) -> int:
        """0 while open (the PyBullet backend's handle); raises once the simulation is closed."""
        self._check_open()
        return 0

    def _check_open(self) -> None:
        if not self._open:
            raise RuntimeError("the simulation is closed")

    def apply_dynamics(self, dynamics: Dynamics, arm: int = 0) -> None:
        """Give an episode's drawn payload, joint damping and joint friction to arm `arm`."""
        self.set_payload_mass(dynamics.payload_mass, arm=arm)
        self.set_joint_damping(dynamics.joint_damping, arm=arm)
        self.set_joint_friction(dynamics.joint_friction, arm=arm)

    def set_payload_mass(self, payload_kg: float, arm: int = 0) -> None:
        """Add a point mass [kg] at the end-effector body's centre of mass (its inertia about the centre of
        mass unchanged, as on PyBullet; 0 restores the URDF)."""
        self._check_open()
        model = self.models[arm]
        model.body_mass[self.ee_body] = self._ee_mass_kg + float(payload_kg)
        self._mujoco.mj_setConst(model, self.datas[arm])

    def set_joint_damping(self, damping: np.ndarray, arm: int = 0) -> None:
        """Viscous damping per joint [N m s/rad] of `arm` (0 in the nominal setup; MuJoCo's Euler integrator
        treats it implicitly)."""
        self._check_open()
        self.models[arm].dof_damping[:] = np.asarray(damping, dtype=np.float64)

    def set_joint_friction(self, friction_nm: np.ndarray, arm: int = 0) -> None:
        """Coulomb friction per joint [N m] of `arm`, as MuJoCo models it: a friction-loss constraint of that
        maximum torque in its soft solver (approximate; 0 switches it off)."""
        self._check_open()
        self.models[arm].dof_frictionloss[:] = np.asarray(friction_nm, dtype=np.float64)

    def reset_state(self, q: np.ndarray, dq: np.ndarray, arm: int = 0) -> None:
        """Set `arm`'s joint positions [rad] and velocities [rad/s] directly (no dynamics)."""
        self._check_open()
        data = self.datas[arm]
        self._mujoco.mj_resetData(self.models[arm], data)
        data.qpos[:] = q
        data.qvel[:] = dq

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques tau [N m] to arm 0 for `steps_per_call` physics steps."""
        self._check_open()
        data = self.datas[0]
        data.qfrc_applied[:] = tau
        self._mujoco.mj_step(self.models[0], data, self.steps_per_call)

    def step_rows(self, tau_nm: np.ndarray) -> None:
        """Apply joint torques tau_nm (n_arms, n) [N m], row i to arm i, and advance every arm by
        `steps_per_call` physics steps."""
        self._check_open()
        step = self._mujoco.mj_step
        for model, data, tau_row in zip(self.models, self.datas, tau_nm, strict=True):
            data.qfrc_applied[:] = tau_row
            step(model, data, self.steps_per_call)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions q [rad] and velocities dq [rad/s] of arm 0, shape (n,) each."""
        self._check_open()
        return self.datas[0].qpos.copy(), self.datas[0].qvel.copy()

    def joint_state_lists(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """`joint_state` as tuples of Python floats."""
        q, dq = self.joint_state()
        return tuple(q.tolist()), tuple(dq.tolist())

    def joint_states_rows(self) -> np.ndarray:
        """Every arm's joint state as rows (n_arms, 2 n): q [rad] then dq [rad/s]."""
        self._check_open()
        return np.array([np.concatenate([data.qpos, data.qvel]) for data in self.datas])

    def show_goals(self, goals: np.ndarray, radius_m: float = 0.03) -> None:
        """Nothing to draw: this backend has no window or renderer."""

    def render_rgb(self, width: int, height: int) -> np.ndarray:
        """Not offered on this backend (its arm is compiled without meshes)."""
        raise ValueError("render_mode='rgb_array' needs backend='pybullet': the MuJoCo backend does not render")

    def close(self) -> None:
        """Release the models (idempotent)."""
        self._open = False
        self.models, self.datas = [], []
