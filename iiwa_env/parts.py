"""EnvParts: the parts an env is composed of, built once from the `gym.make` keywords by `make_parts`.

spec -> model -> (task, layout, actuation, perturbations, limits); the env (`IiwaReachEnv`) and the
vector env (`IiwaReachVectorEnv`) both take these parts and add only their simulators: nothing is
built twice, and no part reads another's private fields.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from gymnasium import spaces

from iiwa_env import validation
from iiwa_env.actuation import Actuation, BackgroundTorques
from iiwa_env.engines import BACKENDS
from iiwa_env.limits import StateLimits
from iiwa_env.observation import OBS_MODES, ObsLayout
from iiwa_env.perturbations import Perturbations
from iiwa_env.reward import RewardConfig
from iiwa_env.robots import GOAL_TYPES, IIWA14, RobotModel, RobotSpec, resolve_robot, workspace_configurations
from iiwa_env.scenes import SceneSpec
from iiwa_env.task import ReachTask
from iiwa_env.world import MAX_JOINT_SPEED_RADPS, PHYSICS_HZ

REPORT_DEADLINES_S = (5.0, 10.0)


@dataclass(frozen=True)
class EnvParts:
    """One env's parts (see the module docstring); `keywords` are the arguments they were built from,
    so a copy or a pickle rebuilds them (`make_parts(**keywords)`)."""

    spec_robot: RobotSpec
    model: RobotModel
    actuation: Actuation
    task: ReachTask
    obs_layout: ObsLayout
    perturbations: Perturbations
    limits: StateLimits
    substeps: int
    init_qpos_noise: float
    terminate_on_violation: bool
    keywords: MappingProxyType
    backend: str = "pybullet"
    physics_threads: int = 0
    plant_spec: RobotSpec | None = None
    """The arm the simulator loads when it is not `spec_robot` (a plant the model and the laws were not made on)."""
    scene: SceneSpec = field(default_factory=lambda: SceneSpec(None))
    """The obstacles: none, a family drawn at each reset, or a fixed scene (`iiwa_env.scenes`)."""
    terminate_on_contact: bool = False

    @property
    def plant(self) -> RobotSpec:
        """The arm the simulator loads: `plant_spec`, or the model's own `spec_robot`."""
        return self.spec_robot if self.plant_spec is None else self.plant_spec

    @property
    def dt(self) -> float:
        """Control period [s]: one env step of `substeps` physics steps."""
        return self.substeps / PHYSICS_HZ

    @property
    def action_space(self) -> spaces.Box:
        """Box(-1, 1, (n,), float32): torques as fractions of `actuation.tau_per_action_nm`."""
        return spaces.Box(-1.0, 1.0, shape=(self.spec_robot.n_joints,), dtype=np.float32)

    @property
    def observation_space(self) -> spaces.Space:
        """The layout's space (widened for the joints when observations carry noise)."""
        return self.obs_layout.space(MAX_JOINT_SPEED_RADPS, self.perturbations.noisy_observations)

    @property
    def native_background(self) -> BackgroundTorques | None:
        """The background torques the engine applies itself: MuJoCo's actuators do (`mujoco_model`); on
        PyBullet (None) the env adds them at each physics step. Also None where the simulated links are not the
        model's (another plant, scaled link masses) and g(q) is compensated: MuJoCo's gravity compensation
        would compensate the plant's own links, which the model does not know."""
        if self.backend != "mujoco":
            return None
        mismatched = self.plant_spec is not None or self.perturbations.scales_links
        if mismatched and self.actuation.gravity_compensation:
            return None
        return self.actuation.background()

    @property
    def physics_steps_per_call(self) -> int:
        """Physics steps per simulator call: the whole control period when the action is held as it is or
        the engine applies the background torques; one at a time when the env adds them (g(q), -D dq
        change at every physics step)."""
        env_adds_background = self.actuation.has_background_torques and self.native_background is None
        return 1 if env_adds_background else self.substeps


