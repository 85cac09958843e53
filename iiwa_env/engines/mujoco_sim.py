"""MuJoCo simulation of fixed-base arms with the `Simulator` interface: the second physics engine (extra `mujoco`).

Each arm has its own `MjModel` and `MjData` (an episode's payload or damping changes one arm's model),
compiled by `mujoco_model.compile_arm` from the URDF PyBullet loads. Torques go into `qfrc_applied`
(generalised forces, no actuator model), as PyBullet's torque control, except in a simulation built with
`BackgroundTorques`: there the model's actuators apply the policy's torque with g(q) and -D dq at every
physics step, and `step_background_rows` advances all arms by one control period in one call of MuJoCo's
`rollout` (C, `threads` threads; 0 steps them on the calling thread).
"""

from __future__ import annotations

import numpy as np

from iiwa_env.actuation import BackgroundTorques
from iiwa_env.engines.mujoco_model import OBSTACLE_PREFIX, PAYLOAD_BODY, compile_arm, import_mujoco
from iiwa_env.perturbations import Dynamics
from iiwa_env.robots import RobotSpec
from iiwa_env.scenes import Scene
from iiwa_env.world import DEFAULT_WORLD, SimWorld


class MujocoSim:
    """`world.n_arms` copies of one arm, each its own MuJoCo model and data, stepped at `world.time_step_s`,
    `world.steps_per_call` steps per `step` (the torque held over them). The arguments and methods are
    `BulletSim`'s; `gui` (a window) and rendering are not offered on this backend. With `background`
    the arms are stepped only by `step_background_rows` (`threads`: the rollout's C threads).

    Raises ImportError naming the `mujoco` extra when MuJoCo is not installed.
    """

    def __init__(
        self,
        spec: RobotSpec,
        world: SimWorld = DEFAULT_WORLD,
        *,
        background: BackgroundTorques | None = None,
        threads: int = 0,
    ) -> None:
        if world.gui:
            raise ValueError("render_mode='human' needs backend='pybullet': the MuJoCo backend has no window")
        self._mujoco = import_mujoco()
        self.spec = spec
        self.time_step_s = float(world.time_step_s)
        self.steps_per_call = int(world.steps_per_call)
        self.background = background
        self.models = [compile_arm(spec, self.time_step_s, background) for _ in range(world.n_arms)]
        self.datas = [self._mujoco.MjData(model) for model in self.models]
        self.ee_body = self._mujoco.mj_name2id(self.models[0], self._mujoco.mjtObj.mjOBJ_BODY, spec.ee_frame)
        self.payload_body = self._mujoco.mj_name2id(self.models[0], self._mujoco.mjtObj.mjOBJ_BODY, PAYLOAD_BODY)
        model0 = self.models[0]
        self._link_bodies = [int(model0.jnt_bodyid[j]) for j in range(spec.n_joints)]  # each joint's child body
        self._link_masses_kg = model0.body_mass[self._link_bodies].copy()
        self._link_inertias = model0.body_inertia[self._link_bodies].copy()
        self._threads = threads
        self._rollout = _BackgroundRollout(self, threads) if background is not None else None
        self._dynamics: list[Dynamics | None] = [None] * world.n_arms  # the last given, kept over a recompile
        self._obstacle_geoms: dict[int, int] = {}  # geom id -> its primitive's index in the scene
        self._mj_step = self._mujoco.mj_step
        self._cache_arm0()
        self._open = True

    def _cache_arm0(self) -> None:
        """Arm 0's model, data and buffers, read once: each attribute read of an MjData array builds a new
        numpy view, and the env's 1 kHz step reads them every step."""
        self._model0, data = self.models[0], self.datas[0]
        self._data0 = data
        self._qfrc_applied, self._qpos, self._qvel = data.qfrc_applied, data.qpos, data.qvel

    @property
    def applies_background(self) -> bool:
        """True when the model's actuators apply the background torques (`step_background_rows`)."""
        return self._rollout is not None

    @property
    def n_arms(self) -> int:
        """Arms in this world."""
        return len(self.models)

    @property
    def is_open(self) -> bool:
        """False once `close` has run."""
        return self._open

    def check_open(self) -> None:
        """RuntimeError once `close` has run."""
        if not self._open:
            raise RuntimeError("the simulation is closed")

    def apply_dynamics(self, dynamics: Dynamics, arm: int = 0) -> None:
        """Give an episode's drawn link masses, payload, joint damping and joint friction to arm `arm`."""
        self._dynamics[arm] = dynamics
        self.set_link_mass_scale(dynamics.link_mass_scale, arm=arm)
        self.set_payload_mass(dynamics.payload_mass, arm=arm)
        self.set_joint_damping(dynamics.joint_damping, arm=arm)
        self.set_joint_friction(dynamics.joint_friction, arm=arm)

    def set_link_mass_scale(self, scale: np.ndarray | None, arm: int = 0) -> None:
        """Each joint's child body's URDF mass and principal inertias times scale[j] (None restores the URDF's;
        the payload is a body of its own, untouched)."""
        self.check_open()
        model = self.models[arm]
        factors = np.ones(len(self._link_bodies)) if scale is None else np.asarray(scale, dtype=np.float64)
        model.body_mass[self._link_bodies] = self._link_masses_kg * factors
        model.body_inertia[self._link_bodies] = self._link_inertias * factors[:, None]
        self._mujoco.mj_setConst(model, self.datas[arm])

    def set_payload_mass(self, payload_kg: float, arm: int = 0) -> None:
        """A point mass [kg] at the end-effector body's centre of mass: the payload body's mass (the
        end-effector's inertia about that point unchanged, as on PyBullet; 0 restores the URDF)."""
        self.check_open()
        model = self.models[arm]
        model.body_mass[self.payload_body] = float(payload_kg)
        self._mujoco.mj_setConst(model, self.datas[arm])

    def set_joint_damping(self, damping: np.ndarray, arm: int = 0) -> None:
        """Viscous damping per joint [N m s/rad] of `arm` (0 in the nominal setup; MuJoCo's Euler integrator
        treats it implicitly)."""
        self.check_open()
        self.models[arm].dof_damping[:] = np.asarray(damping, dtype=np.float64)

    def set_joint_friction(self, friction_nm: np.ndarray, arm: int = 0) -> None:
        """Coulomb friction per joint [N m] of `arm`, as MuJoCo models it: a friction-loss constraint of that
        maximum torque in its soft solver (approximate; 0 switches it off)."""
        self.check_open()
        self.models[arm].dof_frictionloss[:] = np.asarray(friction_nm, dtype=np.float64)

    def reset_state(self, q: np.ndarray, dq: np.ndarray, arm: int = 0) -> None:
        """Set `arm`'s joint positions [rad] and velocities [rad/s] directly (no dynamics)."""
        self.check_open()
        data = self.datas[arm]
        self._mujoco.mj_resetData(self.models[arm], data)
        data.qpos[:] = q
        data.qvel[:] = dq

    def step(self, tau: np.ndarray) -> None:
        """Apply joint torques tau [N m] to arm 0 for `steps_per_call` physics steps."""
        if self._rollout is not None or not self._open:  # one test on the hot path; the check raises
            self._check_torque_stepping()
        self._qfrc_applied[:] = tau
        self._mj_step(self._model0, self._data0, self.steps_per_call)

    def step_rows(self, tau_nm: np.ndarray) -> None:
        """Apply joint torques tau_nm (n_arms, n) [N m], row i to arm i, and advance every arm by
        `steps_per_call` physics steps."""
        self._check_torque_stepping()
        step = self._mujoco.mj_step
        for model, data, tau_row in zip(self.models, self.datas, tau_nm, strict=True):
            data.qfrc_applied[:] = tau_row
            step(model, data, self.steps_per_call)

    def _check_torque_stepping(self) -> None:
        self.check_open()
        if self._rollout is not None:
            raise RuntimeError("this simulation applies background torques: step it with step_background_rows")

    def step_background_rows(self, tau_policy_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Advance every arm by `steps_per_call` physics steps with the policy's torques tau_policy_nm
        (n_arms, n) [N m] held and the background torques added at each step (simulations built with
        `background`). Returns the torques applied at the last step (n_arms, n) [N m] and whether each
        joint's sum was clipped at any step (n_arms, n)."""
        self.check_open()
        if self._rollout is None:
            raise RuntimeError("this simulation has no background torques: step it with step_rows")
        return self._rollout.step(np.asarray(tau_policy_nm, dtype=np.float64))

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions q [rad] and velocities dq [rad/s] of arm 0, shape (n,) each."""
        self.check_open()
        return self._qpos.copy(), self._qvel.copy()

    def joint_state_lists(self) -> tuple[list[float], list[float]]:
        """`joint_state` as lists of Python floats (read without an intermediate copy)."""
        if not self._open:
            self.check_open()
        return self._qpos.tolist(), self._qvel.tolist()

    def joint_states_rows(self) -> np.ndarray:
        """Every arm's joint state as rows (n_arms, 2 n): q [rad] then dq [rad/s]."""
        self.check_open()
        return np.array([np.concatenate([data.qpos, data.qvel]) for data in self.datas])

    def load_scene(self, scene: Scene | None) -> None:
        """Recompile arm 0 with `scene`'s obstacles and the arm's collision meshes (`compile_arm`; None: the
        free-space model), keeping the dynamics given since construction; the state is the reset's to set."""
        self.check_open()
        if self.n_arms > 1 and scene is not None:
            raise ValueError("scenes need a world of one arm (the vector env has no scenes)")
        model = compile_arm(self.spec, self.time_step_s, self.background, scene)
        self.models[0], self.datas[0] = model, self._mujoco.MjData(model)
        self._obstacle_geoms = {} if scene is None else self._geoms_named(model, OBSTACLE_PREFIX)
        self._cache_arm0()
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = _BackgroundRollout(self, self._threads)
        if self._dynamics[0] is not None:
            self.apply_dynamics(self._dynamics[0])

    def obstacle_contact(self) -> tuple[str, int] | None:
        """A contact between arm 0 and the scene after the last step, as (the arm body's name, the obstacle's
        index in the scene), or None."""
        if not self._obstacle_geoms:
            return None
        model, data, mujoco = self.models[0], self.datas[0], self._mujoco
        for k in range(data.ncon):
            geoms = (int(data.contact[k].geom1), int(data.contact[k].geom2))
            for obstacle, other in (geoms, geoms[::-1]):
                if obstacle in self._obstacle_geoms:
                    body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[other]))
                    return body, self._obstacle_geoms[obstacle]
        return None

    def _geoms_named(self, model, prefix: str) -> dict[int, int]:
        """geom id -> the index in its name `<prefix><index>`, for the geoms so named."""
        mujoco, out = self._mujoco, {}
        for geom in range(model.ngeom):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or ""
            if name.startswith(prefix):
                out[geom] = int(name[len(prefix) :])
        return out

    def show_goals(self, goals: np.ndarray, radius_m: float = 0.03) -> None:
        """Nothing to draw: this backend has no window or renderer."""

    def render_rgb(self, width: int, height: int) -> np.ndarray:
        """Not offered on this backend (its arm is compiled without meshes)."""
        raise ValueError("render_mode='rgb_array' needs backend='pybullet': the MuJoCo backend does not render")

    def close(self) -> None:
        """Release the models and the rollout's threads (idempotent)."""
        if self._rollout is not None:
            self._rollout.close()
            self._rollout = None
        self._open = False
        self.models, self.datas = [], []
        self._qfrc_applied = self._qpos = self._qvel = self._model0 = self._data0 = None


