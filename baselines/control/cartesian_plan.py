"""The reference of the Cartesian laws: an end-effector path through the goals and the joint posture
that goes with it, chosen so that no joint has to reach its limit.

Each segment is first tried as the report's straight line (a quintic in Cartesian space). Its joint
posture comes from IK continued along the line (`LINE_SAMPLES` points, each solved from the previous
with the null posture). If that posture comes within `LIMIT_MARGIN_FRACTION` of a joint limit, the
line would drive a redundant law into the limit, and the segment follows the end-effector image of the joint
quintic from the segment's start posture to the goal's IK solution instead, a path whose joints stay
inside their limits. For a law that tracks the posture, a line whose posture needs a joint faster than
`max_speed` (near a singularity) is refused the same way.

Pose goals (k, 7) add the orientation: a straight segment turns along the geodesic R0 exp(b log3(R0^T R1))
with the same quintic blend b(t) as the position (its posture from pose IK along the way), and a joint-path
segment takes the orientation of the joint path's image.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from baselines.control.ik import solve_ik
from baselines.control.pose_branch import well_conditioned
from baselines.control.trajectory import QUINTIC_PEAK_RATE, WaypointPlan, quintic_blend
from iiwa_env.robots import RobotModel

LINE_SAMPLES = 21
"""IK points along a straight segment (ends included) to check it and to interpolate its posture."""

LIMIT_MARGIN_FRACTION = 0.05
"""A straight segment is kept only if its IK posture stays this fraction of each joint's range away
from the limits."""

MIN_RAMP_FRACTION = 0.1
"""The shortest `cruise_blend` ramp a joint-path segment takes, as a fraction of the segment."""

SPEED_SAMPLES = 201
"""Times per segment at which a straight segment's posture speed is checked against `max_speed`."""


class PoseReference(NamedTuple):
    """The reference of a pose plan at one time: position p_des [m], velocity pdot_des [m/s], orientation
    R_des (3, 3), angular velocity omega_des [rad/s] (world axes), posture q_post [rad], dq_post [rad/s]."""

    p_des: np.ndarray
    pdot_des: np.ndarray
    rotation_des: np.ndarray
    omega_des: np.ndarray
    q_post: np.ndarray
    dq_post: np.ndarray


