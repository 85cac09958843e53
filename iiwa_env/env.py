"""IiwaReachEnv: the torque-controlled KUKA LBR iiwa 14 reaching for goals at deadlines."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from iiwa_env import rotations, validation
from iiwa_env.engines import make_sim
from iiwa_env.obstacles import Obstacles
from iiwa_env.parts import REPORT_DEADLINES_S, EnvParts, make_parts
from iiwa_env.perturbations import DelayLine, Dynamics
from iiwa_env.reward import goal_distance_scalar
from iiwa_env.scenes import Scene, scene_features
from iiwa_env.step_info import step_info
from iiwa_env.world import PHYSICS_HZ, SimWorld

__all__ = ["PHYSICS_HZ", "REPORT_DEADLINES_S", "IiwaReachEnv"]

RENDER_MODES = ("human", "rgb_array")
MAX_RENDER_PX = 4096
"""Largest frame width or height [px]; PyBullet's TinyRenderer crashes the process far beyond it."""


class IiwaReachEnv(gym.Env):
    """
    ## Description

    A KUKA LBR iiwa 14 R820 (7 revolute joints, fixed base) simulated in PyBullet at 1 kHz, driven
    only by joint torques. From the zero configuration (arm straight up) the end effector (origin of
    `lbr_iiwa_link_7`) must be at goal 1 when the clock reads deadline 1, at goal 2 at deadline 2,
    and so on. The defaults are the task of the ROB-GY 6003 project 2 report: goal 1
    [0.7, 0.2, 0.7] m at t = 5 s, goal 2 [0.3, 0.5, 0.9] m at t = 10 s.

    With `robot=` (ArmReach-v0) the same task runs on any arm of `iiwa_env.robots.ROBOTS` or any
    `RobotSpec`, 6 or 7 joints: the episode starts at the arm's `q_start` and the fixed goals are
    its `default_goals_m`.

    Physics: gravity -9.81 m/s^2, inertia from the URDF, no joint or link damping, no friction, no
    contacts (no ground, no self-collision). PyBullet's URDF joint limits stop the joints at the
    datasheet ranges. Kinematics and dynamics for the observation, the reward and the optional
    gravity compensation come from Pinocchio on the same URDF (`iiwa_env.robots.RobotModel`).

    ## Action Space

    `Box(-1, 1, (n,), float32)`: joint torques as fractions of `action_scale` times the datasheet
    peak torques ([320, 320, 176, 176, 110, 40, 40] N m on the iiwa). Values outside [-1, 1] are
    clipped, and `info["torque_clipped"]` flags the joints. The action is held (zero-order hold) for
    the `1000 / control_freq` physics steps of one env step and re-sent at each of them. With
    `gravity_compensation=True`, Pinocchio's g(q) at each physics step is added to it, with
    `background_damping` D, -D dq at each physics step; the sum is clipped to the torque limits.
    `env.unwrapped.actuation` (`iiwa_env.actuation.Actuation`) is this map: `torque(action, q, dq)`
    and back, `action(tau, q, dq)`.

    ## Observation Space

    `obs_mode="flat"`: `Box((2 n + 11,), float32)` (3 more with `obs_error_scale_m`): q, dq,
    p_world_ee, the active goal, goal minus end effector, time left to the active deadline, the
    active goal's index, and with `obs_error_scale_m` s the goal error e as e / (norm(e) + s).
    `env.unwrapped.obs_layout` (`iiwa_env.observation.ObsLayout`) holds the table of parts, their
    slices, `pack` and `unpack`: read observations through it, never by index. The error features
    let a network resolve millimetres: normalised by the spread of the whole episode's errors, e
    itself is about 0.03 at 1 cm, while e / (|e| + 1 cm) is 0.5 there.

    `obs_mode="goal_dict"`: a `Dict` with `observation` (q, dq, p_world_ee, time left, goal index),
    `achieved_goal` (p_world_ee, 3) and `desired_goal` (active goal, 3), and a batched
    `env.compute_reward(achieved_goal, desired_goal, info)`, as Hindsight Experience Replay expects
    (it exists only in this mode, since SB3 takes its presence to mean a goal-conditioned env).

    Goal i is active from deadline i-1 up to deadline i; after the last deadline the episode ends.

    ## Rewards

    `iiwa_env.reward.RewardConfig` defines every term (dense: distance, effort, precision, speed;
    sparse: -1 outside the success tolerance); its fields are keyword arguments of the env.
    `info["reward_*"]` holds the terms, which sum to the reward.

    ## Starting State

    The arm's start posture (`RobotSpec.q_start`: q = 0 on the iiwa) plus uniform noise in
    [-init_qpos_noise, init_qpos_noise] rad on each joint (kept within
    the joint limits), dq = 0. Goals are the fixed ones, or with `goal_sampling="random"` drawn at
    each reset from the env's generator: end-effector positions of uniform random in-limit
    configurations that lie 0.45-0.81 m from the shoulder, above it, at least 0.2 m from the base's
    axis, and within 90 degrees of the previous goal seen from the shoulder (so the straight line
    between goals clears the arm). `reset(seed=s)` reproduces them.

    ## Episode End

    `terminated=True` only with `terminate_on_violation` (a speed-limit violation, as the robot's
    safety stop). `truncated=True` at the last deadline (10 s, so 10000 steps at 1 kHz for
    the defaults). The env counts its own steps, so the end is right for any `deadlines` and
    `control_freq`; the registered ids carry no `max_episode_steps` (no TimeLimit of their own).

    ## Info

    Every step: `distance` [m], `goal_index`, `ee_pos` [m], `tau` (torques applied at the last
    physics step, N m), `torque_clipped` (bool per joint), `deadline_errors` (end-effector error
    at each deadline passed so far [m]), the reward terms, `time_s` (time after the step),
    `joints_over_speed_limit` and `joints_at_position_limit` (bool per joint; within 1e-3 rad of a
    range end). On the last step also `is_success`: True iff every deadline error <=
    `success_tolerance` (False when the episode was terminated). `reset` returns `goals`
    (n_goals, 3) [m], `deadlines` [s], `time_s` = 0 and `dynamics` (the perturbations drawn).

    ## Arguments

    | argument | default | meaning |
    |----------|---------|---------|
    | `goals` | the arm's (goals) | (n_goals, 3) positions [m], (n_goals, 7) poses; a goal out of reach: `ValueError` |
    | `goal_type` | "position" | "position" or "pose": (x, y, z, qx, qy, qz, qw) goals, a unit quaternion (**) |
    | `rotation_tolerance` | 0.05 | largest deadline angle counted as success [rad] (pose goals) |
    | `deadlines` | (5.0, 10.0) | one per goal, strictly increasing [s] |
    | `goal_sampling` | "fixed" | "fixed" or "random" |
    | `control_freq` | 1000 | env steps per second [Hz]; must divide 1000 |
    | `gravity_compensation` | False | add Pinocchio's g(q) to the policy's torques (`Actuation`) |
    | `background_damping` | 0.0 | add -D dq at each physics step, D [N m s/rad] scalar or per joint (`Actuation`) |
    | `action_scale` | 1.0 | fraction of the torque limits an action of +-1 commands, (0, 1], scalar or per joint |
    | `obs_mode` | "flat" | "flat" or "goal_dict" |
    | `obs_error_scale_m` | None | append e / (norm(e) + s) to the flat observation, s [m] (not with "goal_dict") |
    | `success_tolerance` | 0.01 | largest deadline error counted as success [m] |
    | `init_qpos_noise` | 0.0 | half-width of the uniform noise on the start q [rad], 0 to 2 pi |
    | `render_mode` | None | None, "rgb_array" (headless TinyRenderer) or "human" (PyBullet GUI) |
    | `render_width`, `render_height` | 480, 360 | frame size of "rgb_array" [px] |
    | `terminate_on_violation` | False | end the episode when a joint exceeds its speed limit |
    | `payload_mass` | 0.0 | point payload at the flange [kg] (*) |
    | `joint_damping` | 0.0 | viscous joint damping [N m s/rad], scalar or per joint (*) |
    | `joint_friction` | 0.0 | Coulomb joint friction [N m], scalar or per joint (*) |
    | `obs_noise_std` | 0.0 | Gaussian noise on the observed q [rad] and dq [rad/s] (*) |
    | `action_delay` | 0 | control steps between an action and its application (*) |
    | `link_mass_scale` | 1.0 | each joint's child link's mass and inertia times this, scalar or per joint (*) |
    | `plant` | None | the arm the simulator loads, with `robot`'s joints and kinematics; `robot`'s model stays (*) |
    | `robot` | `IIWA14` | the `RobotSpec` of the arm, or a name of `iiwa_env.robots.ROBOTS` |
    | `reward` | None | a `RewardConfig`, or its fields as keywords (`reward_type`, `effort_weight`, ...) |
    | `backend` | "pybullet" | the physics engine: "pybullet" or "mujoco" (extra `mujoco`; no rendering) (***) |
    | `rotor_inertia` | False | add the arm's reflected rotor inertia to the plant and the models (MuJoCo only) (***) |
    | `physics_threads` | 0 | C threads of the rollout that steps arms with background torques (MuJoCo only) (***) |
    | `scene` | None | obstacles: a family of `iiwa_env.scenes.FAMILIES` drawn at each reset, or primitives (****) |
    | `terminate_on_contact` | False | end the episode at the first arm-obstacle contact (****) |
    | `obs_scene_slots` | 0 | k > 0: the flat observation ends with the scene's primitives, 14 numbers each (****) |
    | `parts` | None | an `EnvParts` (`iiwa_env.parts.make_parts(**keywords)`) instead of the keywords above |

    (goals) the arm's `RobotSpec.default_goals_m`: the report's two goals on the iiwa (poses:
    `RobotSpec.default_pose_goals`).

    (**) Pose goals (`IiwaPoseReach-v0`): the flat observation ends with `quat_world_ee`, `quat_world_goal`
    (qw >= 0) and `r_world_goal` = log3(R_goal R_ee^T) [rad] (`ObsLayout`); the goal dict's goals are 7
    numbers; the dense reward adds -rotation_weight * angle (`RewardConfig`); the info adds
    `rotation_error` [rad], `ee_quat` and `deadline_rotation_errors` [rad]; success needs every deadline
    angle within `rotation_tolerance` too. q and -q are the same goal everywhere (docs/environment.md).

    (***) `backend="mujoco"` compiles the same URDF in MuJoCo (`iiwa_env.engines.mujoco_model`): the same spaces,
    rewards, infos and actuation (its actuators apply the background torques, `iiwa_env.engines.mujoco_sim`); the
    engines differ in their constraint solvers (joint limits, friction).

    (****) With a scene (`iiwa_env.obstacles`): the reset's info has `scene` (its primitives as JSON, which
    `scene=` takes back), random goals come from configurations clear of every obstacle, each step's info has
    `min_clearance_m` (the arm's smallest distance to the scene [m], < 0 in penetration, from the URDF's collision
    hulls) and `contact` (None, or the link and obstacle index touching), and success also needs an episode
    without contact; `contact_weight` > 0 adds `reward_contact` (`RewardConfig`); `obs_scene_slots` k appends
    the scene as k rows of `iiwa_env.scenes.PRIMITIVE_FEATURES` (`ObsLayout.scene`; k at least the scene's
    primitives: 1-8 for the families). On either engine (the same hulls; each reports its own contacts), one
    arm (not the vector env).

    (*) model mismatch unknown to the controllers' model: a constant, or a (low, high) range drawn
    at each reset from the env's generator (`iiwa_env.perturbations`).

    ## Version History

    * v0: initial release.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 30}

    def __init__(
        self,
        render_mode: str | None = None,
        render_width: int = 480,
        render_height: int = 360,
        *,
        parts: EnvParts | None = None,
        **keywords: Any,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}")
        for name, size in (("render_width", render_width), ("render_height", render_height)):
            validation.integer(
                name, size, f"a whole number of pixels in [1, {MAX_RENDER_PX}]", lambda px: 1 <= px <= MAX_RENDER_PX
            )
        if parts is not None and keywords:
            raise ValueError(f"give the env its parts or its keywords, not both: {sorted(keywords)}")
        parts = make_parts(**keywords) if parts is None else parts
        self.parts = parts
        self.spec_robot, self.model, self.actuation = parts.spec_robot, parts.model, parts.actuation
        self.task, self.obs_layout, self.perturbations = parts.task, parts.obs_layout, parts.perturbations
        self.limits, self.substeps = parts.limits, parts.substeps
        self.init_qpos_noise, self.terminate_on_violation = parts.init_qpos_noise, parts.terminate_on_violation
        self.render_mode = render_mode
        self.render_width, self.render_height = int(render_width), int(render_height)
        self.metadata = {**self.metadata, "render_fps": PHYSICS_HZ // self.substeps}
        self.action_space = parts.action_space
        self.observation_space = parts.observation_space
        if self.obs_layout.mode == "goal_dict":
            # Only goal-dict envs have compute_reward: SB3 takes its presence to mean a goal env.
            self.compute_reward = self.task.reward_function.compute_reward
        if render_mode is not None and parts.backend != "pybullet":
            raise ValueError(
                f"render_mode={render_mode!r} needs backend='pybullet': the {parts.backend} backend does not render"
            )
        self.sim = make_sim(
            parts.backend,
            parts.plant,
            SimWorld(gui=render_mode == "human", steps_per_call=parts.physics_steps_per_call),
            background=parts.native_background,
            threads=parts.physics_threads,
        )
        self._dt, self._n_joints = self.dt, self.spec_robot.n_joints  # read at every step
        self._dynamics = self.perturbations.sample(self.np_random)
        self._delay = DelayLine(self._n_joints)
        self._obs_noise_std = 0.0
        self._goal_switch_step = 0
        self._use_scene_features(None)  # empty rows until the first reset draws the scene
        self._set_state([0.0] * self._n_joints, [0.0] * self._n_joints, step=0)
        self._step_count: int | None = None  # None until the first reset
        self._deadline_errors = np.zeros(0)
        self._deadline_rotation_errors = np.zeros(0)
        if not parts.scene.empty and parts.plant_spec is not None:
            raise ValueError("scene needs the model's own arm as the plant (plant=None)")
        if parts.scene.empty and parts.task.reward_function.config.contact_weight:
            raise ValueError("contact_weight needs a scene (scene=...): without obstacles there is no contact to price")
        self.obstacles = None if parts.scene.empty else Obstacles(parts.scene, self.model, self.sim)
        self.terminate_on_contact = parts.terminate_on_contact
        self._touched = False

    # ----------------------------------------------------------------------------------- state
    @property
    def dt(self) -> float:
        """Control period [s]: one env step."""
        return self.parts.dt

    @property
    def qpos(self) -> np.ndarray:
        """Joint positions after the last reset or step [rad], float64 (the observation is float32)."""
        return self._q.copy()

    @property
    def qvel(self) -> np.ndarray:
        """Joint velocities after the last reset or step [rad/s], float64."""
        return self._dq.copy()

    @property
    def _dq(self) -> np.ndarray:
        """dq [rad/s] as a view of the stored state, made where it is read (the 1 kHz step does not need it)."""
        return self._state[self._n_joints :]

    @property
    def max_episode_steps(self) -> int:
        """Env steps per episode: the last deadline in control steps."""
        return self.task.horizon_steps

    # ------------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Start an episode: the arm's q_start (+ noise), dq = 0, goals fixed or drawn from the env's generator."""
        super().reset(seed=seed)
        self.sim.check_open()  # a clear error when the env is closed
        q0 = self.spec_robot.start_configuration(self.np_random, self.init_qpos_noise)
        scene = None if self.obstacles is None else self.obstacles.reset(self.np_random, q0)
        self._use_scene_features(scene)
        self.sim.reset_state(q0, np.zeros(self.spec_robot.n_joints))
        admits = None if self.obstacles is None else self.obstacles.admits
        goals = self.task.reset(self.np_random, self.model.fk(q0), admits)
        self._touched = False
        if not self.perturbations.nominal:
            self._use_dynamics(self.perturbations.sample(self.np_random))
        self._set_state(*self.sim.joint_state_lists(), step=0)
        self._deadline_errors = np.zeros(0)
        self._deadline_rotation_errors = np.zeros(0)
        if self.render_mode is not None:
            self.sim.show_goals(self.task.p_goals)
        info = {
            "goals": goals.copy(),
            "deadlines": self.task.deadlines.copy(),
            "time_s": 0.0,
            "dynamics": self._dynamics.to_info(),
        }
        if scene is not None:
            info["scene"] = scene.to_dict()
        return self._observation(), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        """Apply the torque action for one control period: actuation, sim, task, observation (see the
        class docstring)."""
        if self._step_count is None:  # None before the first reset and after close
            closed = not self.sim.is_open
            raise RuntimeError("step() called on a closed IiwaReachEnv" if closed else "call reset() before step()")
        a_clipped, torque_clipped = self.actuation.checked_action(action)
        a_clipped = self._delay.push(a_clipped)
        goal_index = self._goal_index
        tau_policy_nm = self.actuation.policy_torque(a_clipped)
        tau_nm, torque_clipped = self.actuation.hold(
            self.sim, tau_policy_nm, torque_clipped, state=self._state, substeps=self.substeps
        )
        self._set_state(*self.sim.joint_state_lists(), step=self._step_count + 1)
        # Distance between the float32 positions the observation shows, so that compute_reward on
        # observations reproduces the reward exactly (rounding: < 1e-7 m).
        distance_m = goal_distance_scalar(self._p_world_ee_f32.tolist(), self.task.p_goals_f32_list[goal_index])
        rotation_rad = self._rotation_error_rad(goal_index) if self.task.is_pose else None
        deviation = self.limits.deviation(self._state)
        clearance = None if self.obstacles is None else self.obstacles.measure(self._q)
        terms = self.task.reward_function.step_terms(
            distance_m,
            tau_normalised=self.actuation.normalised_torque(a_clipped, tau_nm),
            limits=self.limits,
            deviation=deviation,
            rotation_rad=rotation_rad,
            touching=clearance is not None and clearance[1] is not None,
        )
        self._deadline_errors = self.task.record_deadline(
            self._deadline_errors, step=self._step_count, goal_index=goal_index, distance_m=distance_m
        )
        truncated = self._step_count >= self.task.horizon_steps
        info = step_info(
            distance_m=distance_m,
            goal_index=goal_index,
            p_world_ee=self._p_world_ee,  # fresh arrays every step: no copies needed
            tau_nm=tau_nm,
            torque_clipped=torque_clipped,
            deadline_errors=self._deadline_errors,
            time_s=self._step_count * self._dt,
            limits=self.limits,
            deviation=deviation,
            terms=terms,
        )
        terminated = self.terminate_on_violation and bool(info["joints_over_speed_limit"].any())
        if rotation_rad is not None:
            self._add_rotation_info(info, rotation_rad, goal_index)
        if clearance is not None:
            info["min_clearance_m"], info["contact"] = clearance
            self._touched = self._touched or info["contact"] is not None
            terminated = terminated or (self.terminate_on_contact and info["contact"] is not None)
        if truncated or terminated:
            reached = self.task.is_success(self._deadline_errors, self._deadline_rotation_errors)
            info["is_success"] = not terminated and reached and not self._touched
        return self._observation(), sum(terms.values()), terminated, truncated and not terminated, info

    def _rotation_error_rad(self, goal_index: int) -> float:
        """Geodesic angle [rad] between the observed (float32) end-effector and goal quaternions, so that
        `compute_reward` on observations reproduces the reward's rotation term exactly."""
        return rotations.angle_rad_of_pair(self._quat_world_ee_f32, self.task.quat_goals_f32_list[goal_index])

    def _add_rotation_info(self, info: dict[str, Any], rotation_rad: float, goal_index: int) -> None:
        """Pose goals: the step's angle, the end-effector orientation and the deadline angles [rad]."""
        self._deadline_rotation_errors = self.task.record_deadline(
            self._deadline_rotation_errors, step=self._step_count, goal_index=goal_index, distance_m=rotation_rad
        )
        info["rotation_error"] = rotation_rad
        info["ee_quat"] = self._quat_world_ee
        info["deadline_rotation_errors"] = self._deadline_rotation_errors

    def render(self) -> np.ndarray | None:
        """An RGB frame (height, width, 3) uint8 for "rgb_array"; the GUI draws itself for "human"."""
        if self.render_mode == "rgb_array":
            return self.sim.render_rgb(self.render_width, self.render_height)
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode='rgb_array' to make()")
        return None

    def close(self) -> None:
        """Disconnect the physics server; safe to call more than once."""
        if hasattr(self, "sim"):
            self.sim.close()
        self._step_count = None

    # ------------------------------------------------------------------------------ helpers
    def _use_dynamics(self, dynamics: Dynamics) -> None:
        """Give drawn perturbations to the sim, the observation noise and the action delay line."""
        self._dynamics = dynamics
        self.sim.apply_dynamics(dynamics)
        self._obs_noise_std = dynamics.obs_noise_std
        self._delay.reset(dynamics.action_delay)

    # ------------------------------------------------------------------------------ copies
    def __getstate__(self) -> dict[str, Any]:
        """What a copy or a pickle holds: the keywords the parts were built from and the episode's state.
        Its own physics server is rebuilt from them (`__setstate__`), so a copy never shares the original's."""
        if self.render_mode == "human":
            raise TypeError("an IiwaReachEnv with render_mode='human' (a GUI window) cannot be copied or pickled")
        started = self._step_count is not None
        snapshot = {
            "np_random": self._np_random,
            "np_random_seed": self._np_random_seed,
            "open": self.sim.is_open,
            "started": started,
            "q": self._q.copy(),
            "dq": self._dq.copy(),
            "step": self._step_count if started else 0,
            "goals": self.task.goals.copy(),
            "deadline_errors": self._deadline_errors.copy(),
            "deadline_rotation_errors": self._deadline_rotation_errors.copy(),
            "dynamics": self._dynamics,
            "delayed_actions": self._delay.pending(),
            "obs_flat": self._obs_flat.copy(),
            "scene": None if self.obstacles is None or self.obstacles.scene is None else self.obstacles.scene,
            "touched": self._touched,
        }
        render = {
            "render_mode": self.render_mode,
            "render_width": self.render_width,
            "render_height": self.render_height,
        }
        return {"init_kwargs": {**render, **self.parts.keywords}, "snapshot": snapshot}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Rebuild the env from its keywords and restore the state `__getstate__` saved: the copy continues
        the episode step for step."""
        self.__init__(**state["init_kwargs"])
        snapshot = state["snapshot"]
        if not snapshot["open"]:
            self.close()
            return
        q, dq = snapshot["q"], snapshot["dq"]
        self.task.set_goals(snapshot["goals"])
        if snapshot["scene"] is not None:  # the episode's drawn scene, in the engine and the collision model
            self.obstacles.use(snapshot["scene"])
        self._use_scene_features(snapshot["scene"])
        self._touched = snapshot["touched"]
        self.sim.reset_state(q, dq)
        if not self.perturbations.nominal:
            self._use_dynamics(snapshot["dynamics"])
        self._delay.restore(snapshot["delayed_actions"])
        self._set_state(q.tolist(), dq.tolist(), step=snapshot["step"])
        self._obs_flat = snapshot["obs_flat"]  # with the noise drawn for it, not a new draw
        self._p_world_ee_f32 = self._obs_flat[self.obs_layout.p_world_ee]
        if self.task.is_pose:
            self._quat_world_ee_f32 = self._obs_flat[self.obs_layout.quat_world_ee].tolist()
        self._deadline_errors = snapshot["deadline_errors"]
        self._deadline_errors.setflags(write=False)
        self._deadline_rotation_errors = snapshot["deadline_rotation_errors"]
        self._deadline_rotation_errors.setflags(write=False)
        self._np_random, self._np_random_seed = snapshot["np_random"], snapshot["np_random_seed"]
        self._step_count = snapshot["step"] if snapshot["started"] else None
        if self.render_mode is not None:
            self.sim.show_goals(self.task.p_goals)

    def _set_state(self, q: Sequence[float], dq: Sequence[float], step: int) -> None:
        """Store the state after a reset or step, and the flat observation derived from it.

        Takes the joint state as Python sequences and builds the float32 observation in one array
        call: on 7-vectors, numpy's per-call overhead is most of the cost of a step.
        """
        n = self._n_joints
        self._state = np.array(q + dq)  # (q, dq) in one array call; _q and _dq are views of it
        self._q, self._step_count = self._state[:n], step
        if self.task.is_pose:
            p_world_ee, rotation_world_ee, quat_world_ee = self.model.fk_pose_quat(self._q)
        else:
            p_world_ee = self.model.fk(self._q)
        self._p_world_ee = p_world_ee
        if step == 0 or step >= self._goal_switch_step:  # the active goal changes only at deadlines
            self._goal_index, self._goal_switch_step = self.task.active_goal(step)
        goal_index = self._goal_index
        time_left_s = self.task.time_left_s(step, self._goal_switch_step)
        if self._obs_noise_std:
            noise = self.np_random.normal(0.0, self._obs_noise_std, 2 * n).tolist()
            q = [a + b for a, b in zip(q, noise, strict=False)]
            dq = [a + b for a, b in zip(dq, noise[n:], strict=False)]
        layout = self.obs_layout
        orientation = self._orientation(rotation_world_ee, quat_world_ee, goal_index) if self.task.is_pose else None
        self._obs_flat = layout.pack(
            q,
            dq,
            p_world_ee.tolist(),
            self.task.p_goals_list[goal_index],
            time_left_s,
            goal_index,
            orientation=orientation,
            scene=self._scene_features,
        )
        self._p_world_ee_f32 = self._obs_flat[layout.p_world_ee]
        if orientation is not None:
            self._quat_world_ee_f32 = self._obs_flat[layout.quat_world_ee].tolist()

    def _use_scene_features(self, scene: Scene | None) -> None:
        """The observation's scene rows for this episode (`ObsLayout.scene`), None without scene slots."""
        slots = self.obs_layout.scene_slots
        self._scene_features = scene_features(scene, slots) if slots else None

    def _orientation(
        self, rotation_world_ee: np.ndarray, quat_world_ee: np.ndarray, goal_index: int
    ) -> tuple[list, list, list]:
        """The observation's orientation parts (pose goals): end-effector and goal quaternions (qw >= 0)
        and the rotation vector from the end-effector frame to the goal's, world axes [rad]."""
        self._quat_world_ee = rotations.canonical(quat_world_ee)
        r_world_goal = rotations.rotation_vector_world(rotation_world_ee, self.task.rows.rotation_goals[0, goal_index])
        return self._quat_world_ee.tolist(), self.task.quat_goals_list[goal_index], r_world_goal.tolist()

    def _observation(self) -> Any:
        """The observation of the stored state: `_set_state` builds a new array at every reset and
        step, so the flat one is returned as it is (the env never writes to it)."""
        return self.obs_layout.observation(self._obs_flat)