class _BackgroundRollout:
    """One control period of every arm of a `MujocoSim` with background torques in one `rollout` call:
    each arm's state read out of its `MjData`, `steps_per_call` steps in C, the last state written back.
    The constraint solver (active only with joint friction) starts each call cold, as rollout does; its
    answer differs from continuous stepping by less than its tolerance."""

    def __init__(self, sim: MujocoSim, threads: int) -> None:
        from mujoco import rollout

        mujoco = sim._mujoco
        self._mujoco, self._sim = mujoco, sim
        self._state_spec = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
        model = sim.models[0]
        n_state, n_steps = mujoco.mj_stateSize(model, self._state_spec), sim.steps_per_call
        self._initial = np.zeros((sim.n_arms, n_state))
        self._control = np.zeros((sim.n_arms, 1, model.nu))
        self._states = np.zeros((sim.n_arms, n_steps, n_state))
        self._tau_nm = np.zeros((sim.n_arms, n_steps, model.nsensordata))
        self._tau_max_nm = np.asarray(sim.background.tau_max_nm, dtype=np.float64)
        self._thread_datas = [mujoco.MjData(model) for _ in range(max(threads, 1))]
        self._pool = rollout.Rollout(nthread=threads)

    def step(self, tau_policy_nm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mujoco, sim, state_spec = self._mujoco, self._sim, self._state_spec
        n = sim.spec.n_joints
        for row, model, data in zip(self._initial, sim.models, sim.datas, strict=True):
            mujoco.mj_getState(model, data, row, state_spec)
        self._control[:, 0, :n] = tau_policy_nm
        self._pool.rollout(
            sim.models,
            self._thread_datas,
            self._initial,
            self._control,
            nstep=sim.steps_per_call,
            state=self._states,
            sensordata=self._tau_nm,
        )
        for row, model, data in zip(self._states[:, -1], sim.models, sim.datas, strict=True):
            mujoco.mj_setState(model, data, row, state_spec)
        clipped = (np.abs(self._tau_nm) >= self._tau_max_nm).any(axis=1)
        return self._tau_nm[:, -1].copy(), clipped

    def close(self) -> None:
        self._pool.close()