class CartesianPlan:
    """End-effector reference and null-space posture through timed goals.

    Args:
        model: the arm's model; q0: start configuration [rad]; goals: (k, 3) [m], or (k, 7) poses
        (x, y, z [m], qx, qy, qz, qw);
        deadlines_s: (k,) [s]; goal_posture: (q_from, k) -> the arm's posture at goal k [rad] when it
        comes from q_from (IK solved from there); q_null: the IK null posture [rad].
        max_speed: joint speeds [rad/s] a straight segment's posture may need; a line whose posture
            would move a joint faster (it passes near a singularity: on the UR5 the wrist over the base
            axis needed 2.3x joint 1's limit) follows the joint path's image instead. None: no check
            (for laws that do not track the posture, as the report's).
        joint_path_speed: joint speeds [rad/s] a joint-path segment keeps to: one whose quintic would be
            faster cruises instead (`trajectory.cruise_blend`, the same path in joint space). None: quintics.
    """

    def __init__(
        self,
        model: RobotModel,
        q0: np.ndarray,
        goals: np.ndarray,
        deadlines_s: np.ndarray,
        goal_posture: Callable[[np.ndarray, int], np.ndarray],
        q_null: np.ndarray,
        max_speed: np.ndarray | None = None,
        joint_path_speed: np.ndarray | None = None,
    ) -> None:
        self.model = model
        self.times_s = np.concatenate([[0.0], deadlines_s])
        self.is_pose = goals.shape[1] == 7
        p_world_start, rotation_world_start = model.fk_pose(q0)
        self.points = np.vstack([p_world_start, goals[:, :3]])
        if self.is_pose:
            self.rotations = [rotation_world_start, *(pin.XYZQUATToSE3(goal).rotation for goal in goals)]
            # The rotation vector of each segment in its start frame: R(b) = R0 exp(b w).
            self._turns = [pin.log3(r0.T @ r1) for r0, r1 in zip(self.rotations[:-1], self.rotations[1:], strict=True)]
        lower, upper = model.spec.position_limits
        margin = LIMIT_MARGIN_FRACTION * (upper - lower)
        self.line_postures: list[np.ndarray | None] = []
        self.line_verdicts: list[str] = []
        """Per segment: "straight", or why not ("no IK along the line", "near a joint limit", "near a
        singularity" (pose goals: `pose_branch.well_conditioned`), "too fast")."""
        # Each segment starts from the posture the previous one ended in (a straight segment in its line's
        # last IK sample, another in the goal's IK solved from the segment's start), so the arm keeps its IK
        # branch across deadlines.
        waypoints = [np.array(q0, dtype=np.float64)]
        # d posture / d blend at the line's samples, times the samples' spacing (the Hermite curve's form).
        self._scaled_tangents: list[np.ndarray | None] = []
        spacing = 1.0 / (LINE_SAMPLES - 1)
        for k in range(len(goals)):
            postures = self._line_posture(k, waypoints[k], q_null)
            verdict = "straight"
            if postures is None:
                verdict = "no IK along the line"
            elif not np.all((postures > lower + margin) & (postures < upper - margin)):
                verdict = "near a joint limit"
            elif self.is_pose and not well_conditioned(model, postures):
                verdict = "near a singularity"
            tangents = np.gradient(postures, 1.0 / (LINE_SAMPLES - 1), axis=0) if verdict == "straight" else None
            if verdict == "straight" and max_speed is not None:
                duration_s = self.times_s[k + 1] - self.times_s[k]
                if np.any(_peak_speed(postures, tangents, duration_s) > max_speed):
                    verdict = "too fast"
            self.line_verdicts.append(verdict)
            clear = verdict == "straight"
            self.line_postures.append(postures if clear else None)
            self._scaled_tangents.append(tangents * spacing if clear else None)
            waypoints.append(postures[-1] if clear else goal_posture(waypoints[k], k))
        self._times_list = self.times_s.tolist()
        self._steps = [self.points[k + 1] - self.points[k] for k in range(len(goals))]
        self.joint_waypoints = np.array(waypoints)
        """(k + 1, n) [rad]: the joint posture at t = 0 and at each deadline, continuous across segments."""
        ramps_s = None if joint_path_speed is None else self._joint_path_ramps(joint_path_speed)
        self.joint_plan = WaypointPlan(self.times_s, self.joint_waypoints, ramps_s)

    def _joint_path_ramps(self, joint_path_speed: np.ndarray) -> np.ndarray:
        """Per segment, the `cruise_blend` ramp [s] that keeps a joint-path segment within joint_path_speed
        [rad/s] where its quintic would not (0: the quintic; at least a tenth of the segment, where even
        that cannot), as T (1 - need), need = max_j |dq_j| / (T v_j) its mean speed over the bound."""
        durations_s = np.diff(self.times_s)
        ramps_s = np.zeros(len(durations_s))
        for k, duration_s in enumerate(durations_s):
            if self.line_postures[k] is not None:
                continue
            step = np.abs(self.joint_waypoints[k + 1] - self.joint_waypoints[k])
            need = float(np.max(step / (duration_s * joint_path_speed)))
            if QUINTIC_PEAK_RATE * need > 1.0:
                ramps_s[k] = duration_s * max(1.0 - need, MIN_RAMP_FRACTION)
        return ramps_s

    def _line_posture(self, k: int, q: np.ndarray, q_null: np.ndarray) -> np.ndarray | None:
        """IK along segment k's straight line (and geodesic, for poses), each sample solved from the last."""
        postures = [q]
        for blend in np.linspace(0.0, 1.0, LINE_SAMPLES)[1:]:
            target = self._line_target(k, float(blend))
            result = solve_ik(self.model, target, q_init=postures[-1], q_null=q_null, max_restarts=0)
            if not result.converged:
                return None
            postures.append(result.q)
        return np.array(postures)

    def _line_target(self, k: int, blend: float) -> np.ndarray | pin.SE3:
        """The point (a pose, for pose goals) a fraction `blend` along segment k's straight line."""
        p0, p1 = self.points[k], self.points[k + 1]
        point = p0 + blend * (p1 - p0)
        if not self.is_pose:
            return point
        return pin.SE3(self.rotations[k] @ pin.exp3(blend * self._turns[k]), point)

    def sample(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_des [m], pdot_des [m/s], q_post [rad], dq_post [rad/s]) at t_s."""
        k = min(max(bisect.bisect_right(self._times_list, t_s) - 1, 0), len(self.times_s) - 2)
        t0, t1 = self.times_s[k], self.times_s[k + 1]
        postures = self.line_postures[k]
        if postures is None:
            q_post, dq_post, _ = self.joint_plan.sample(t_s)
            p_des, jac = self.model.fk_and_jacobian(q_post)
            return p_des, jac @ dq_post, q_post, dq_post
        # The blend b(t) of the quintic runs from 0 to 1 along the line; the posture is a cubic Hermite
        # curve in b through the IK samples, so it moves in phase with the reference with a continuous velocity.
        blend, blend_rate = _blend(t_s - t0, t1 - t0)
        step = self._steps[k]
        q_post, dq_db = _hermite(postures, self._scaled_tangents[k], blend)
        return self.points[k] + blend * step, blend_rate * step, q_post, dq_db * blend_rate

    def sample_position(self, t_s: float) -> np.ndarray:
        """p_des [m] at t_s: `sample`'s first value, without the posture (the evaluator's reference)."""
        k = min(max(bisect.bisect_right(self._times_list, t_s) - 1, 0), len(self.times_s) - 2)
        if self.line_postures[k] is None:
            return self.sample(t_s)[0]
        blend, _ = _blend(t_s - self.times_s[k], self.times_s[k + 1] - self.times_s[k])
        return self.points[k] + blend * self._steps[k]

    def sample_pose(self, t_s: float) -> PoseReference:
        """The pose reference at t_s (pose goals): `sample`'s position and posture with the orientation."""
        k = min(max(bisect.bisect_right(self._times_list, t_s) - 1, 0), len(self.times_s) - 2)
        if self.line_postures[k] is None:
            q_post, dq_post, _ = self.joint_plan.sample(t_s)
            placement, jac = self.model.pose_and_jacobian(q_post)
            twist = jac @ dq_post
            return PoseReference(placement.translation, twist[:3], placement.rotation, twist[3:], q_post, dq_post)
        p_des, pdot_des, q_post, dq_post = self.sample(t_s)
        blend, blend_rate = _blend(t_s - self.times_s[k], self.times_s[k + 1] - self.times_s[k])
        rotation_start, turn = self.rotations[k], self._turns[k]
        # R(t) = R0 exp(b(t) w): its angular velocity in world axes is db/dt R0 w (exp(b w) leaves w fixed).
        rotation_des = rotation_start @ pin.exp3(blend * turn)
        return PoseReference(p_des, pdot_des, rotation_des, blend_rate * (rotation_start @ turn), q_post, dq_post)


