"""Obstacle avoidance inside a law: `laws.rate_floor` on every near arm-obstacle distance and every joint speed.

Any controller given a scene (`make_controller(name, scene=...)`, or `use_scene` at each reset) adds, after
its law, the least joint torque that keeps

- every link-obstacle distance d approaching no faster than xi (d - d_s) (a velocity damper: a pair slows
  exponentially as it nears the margin d_s = CLEARANCE_MARGIN_M and is pushed back inside it), and
- every joint within SPEED_FRACTION of its speed limit (a law held at an obstacle pushes on; without these rows
  the floor turned that push into sliding along the obstacle at up to 4.5x the speed limits).

The distances, witness points and rate Jacobians come from Pinocchio with coal on the controller's own model
(`iiwa_env.robots.collision.ArmCollision`), every control period.

The design, for the arm's speed limits and the control rate:
- xi = APPROACH_GAIN_PER_S: a point approaching at v starts braking at d_s + v / xi and needs a
  deceleration xi v at first (10 m/s^2 from 1 m/s);
- the floor's bandwidth w is the velocity-loop bandwidth the controller's gains are designed for at its
  period and loop delay (`LoopTiming.velocity_bandwidth_per_s`: 600 /s at 1 kHz without delay), so the floor
  is as stable in the loop as the law;
- the detection distance d_i = d_s + (v_bound + MIN_APPROACH_MPS) / xi with v_bound = sum_j |dq_j| L_j, L_j
  the arm's length beyond joint j (the farthest any of its collision hulls can be from the joint's origin):
  no point moves faster than v_bound, so a pair beyond d_i is above its floor. At the iiwa 14's speed limits
  d_i is 0.71 m; at rest, 2 cm. MIN_APPROACH_MPS covers a law that starts a point moving from rest: its
  floor's acceleration there, w xi (d - d_s), is 60 m/s^2 at 1 cm at 1 kHz.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from baselines.control import laws
from baselines.control.loop_design import LoopTiming
from iiwa_env.robots import RobotModel
from iiwa_env.robots.collision import ArmCollision
from iiwa_env.scenes import Scene, scene_from_data

CLEARANCE_MARGIN_M = 0.01
"""d_s: the clearance every link keeps from every obstacle [m] (goals' configurations clear the scene by 2 cm)."""

APPROACH_GAIN_PER_S = 10.0
"""xi: a link may approach an obstacle at most this rate times its distance beyond the margin [1/s]."""

MIN_APPROACH_MPS = 0.1
"""The approach speed [m/s] the detection distance allows beyond the arm's speed bound (see the module docstring)."""

SPEED_FRACTION = 0.9
"""Among obstacles, every joint is held within this fraction of its speed limit."""


class ObstacleAvoidance:
    """The clearance floor of `model`'s arm among `scene`'s obstacles at `timing` (see the module docstring)."""

    def __init__(self, model: RobotModel, scene: Scene, timing: LoopTiming) -> None:
        self.model = model
        self.collision = ArmCollision(model, scene)
        self.bandwidth_per_s = timing.velocity_bandwidth_per_s
        self.lever_m = arm_lengths_m(self.collision)
        n = model.n_joints
        speed_min = -SPEED_FRACTION * np.asarray(model.spec.velocity_limits)
        self._speed_rows = laws.FloorRows(np.vstack([np.eye(n), -np.eye(n)]), np.concatenate([speed_min, speed_min]))
        self.floor_steps = 0  # control periods in which the floor added a torque

    @property
    def scene(self) -> Scene:
        """The obstacles kept clear of."""
        return self.collision.scene

    def use_scene(self, scene: Any) -> None:
        """Keep clear of `scene` (a `Scene` or its dict) from now on."""
        self.collision.set_scene(scene_from_data(scene))

    def detection_m(self, dq: np.ndarray) -> float:
        """d_i [m] at joint velocities dq [rad/s]: beyond it no pair can be below its floor."""
        speed_bound_mps = float(np.abs(dq) @ self.lever_m)
        return CLEARANCE_MARGIN_M + (speed_bound_mps + MIN_APPROACH_MPS) / APPROACH_GAIN_PER_S

    def rows(self, q: np.ndarray, dq: np.ndarray) -> laws.FloorRows:
        """The rates floored at (q [rad], dq [rad/s]): each pair within the detection distance, d_dot >=
        -xi (d - d_s), then each joint's speed, |dq_j| <= SPEED_FRACTION dq_max,j."""
        near = self.collision.near_pairs(q, self.detection_m(dq))
        speed = self._speed_rows
        if not len(near.distance_m):
            return speed
        approach_min = -APPROACH_GAIN_PER_S * (near.distance_m - CLEARANCE_MARGIN_M)
        return laws.FloorRows(np.vstack([near.jac_distance, speed.jac]), np.concatenate([approach_min, speed.rate_min]))

    def torque(self, q: np.ndarray, dq: np.ndarray, tau_nm: np.ndarray, mass: np.ndarray | None = None) -> np.ndarray:
        """The law's torque tau_nm [N m] at (q [rad], dq [rad/s]) with the floor added; `mass` is M(q) where the
        law's state already has it (computed here otherwise)."""
        out = laws.rate_floor(
            tau_nm,
            dq,
            rows=self.rows(q, dq),
            mass=self.model.mass_matrix(q) if mass is None else mass,
            bias_nm=self.model.rnea(q, dq, np.zeros_like(dq)),
            bandwidth_per_s=self.bandwidth_per_s,
        )
        self.floor_steps += out is not tau_nm
        return out


def arm_lengths_m(collision: ArmCollision) -> np.ndarray:
    """L_j [m] per joint: the farthest any collision hull carried by joint j can be from its origin, by the
    triangle inequality along the chain (the joint offsets beyond j, then the hull's bounding sphere)."""
    model = collision.model.model
    reach_m = np.zeros(model.njoints)  # per joint: the farthest hull point of its own body from its origin
    for obj in collision.hulls:
        obj.geometry.computeLocalAABB()
        centre = obj.placement.act(np.asarray(obj.geometry.aabb_center))
        reach_m[obj.parentJoint] = max(reach_m[obj.parentJoint], np.linalg.norm(centre) + obj.geometry.aabb_radius)
    lengths = np.zeros(model.nv)
    for joint in range(1, model.njoints):
        for body in range(joint, model.njoints):
            if joint not in model.supports[body]:
                continue
            path = model.supports[body][list(model.supports[body]).index(joint) + 1 :]
            offsets = sum(np.linalg.norm(model.jointPlacements[k].translation) for k in path)
            lengths[model.joints[joint].idx_v] = max(lengths[model.joints[joint].idx_v], offsets + reach_m[body])
    return lengths