def make_parts(
    goals: Any = None,
    goal_type: str = "position",
    deadlines: Any = REPORT_DEADLINES_S,
    goal_sampling: str = "fixed",
    control_freq: int = 1000,
    gravity_compensation: bool = False,
    background_damping: Any = 0.0,
    action_scale: Any = 1.0,
    obs_mode: str = "flat",
    obs_error_scale_m: float | None = None,
    success_tolerance: float = 0.01,
    rotation_tolerance: float = 0.05,
    init_qpos_noise: float = 0.0,
    terminate_on_violation: bool = False,
    payload_mass: Any = 0.0,
    joint_damping: Any = 0.0,
    joint_friction: Any = 0.0,
    obs_noise_std: Any = 0.0,
    action_delay: Any = 0,
    robot: RobotSpec | str = IIWA14,
    reward: RewardConfig | None = None,
    backend: str = "pybullet",
    rotor_inertia: bool = False,
    physics_threads: int = 0,
    plant: RobotSpec | str | None = None,
    link_mass_scale: Any = 1.0,
    scene: Any = None,
    terminate_on_contact: bool = False,
    obs_scene_slots: int = 0,
    **reward_settings: Any,
) -> EnvParts:
    """The parts of an env from its keywords (`IiwaReachEnv`'s table; each checked with a `ValueError`
    that names it)."""
    keywords = {name: value for name, value in locals().items() if name not in ("reward_settings",)}
    keywords.update(reward_settings)
    robot = _with_rotor_inertia(resolve_robot(robot), rotor_inertia, validation.choice("backend", backend, BACKENDS))
    control_freq = validation.integer(
        "control_freq", control_freq, f"a positive integer divisor of {PHYSICS_HZ} Hz", _divides_physics_rate
    )
    validation.choice("obs_mode", obs_mode, OBS_MODES)
    noise_rad = validation.real(
        "init_qpos_noise", init_qpos_noise, "a half-width in [0, 2 pi] rad", lambda x: 0 <= x <= 2 * math.pi
    )
    model = RobotModel(robot)
    plant_spec = _checked_plant(plant, robot, model, rotor_inertia, backend)
    substeps = PHYSICS_HZ // control_freq
    task = ReachTask(
        model,
        goals=_default_goals(robot, validation.choice("goal_type", goal_type, GOAL_TYPES)) if goals is None else goals,
        deadlines=deadlines,
        goal_sampling=goal_sampling,
        success_tolerance=success_tolerance,
        reward=_reward_config(reward, reward_settings),
        control_dt_s=substeps / PHYSICS_HZ,
        goal_type=goal_type,
        rotation_tolerance=rotation_tolerance,
    )
    scene_spec = SceneSpec(scene)
    layout = ObsLayout(
        robot.n_joints,
        task.n_goals,
        float(task.deadlines[-1]),
        obs_mode,
        obs_error_scale_m,
        goal_type=goal_type,
        scene_slots=_scene_slots(obs_scene_slots, scene_spec),
    )
    return EnvParts(
        spec_robot=robot,
        model=model,
        actuation=Actuation(model, action_scale, gravity_compensation, background_damping),
        task=task,
        obs_layout=layout,
        perturbations=Perturbations(
            model, payload_mass, joint_damping, joint_friction, obs_noise_std, action_delay, link_mass_scale
        ),
        limits=StateLimits.of(robot),
        substeps=substeps,
        init_qpos_noise=abs(noise_rad),  # abs: -0.0 is accepted as 0
        terminate_on_violation=validation.flag("terminate_on_violation", terminate_on_violation),
        keywords=MappingProxyType(keywords),
        backend=backend,
        physics_threads=_physics_threads(physics_threads, backend),
        plant_spec=plant_spec,
        scene=scene_spec,
        terminate_on_contact=validation.flag("terminate_on_contact", terminate_on_contact),
    )


def _scene_slots(obs_scene_slots: Any, scene: SceneSpec) -> int:
    """obs_scene_slots checked: 0, or with a scene at least as many as its primitives (ValueError naming it)."""
    slots = validation.integer("obs_scene_slots", obs_scene_slots, "a whole number >= 0", lambda k: k >= 0)
    if slots and scene.empty:
        raise ValueError("obs_scene_slots needs a scene (scene=...): without obstacles there is nothing to observe")
    most = scene.most_primitives() if slots else 0
    if slots < most:
        raise ValueError(f"obs_scene_slots must be at least the scene's {most} primitives, got {slots}")
    return slots


