"""An env's scene over its episodes: the draw at each reset, the engine's copy, the collision measure.

With a family, each reset draws a variation from the env's generator until the start posture clears every
obstacle by START_CLEARANCE_M (a fixed scene the start touches is refused); the goals are drawn from
configurations that clear them by GOAL_CLEARANCE_M (`goals.sample_goals`'s `admits`). Each step reports the
arm's smallest distance to the scene and the link and obstacle of a contact (`iiwa_env.robots.collision`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from iiwa_env.engines import Simulator
from iiwa_env.robots import RobotModel
from iiwa_env.robots.collision import ArmCollision
from iiwa_env.scenes import Scene, SceneSpec, draw_family

START_CLEARANCE_M = 0.02
GOAL_CLEARANCE_M = 0.02
"""How far every link of the start posture and of a goal's configuration stays from the obstacles [m]."""
MAX_SCENE_DRAWS = 50
"""Variations of a family drawn at a reset before it says the start cannot clear it."""


class Obstacles:
    """`spec`'s scene for `model`'s arm in `sim` (see the module docstring)."""

    def __init__(self, spec: SceneSpec, model: RobotModel, sim: Simulator) -> None:
        self.spec, self.model, self.sim = spec, model, sim
        self.scene: Scene | None = None
        self.collision: ArmCollision | None = None
        sphere = model.reach_sphere
        self._reach_m, self._shoulder_z_m = float(sphere.radius_m), float(sphere.p_world_centre[2])

    def reset(self, rng: np.random.Generator, q_start: np.ndarray) -> Scene:
        """This episode's scene, loaded in the engine: a family's draw (from `rng`) or the fixed scene;
        ValueError when the start posture q_start [rad] cannot clear it."""
        for _ in range(1 if self.spec.fixed is not None else MAX_SCENE_DRAWS):
            scene = self.spec.fixed or draw_family(
                self.spec.family, rng, reach_m=self._reach_m, shoulder_z_m=self._shoulder_z_m
            )
            self._measure_against(scene)
            if self.collision.is_free(q_start, START_CLEARANCE_M):
                self.use(scene)  # only the accepted draw goes to the engine
                return scene
        what = f"scene {scene.name!r}" if self.spec.fixed is not None else f"{MAX_SCENE_DRAWS} draws of {scene.name!r}"
        clearance = self.collision.clearance(q_start)
        raise ValueError(
            f"the start posture does not clear {what} by {START_CLEARANCE_M} m: {clearance.link} is "
            f"{clearance.distance_m:.3f} m from obstacle {clearance.obstacle}"
        )

    def admits(self, q: np.ndarray) -> bool:
        """Whether configuration q [rad] puts the end effector in the scene's goal zones and clears the scene
        by GOAL_CLEARANCE_M: a goal with a collision-free IK solution within the limits."""
        return self.scene.in_goal_zone(self.model.fk(q)) and self.collision.is_free(q, GOAL_CLEARANCE_M)

    def measure(self, q: np.ndarray) -> tuple[float, dict[str, Any] | None]:
        """(the smallest arm-obstacle distance at q [m] from the collision hulls, the engine's contact after the
        step: {"link": the link's name, "obstacle": its index in the scene}, or None)."""
        touching = self.sim.obstacle_contact()
        contact = None if touching is None else {"link": touching[0], "obstacle": touching[1]}
        return self.collision.clearance(q).distance_m, contact

    def use(self, scene: Scene) -> None:
        """Load `scene` in the engine and the collision model (nothing to do when it is the current one)."""
        if scene is self.scene:
            return
        self._measure_against(scene)
        self.sim.load_scene(scene)
        self.scene = scene

    def _measure_against(self, scene: Scene) -> None:
        """Point the collision model at `scene` (built at the first scene; the arm's hulls kept after)."""
        if self.collision is None:
            self.collision = ArmCollision(self.model, scene)
        elif self.collision.scene is not scene:
            self.collision.set_scene(scene)
