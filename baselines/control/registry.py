"""The controllers by name: the report's three laws and the controllers for scenes, and `make_controller`."""

from __future__ import annotations

from typing import Any

from baselines.control.controllers import Controller, Impedance, JointPDOnIK, ResolvedRate
from baselines.control.planned import PlannedJointPD
from iiwa_env import validation
from iiwa_env.robots import RobotSpec

CONTROLLERS: dict[str, type[Controller]] = {cls.name: cls for cls in (JointPDOnIK, ResolvedRate, Impedance)}
"""The report's three laws by name."""

SCENE_CONTROLLERS: dict[str, type[Controller]] = {PlannedJointPD.name: PlannedJointPD}
"""The controllers for scenes, by name (`baselines.control.planned`; OMPL, extra `plan`, at its first plan)."""


def make_controller(
    name: str,
    robot: RobotSpec | str = "iiwa14",
    control_freq: float = 1000,
    robust: bool = False,
    loop_delay_s: float = 0.0,
    gravity_by_robot: bool = False,
    goal_type: str = "position",
    scene: Any = None,
    **gains: Any,
) -> Controller:
    """An env-free controller by name ("joint_pd_ik", "resolved_rate", "impedance") for `robot` (a name
    of `iiwa_env.robots.ROBOTS` or a `RobotSpec`), called at `control_freq` [Hz].

    Args:
        robust: add the compensation of unmodelled torques and the filter of q.
        loop_delay_s: expected loop delay [s] the gains are designed for.
        gravity_by_robot: leave g(q) out of the torques (KUKA FRI torque mode adds its own).
        goal_type: "position" (goals (n_goals, 3)) or "pose" (goals (n_goals, 7)).
        scene: obstacles every law keeps clear of (`iiwa_env.scenes` primitives, a `Scene` or its dict;
            `baselines.control.avoidance`); None: free space.
        gains: fields of the law's gains class overriding the ones chosen for the timing (e.g. `kp=[...]`,
            `stiffness=[...]`); the result must still be stable there.
    """
    control_freq = validation.real("control_freq", control_freq, "a rate > 0 Hz", lambda f: f > 0)
    return build_controller(
        name,
        robot=robot,
        control_dt_s=1.0 / control_freq,
        robust=robust,
        loop_delay_s=loop_delay_s,
        gravity_by_robot=gravity_by_robot,
        goal_type=goal_type,
        scene=scene,
        **gains,
    )


def build_controller(name: str, *, robot: RobotSpec | str, control_dt_s: float, **options: Any) -> Controller:
    """`make_controller` with the control period [s] itself (an env's `dt`, kept to its bits); `options`
    are the controller's keywords (`robust`, `loop_delay_s`, `gravity_by_robot`, `goal_type`, `scene`) and gains
    fields."""
    if name not in CONTROLLERS and name not in SCENE_CONTROLLERS:
        known = ", ".join([*CONTROLLERS, *SCENE_CONTROLLERS])
        raise ValueError(f"unknown policy {name!r}; known policies: {known}")
    keywords = ("robust", "loop_delay_s", "gravity_by_robot", "goal_type", "scene")
    if name in SCENE_CONTROLLERS:
        keywords += ("planner", "margin_m", "time_limit_s")
        controller_cls: type[Controller] = SCENE_CONTROLLERS[name]
    else:
        controller_cls = CONTROLLERS[name]
    controller = controller_cls(
        robot, control_dt_s=control_dt_s, **{k: options.pop(k) for k in keywords if k in options}
    )
    if options:
        controller.with_gains(**options)
    return controller