def _peak_speed(postures: np.ndarray, tangents: np.ndarray, duration_s: float) -> np.ndarray:
    """Per joint, the largest speed [rad/s] of the Hermite posture through `postures` when the segment's
    quintic blend runs over duration_s."""
    peak = np.zeros(postures.shape[1])
    scaled_tangents = tangents * (1.0 / (len(postures) - 1))
    for t_s in np.linspace(0.0, duration_s, SPEED_SAMPLES):
        blend, blend_rate = _blend(t_s, duration_s)
        peak = np.maximum(peak, np.abs(_hermite(postures, scaled_tangents, blend)[1] * blend_rate))
    return peak


def _blend(t_s: float, duration_s: float) -> tuple[float, float]:
    """The quintic's blend b(t) from 0 to 1 over duration_s and its rate db/dt [1/s]."""
    blend, blend_rate, _ = quintic_blend(t_s, duration_s)
    return float(blend), float(blend_rate)


def _hermite(samples: np.ndarray, scaled_tangents: np.ndarray, b: float) -> tuple[np.ndarray, np.ndarray]:
    """The cubic Hermite curve through `samples` (evenly spaced in b over [0, 1]) with d/db tangents m
    (given as m times the spacing): its value and d/db at b."""
    spacing = 1.0 / (len(samples) - 1)
    i = min(int(b / spacing), len(samples) - 2)
    s = b / spacing - i
    p0, p1, m0, m1 = samples[i], samples[i + 1], scaled_tangents[i], scaled_tangents[i + 1]
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    value = h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1
    return value, (d00 * p0 + d10 * m0 + d01 * p1 + d11 * m1) / spacing