PLANT_KINEMATICS_TOL_M = 1e-6
"""A plant must put the end effector where the model does, within this [m], at every workspace posture: it may
differ from the model in its dynamics only (the observation's positions come from the model)."""


def _checked_plant(
    plant: RobotSpec | str | None, robot: RobotSpec, model: RobotModel, rotor_inertia: bool, backend: str
) -> RobotSpec | None:
    """The plant's spec (None: the model's own arm), with the model's rotor inertia setting; ValueError naming
    `plant` for an unknown arm or one whose joints, limits or kinematics are not the model's."""
    if plant is None:
        return None
    try:
        spec = _with_rotor_inertia(resolve_robot(plant), rotor_inertia, backend)
    except ValueError as error:
        raise ValueError(f"plant: {error}") from None
    if spec.urdf_path == robot.urdf_path:
        return None
    if spec.n_joints != robot.n_joints or not np.array_equal(spec.position_limits, robot.position_limits):
        raise ValueError(f"plant {spec.name!r} must have the joints and position limits of robot {robot.name!r}")
    plant_model = RobotModel(spec)
    worst_m = max(float(np.linalg.norm(plant_model.fk(q) - model.fk(q))) for q in workspace_configurations(model))
    if worst_m > PLANT_KINEMATICS_TOL_M:
        raise ValueError(
            f"plant {spec.name!r} puts the end effector {worst_m:.3g} m from where robot {robot.name!r} does: "
            "a plant may differ from the model in its dynamics only"
        )
    return spec


def _physics_threads(threads: Any, backend: str) -> int:
    """MuJoCo's rollout threads: an integer >= 0 (0: the calling thread), and 0 on PyBullet."""
    count = validation.integer("physics_threads", threads, "an integer >= 0", lambda x: x >= 0)
    if count and backend != "mujoco":
        raise ValueError("physics_threads needs backend='mujoco': PyBullet steps its world on one thread")
    return count


def _with_rotor_inertia(robot: RobotSpec, rotor_inertia: bool, backend: str) -> RobotSpec:
    """The arm with its reflected rotor inertia in every model where `rotor_inertia` (MuJoCo only: a
    ValueError naming `rotor_inertia` on PyBullet, which has no joint armature, or on an arm without the data)."""
    if not validation.flag("rotor_inertia", rotor_inertia):
        return robot
    if backend != "mujoco":
        raise ValueError("rotor_inertia needs backend='mujoco': PyBullet has no joint armature")
    if robot.rotor_inertia_kgm2 is None:
        raise ValueError(f"rotor_inertia: {robot.name} has no rotor inertia data (RobotSpec.rotor_inertia_kgm2)")
    return dataclasses.replace(robot, with_rotor_inertia=True)


def _default_goals(robot: RobotSpec, goal_type: str) -> np.ndarray:
    """The arm's fixed goals of this type: `default_goals_m`, or `default_pose_goals` (ValueError naming
    `goals` when the arm has none)."""
    if goal_type == "position":
        return robot.default_goals_m
    if robot.default_pose_goals is None:
        raise ValueError(
            f"goals: {robot.name} has no default pose goals (RobotSpec.default_goal_quats); "
            "pass goals as (n_goals, 7) poses (x, y, z, qx, qy, qz, qw)"
        )
    return robot.default_pose_goals


def _divides_physics_rate(freq: int) -> bool:
    return freq > 0 and PHYSICS_HZ % freq == 0


def _reward_config(reward: RewardConfig | None, settings: dict[str, Any]) -> RewardConfig:
    """The reward settings from a `RewardConfig` or from its fields as keyword arguments (not both)."""
    unknown = sorted(set(settings) - set(RewardConfig.field_names()))
    if unknown:
        raise TypeError(f"IiwaReachEnv got unexpected keyword arguments {unknown}")
    if reward is None:
        return RewardConfig(**settings)
    if not isinstance(reward, RewardConfig):
        raise ValueError(f"reward must be a RewardConfig or None, got {reward!r}")
    if settings:
        raise ValueError(f"give the reward settings as reward=RewardConfig(...) or as keywords, not both: {settings}")
    return reward
