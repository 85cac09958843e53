"""IiwaReachVectorEnv: N arms of the reaching task in one PyBullet world, stepped as one batch.

`gym.make_vec("IiwaReach-v0", num_envs=N, vectorization_mode="vector_entry_point")` returns it.
Each arm is one `IiwaReachEnv` episode: its own goals, deadlines, perturbations, seed stream and
episode clock. The world advances every arm with one `stepSimulation` per physics step; the
observations, rewards and infos are built as (N, ...) arrays by the same layout, actuation and
task objects the single env uses, row by row to the same bits (tests/test_vector_env.py).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from iiwa_env import rotations
from iiwa_env.engines import make_sim
from iiwa_env.parts import EnvParts, make_parts
from iiwa_env.perturbations import DelayLine, Dynamics
from iiwa_env.reward import goal_distance
from iiwa_env.step_info import step_info
from iiwa_env.task import ReachTask
from iiwa_env.world import SimWorld

AUTORESET_MODES = tuple(AutoresetMode)


class IiwaReachVectorEnv(VectorEnv):
    """`num_envs` arms of `IiwaReachEnv` in one physics world (a `gymnasium.vector.VectorEnv`).

    Args:
        num_envs: arms (>= 1).
        autoreset_mode: `AutoresetMode` (or its value): NEXT_STEP (Gymnasium's default: the step
            after an arm's episode ends resets it, ignoring its action, with reward 0), SAME_STEP
            (the ending step resets it and returns the last observation and info in
            `info["final_obs"]`, `info["final_info"]`) or DISABLED (reset ended arms with
            `reset(options={"reset_mask": mask})`).
        **env_kwargs: every keyword of `IiwaReachEnv` except `render_mode` (which must be None:
            render a single env); perturbation ranges are drawn per arm.

    `reset(seed=s)` seeds arm i with s + i, as `SyncVectorEnv` does (or give a list of N seeds);
    `reset(options={"reset_mask": mask})` resets only the arms where mask is True.

    Infos hold one (N, ...) array per key of the single env's info with a boolean `_key` mask of
    the arms it is valid for, as Gymnasium's vector envs do; `deadline_errors` (and for pose goals
    `deadline_rotation_errors`) is (N, n_goals), NaN at deadlines not yet passed, and `is_success` is
    valid where an arm's episode ended.
    """

    metadata: ClassVar[dict[str, Any]] = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        *,
        parts: EnvParts | None = None,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a whole number of arms >= 1, got {num_envs!r}")
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"autoreset_mode must be one of {[mode.value for mode in AUTORESET_MODES]}, got {autoreset_mode!r}"
            ) from None
        if env_kwargs.get("render_mode") is not None:
            raise ValueError(
                f"render_mode must be None for the vector env, got {env_kwargs['render_mode']!r}; render a single env"
            )
        env_kwargs.pop("render_mode", None)
        if parts is not None and env_kwargs:
            raise ValueError(f"give the vector env its parts or its keywords, not both: {sorted(env_kwargs)}")
        self.parts = parts = make_parts(**env_kwargs) if parts is None else parts
        if not parts.scene.empty:
            raise ValueError("scene must be None for the vector env: scenes run on a single env")
        if parts.task.reward_function.config.contact_weight:
            raise ValueError("contact_weight needs a scene, and scenes run on a single env")
        self.num_envs = n_arms = int(num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        self.spec_robot, self.model, self.actuation = parts.spec_robot, parts.model, parts.actuation
        self.obs_layout, self.perturbations, self.substeps = parts.obs_layout, parts.perturbations, parts.substeps
        self.limits = parts.limits
        self.terminate_on_violation, self.init_qpos_noise = parts.terminate_on_violation, parts.init_qpos_noise
        self.task: ReachTask = parts.task.for_arms(n_arms)
        self.single_action_space, self.single_observation_space = parts.action_space, parts.observation_space
        self.action_space = batch_space(self.single_action_space, n_arms)
        self.observation_space = batch_space(self.single_observation_space, n_arms)
        if self.obs_layout.mode == "goal_dict":
            self.compute_reward = parts.task.reward_function.compute_reward
        self.sim = make_sim(
            parts.backend,
            parts.plant,
            SimWorld(steps_per_call=parts.physics_steps_per_call, n_arms=n_arms),
            background=parts.native_background,
            threads=parts.physics_threads,
        )
        self._dt = parts.dt
        self._arange = np.arange(n_arms)
        self._init_arms(n_arms)

    def _init_arms(self, n_arms: int) -> None:
        """Per-arm state: generators, clocks, goals, deadline errors, dynamics, delay lines, observations."""
        n, task = self.spec_robot.n_joints, self.task
        self._rngs: list[np.random.Generator | None] = [None] * n_arms
        self._steps = np.zeros(n_arms, dtype=np.int64)
        if task.is_pose:
            self._deadline_rotation_errors = np.full((n_arms, task.n_goals), np.nan)
        self._deadline_errors = np.full((n_arms, task.n_goals), np.nan)
        # Nominal dynamics are constants: drawn once (without using any generator), shared by every arm.
        nominal = self.perturbations.sample(np.random.default_rng(0)) if self.perturbations.nominal else None
        self._dynamics: list[Dynamics | None] = [nominal] * n_arms
        self._p_world_ee = np.zeros((n_arms, 3))
        self._quat_world_ee = np.zeros((n_arms, 4))
        self._update_active_goals()
        self._delays = [DelayLine(n) for _ in range(n_arms)]
        self._obs_noise_std = np.zeros(n_arms)
        self._has_delays = not self.perturbations.nominal  # action_delay may be > 0 for some arm
        self._has_noise = self.perturbations.noisy_observations
        self._state = np.zeros((n_arms, 2 * n))
        self._obs_flat = np.zeros((n_arms, self.obs_layout.size), dtype=np.float32)
        self._ended = np.zeros(n_arms, dtype=bool)
        self._started = False

    # ------------------------------------------------------------------------------ properties
    @property
    def dt(self) -> float:
        """Control period [s]: one step of every arm."""
        return self._dt

    @property
    def qpos(self) -> np.ndarray:
        """Every arm's joint positions after the last reset or step, (N, n) [rad], float64 (a copy)."""
        return self._state[:, : self.spec_robot.n_joints].copy()

    @property
    def qvel(self) -> np.ndarray:
        """Every arm's joint velocities after the last reset or step, (N, n) [rad/s], float64 (a copy)."""
        return self._state[:, self.spec_robot.n_joints :].copy()

    @property
    def goals(self) -> np.ndarray:
        """Every arm's goals of its current episode, (N, n_goals, 3) [m] or (N, n_goals, 7) poses (a copy)."""
        return self.task.rows.goals.copy()

    # ------------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Start a new episode on every arm (or on `options["reset_mask"]`'s arms)."""
        self.sim.check_open()  # a clear error when the env is closed
        mask = self._reset_mask(options)
        seeds = self._arm_seeds(seed)
        arms = np.flatnonzero(mask).tolist()
        if not self._started and not mask.all():
            raise ValueError("options['reset_mask'] must select every arm at the first reset")
        for arm in arms:
            self._reset_arm(arm, seeds[arm])
        self._started = True
        self._state[mask] = self.sim.joint_states_rows()[mask]
        self._refresh_observation(mask)
        self._ended[mask] = False
        return self._observation(), self._reset_info(mask)

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Apply each arm's torque action for one control period: actuation, sim, task, observation (see
        the class docstring); arms whose episode ended at the last step are reset (`autoreset_mode`)."""
        if not self._started:
            closed = not self.sim.is_open
            raise RuntimeError(
                "step() called on a closed IiwaReachVectorEnv" if closed else "call reset() before step()"
            )
        a_clipped, torque_clipped = self.actuation.checked_action(actions, n_arms=self.num_envs)
        resetting = self._ended
        any_resetting = bool(resetting.any())
        if any_resetting and self.autoreset_mode == AutoresetMode.DISABLED:
            ended = np.flatnonzero(resetting).tolist()
            raise RuntimeError(
                f"arms {ended} have ended their episodes and autoreset_mode is DISABLED: "
                "reset them with reset(options={'reset_mask': mask}) before step()"
            )
        stepping = ~resetting
        if any_resetting:
            a_clipped[resetting] = 0.0  # an arm about to be reset ignores its action
            torque_clipped[resetting] = False
        if self._has_delays:
            for arm in np.flatnonzero(stepping).tolist():
                a_clipped[arm] = self._delays[arm].push(a_clipped[arm])
        goal_index, active_goal_f32 = self._goal_index, self._active_goal_f32  # the goals of this step
        active_quat_f32 = self._active_quat_f32 if self.task.is_pose else None
        tau_policy_nm = self.actuation.policy_torque(a_clipped)
        tau_nm, torque_clipped = self.actuation.hold(
            self.sim, tau_policy_nm, torque_clipped, state=self._state, substeps=self.substeps
        )
        self._steps += stepping if any_resetting else 1
        self._state = self.sim.joint_states_rows()
        self._refresh_observation(stepping if any_resetting else None)
        p_ee_f32 = self._obs_flat[:, self.obs_layout.p_world_ee].astype(np.float64)
        distance_m = goal_distance(p_ee_f32, active_goal_f32)
        rotation_rad = None
        if active_quat_f32 is not None:  # the angle between the observed (float32) quaternions, as the env's
            quat_ee_f32 = self._obs_flat[:, self.obs_layout.quat_world_ee].astype(np.float64)
            rotation_rad = rotations.angle_rad(quat_ee_f32, active_quat_f32)
        deviation = self.limits.deviation(self._state)
        terms = self.task.reward_function.step_terms(
            distance_m,
            tau_normalised=self.actuation.normalised_torque(a_clipped, tau_nm),
            limits=self.limits,
            deviation=deviation,
            rotation_rad=rotation_rad,
        )
        self.task.record_deadline_rows(
            self._deadline_errors, steps=self._steps, goal_index=goal_index, distance_m=distance_m, rows=stepping
        )
        info = step_info(
            distance_m=distance_m,
            goal_index=goal_index,
            p_world_ee=self._p_world_ee,
            tau_nm=tau_nm,
            torque_clipped=torque_clipped,
            deadline_errors=self._deadline_errors.copy(),
            time_s=self._steps * self._dt,
            limits=self.limits,
            deviation=deviation,
            terms=terms,
        )
        if rotation_rad is not None:
            self._add_rotation_info(info, rotation_rad, goal_index=goal_index, stepping=stepping)
        over_speed = info["joints_over_speed_limit"]
        return self._end_step(info, sum(terms.values()), stepping=stepping, resetting=resetting, over_speed=over_speed)

    def _add_rotation_info(
        self, info: dict[str, Any], rotation_rad: np.ndarray, *, goal_index: np.ndarray, stepping: np.ndarray
    ) -> None:
        """Pose goals: each arm's angle after the step, its end-effector orientation and deadline angles [rad]."""
        self.task.record_deadline_rows(
            self._deadline_rotation_errors,
            steps=self._steps,
            goal_index=goal_index,
            distance_m=rotation_rad,
            rows=stepping,
        )
        info["rotation_error"] = rotation_rad
        info["ee_quat"] = self._quat_world_ee
        info["deadline_rotation_errors"] = self._deadline_rotation_errors.copy()

    def _end_step(
        self,
        info: dict[str, Any],
        reward: np.ndarray,
        stepping: np.ndarray,
        resetting: np.ndarray,
        over_speed: np.ndarray,
    ) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Episode ends, success, the info masks and the autoreset of the step that `info` describes."""
        terminated = np.zeros(self.num_envs, dtype=bool)
        if self.terminate_on_violation:
            terminated = over_speed.any(axis=1) & stepping
        truncated = (self._steps >= self.task.horizon_steps) & stepping & ~terminated
        ended = terminated | truncated
        valid = stepping.copy()
        valid.setflags(write=False)  # one read-only mask shared by every step key
        for key in list(info):
            info["_" + key] = valid
        if ended.any():
            reached = self.task.is_success_rows(
                self._deadline_errors, self._deadline_rotation_errors if self.task.is_pose else None
            )
            info["is_success"], info["_is_success"] = reached & ~terminated & ended, ended.copy()
        if self.autoreset_mode == AutoresetMode.SAME_STEP and ended.any():
            # As SyncVectorEnv: the ending step's info moves to final_info; the arms reset now
            # report their reset info, and the step keys stay valid for the other arms only.
            final_info = info
            continuing = valid & ~ended
            continuing.setflags(write=False)
            info = {key: continuing if key.startswith("_") else value for key, value in info.items()}
            del info["is_success"], info["_is_success"]
            info["final_obs"], info["_final_obs"] = self._observation(), ended.copy()
            info["final_info"], info["_final_info"] = final_info, ended.copy()
            resetting = ended
            ended = np.zeros_like(ended)
        if resetting.any():
            info = self._autoreset(info, reward, resetting)
        self._ended = ended
        return self._observation(), reward, terminated, truncated, info

    def _autoreset(self, info: dict[str, Any], reward: np.ndarray, resetting: np.ndarray) -> dict[str, Any]:
        """Reset the arms in `resetting` and merge their reset info into the step's `info`."""
        for arm in np.flatnonzero(resetting).tolist():
            self._reset_arm(arm, None)
        self._state[resetting] = self.sim.joint_states_rows()[resetting]
        self._refresh_observation(resetting)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            reward[resetting] = 0.0
        time_s = info["time_s"].copy()  # the stepped arms' clocks, and 0 for the arms just reset
        time_s[resetting] = 0.0
        info = {**info, **self._reset_info(resetting), "time_s": time_s}
        info["_time_s"] = np.ones(self.num_envs, dtype=bool)
        return info

    def render(self) -> None:
        """The vector env does not render (render_mode must be None); render a single env."""
        return None

    def close_extras(self, **kwargs: Any) -> None:
        """Disconnect the physics server; safe to call more than once."""
        if hasattr(self, "sim"):
            self.sim.close()
        self._started = False

    # ------------------------------------------------------------------------------ helpers
    def _reset_mask(self, options: dict | None) -> np.ndarray:
        """The arms to reset: all, or `options["reset_mask"]` (a bool array of shape (N,))."""
        if options is None or "reset_mask" not in options:
            return np.ones(self.num_envs, dtype=bool)
        mask = np.asarray(options["reset_mask"])
        if mask.dtype != bool or mask.shape != (self.num_envs,):
            raise ValueError(
                f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), "
                f"got {mask.dtype} of shape {mask.shape}"
            )
        return mask.copy()

    def _arm_seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        """One seed per arm: None, seed + i for an integer seed (as SyncVectorEnv), or the list given."""
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            if seed < 0:
                raise ValueError(f"seed must be a whole number >= 0 or a list of {self.num_envs}, got {seed}")
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs or not all(
            s is None or (isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s >= 0) for s in seeds
        ):
            raise ValueError(
                f"seed must be a whole number >= 0 or a list of {self.num_envs} of them (or None), got {seed!r}"
            )
        return seeds

    def _reset_arm(self, arm: int, seed: int | None) -> None:
        """`IiwaReachEnv.reset` for one arm: start noise, goals, perturbations, in the single env's
        order of draws from the arm's generator."""
        if seed is not None or self._rngs[arm] is None:
            self._rngs[arm], _ = seeding.np_random(seed)
        rng = self._rngs[arm]
        q0 = self.spec_robot.start_configuration(rng, self.init_qpos_noise)
        self.sim.reset_state(q0, np.zeros(self.spec_robot.n_joints), arm=arm)
        self.task.reset(rng, self.model.fk(q0), arm=arm)
        if self.task.is_pose:
            self._deadline_rotation_errors[arm] = np.nan
        if not self.perturbations.nominal:
            dynamics = self._dynamics[arm] = self.perturbations.sample(rng)
            self.sim.apply_dynamics(dynamics, arm=arm)
            self._obs_noise_std[arm] = dynamics.obs_noise_std
            self._delays[arm].reset(dynamics.action_delay)
        self._steps[arm] = 0
        self._deadline_errors[arm] = np.nan

    def _refresh_observation(self, rows: np.ndarray | None) -> None:
        """Rebuild the flat observations from the stored joint states (only `rows`' arms when given:
        the others keep theirs, sensor noise included)."""
        n = self.spec_robot.n_joints
        state = self._state
        steps = self._steps
        if rows is not None or (steps >= self._switch_steps).any():  # a reset, or an arm passed a deadline
            self._update_active_goals()
        time_left_s = self.task.time_left_s(steps, self._switch_steps)
        orientation = None
        if self.task.is_pose:
            p_world_ee, rotation_world_ee, quat_world_ee = self.model.fk_pose_quat_rows(state[:, :n])
            quat_world_ee = rotations.canonical(quat_world_ee)
            r_world_goal = rotations.rotation_vector_world_rows(rotation_world_ee, self._active_rotation)
            orientation = (quat_world_ee, self._active_quat, r_world_goal)
        else:
            p_world_ee = self.model.fk_rows(state[:, :n])
        sensed_state = state
        noisy = self._obs_noise_std > 0.0 if self._has_noise else None
        if noisy is not None and rows is not None:
            noisy &= rows
        if noisy is not None and noisy.any():
            sensed_state = state.copy()
            for arm in np.flatnonzero(noisy).tolist():
                sensed_state[arm] += self._rngs[arm].normal(0.0, self._obs_noise_std[arm], 2 * n)
        obs = self.obs_layout.pack_rows(
            sensed_state[:, :n],
            sensed_state[:, n:],
            p_world_ee,
            self._active_goal,
            time_left_s,
            self._goal_index_f64,
            orientation,
        )
        if rows is None:
            self._obs_flat, self._p_world_ee = obs, p_world_ee
        else:
            self._obs_flat = np.where(rows[:, None], obs, self._obs_flat)
            self._p_world_ee = np.where(rows[:, None], p_world_ee, self._p_world_ee)
        if orientation is not None:
            self._quat_world_ee = (
                orientation[0] if rows is None else np.where(rows[:, None], orientation[0], self._quat_world_ee)
            )

    def _update_active_goals(self) -> None:
        """Each arm's active goal index at its step count (`ReachTask.goal_index`), the step of its
        deadline, and that goal in float64 and float32: they change only at deadlines and resets."""
        goal_index, self._switch_steps = self.task.active_goal_rows(self._steps)
        self._goal_index, self._goal_index_f64 = goal_index, goal_index.astype(np.float64)
        rows = self.task.rows
        self._active_goal = rows.p_goals[self._arange, goal_index]
        self._active_goal_f32 = rows.p_goals_f32[self._arange, goal_index].astype(np.float64)
        if self.task.is_pose:
            self._active_quat = rows.quat_goals[self._arange, goal_index]
            self._active_quat_f32 = rows.quat_goals_f32[self._arange, goal_index]
            self._active_rotation = rows.rotation_goals[self._arange, goal_index]

    def _observation(self) -> Any:
        """The batch of observations in the layout's mode (new arrays)."""
        return self.obs_layout.observation(self._obs_flat.copy())

    def _reset_info(self, mask: np.ndarray) -> dict[str, Any]:
        """The single env's reset info as (N, ...) arrays with `_key` masks of the arms in `mask`."""
        n_arms, n = self.num_envs, self.spec_robot.n_joints
        info: dict[str, Any] = {
            "goals": self.task.rows.goals.copy(),
            "deadlines": np.tile(self.task.deadlines, (n_arms, 1)),
            "time_s": np.zeros(n_arms),
        }
        dynamics: list[Dynamics] = self._dynamics  # type: ignore[assignment]  # every arm has been reset
        info["dynamics"] = {
            "payload_mass": np.array([d.payload_mass for d in dynamics]),
            "joint_damping": np.array([d.joint_damping for d in dynamics]).reshape(n_arms, n),
            "joint_friction": np.array([d.joint_friction for d in dynamics]).reshape(n_arms, n),
            "obs_noise_std": np.array([d.obs_noise_std for d in dynamics]),
            "action_delay": np.array([d.action_delay for d in dynamics], dtype=np.int64),
            "link_mass_scale": np.array([d.to_info()["link_mass_scale"] for d in dynamics]).reshape(n_arms, n),
        }
        info["dynamics"].update({"_" + key: mask.copy() for key in list(info["dynamics"])})
        for key in ("goals", "deadlines", "time_s", "dynamics"):
            info["_" + key] = mask.copy()
        return info
