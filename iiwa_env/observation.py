"""ObsLayout: the one place that knows where each value sits in an observation.

The flat observation is, in this order (n joints):

| part | size | content | unit |
|---|---|---|---|
| `q` | n | joint positions | rad |
| `dq` | n | joint velocities | rad/s |
| `p_world_ee` | 3 | end-effector position | m |
| `p_world_goal` | 3 | active goal position | m |
| `e_world_goal` | 3 | active goal minus end-effector position | m |
| `time_left_s` | 1 | time left to the active goal's deadline | s |
| `goal_index` | 1 | index of the active goal (0 for goal 1) | - |
| `error_features` | 3 | only with `error_scale_m` s: e / (norm(e) + s) | - |
| `quat_world_ee` | 4 | pose goals only: end-effector orientation (qx, qy, qz, qw), qw >= 0 | - |
| `quat_world_goal` | 4 | pose goals only: active goal's orientation, qw >= 0 | - |
| `r_world_goal` | 3 | pose goals only: log3(R_goal R_ee^T), end-effector frame to goal's, world axes | rad |
| `scene` | 14 k | only with `scene_slots` k: one row of `PRIMITIVE_FEATURES` per obstacle, then empty rows | m, - |

A `scene` row is (present, is_box, is_cylinder, is_sphere, centre x y z [m], quaternion x y z w with w >= 0,
half-sizes along the primitive's own axes [m]: a box's half-extents, a cylinder's (r, r, half-length), a
sphere's (r, r, r)); an empty slot is all zeros. The scene's primitives fill the rows in its order.

The goal-dict form (for Hindsight Experience Replay) holds `observation` (q, dq, p_world_ee,
time_left_s, goal_index), `achieved_goal` (p_world_ee; pose goals: p_world_ee and quat_world_ee, 7) and
`desired_goal` (p_world_goal; pose goals: p_world_goal and quat_world_goal, 7).

Everything that reads or writes an observation (the env, the scripted policies, the agents, the
scripts, the tests) goes through an `ObsLayout`; no other module slices an observation by index.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces

from iiwa_env import rotations, validation
from iiwa_env.robots import GOAL_TYPES
from iiwa_env.scenes import PRIMITIVE_FEATURES

OBS_MODES = ("flat", "goal_dict")
POSITION_BOUND_M = 4.0
"""Bound of every position in the observation space [m] (no arm here reaches 2 m)."""


class ObsParts(NamedTuple):
    """An observation's named parts, as float64 arrays and Python numbers."""

    q: np.ndarray
    dq: np.ndarray
    p_world_ee: np.ndarray
    p_world_goal: np.ndarray
    e_world_goal: np.ndarray
    time_left_s: float
    goal_index: int
    error_features: np.ndarray | None
    quat_world_ee: np.ndarray | None = None
    quat_world_goal: np.ndarray | None = None
    r_world_goal: np.ndarray | None = None
    scene: np.ndarray | None = None
    """(scene_slots, 14) rows of `PRIMITIVE_FEATURES`, or None without scene slots."""


def saturated_error(dx_m: float, dy_m: float, dz_m: float, scale_m: float) -> list[float]:
    """The goal-minus-end-effector vector e [m] as e / (|e| + scale_m): linear with slope 1 / scale_m
    within a few `scale_m` of the goal and a unit direction far from it (dimensionless)."""
    k = 1.0 / (math.sqrt(dx_m * dx_m + dy_m * dy_m + dz_m * dz_m) + scale_m)
    return [dx_m * k, dy_m * k, dz_m * k]


@dataclass(frozen=True)
class ObsLayout:
    """Where each part of an observation sits, for `n_joints` joints and `n_goals` goals.

    Args:
        n_joints: joints of the arm (>= 1).
        n_goals: goals per episode (>= 1): bounds the goal index.
        horizon_s: the last deadline [s]: bounds the time left.
        mode: "flat" or "goal_dict".
        error_scale_m: s [m] to append e / (norm(e) + s) to the flat observation, or None.
        goal_type: "position" or "pose" (the orientation parts appended).
        scene_slots: k >= 0 primitives of the scene appended as 14 numbers each (flat mode only), or 0.
    """

    n_joints: int
    n_goals: int
    horizon_s: float
    mode: str = "flat"
    error_scale_m: float | None = None
    goal_type: str = "position"
    scene_slots: int = 0
    q: slice = field(init=False, repr=False)
    dq: slice = field(init=False, repr=False)
    p_world_ee: slice = field(init=False, repr=False)
    p_world_goal: slice = field(init=False, repr=False)
    e_world_goal: slice = field(init=False, repr=False)
    time_left_s: int = field(init=False, repr=False)
    goal_index: int = field(init=False, repr=False)
    error_features: slice | None = field(init=False, repr=False)
    quat_world_ee: slice | None = field(init=False, repr=False)
    quat_world_goal: slice | None = field(init=False, repr=False)
    r_world_goal: slice | None = field(init=False, repr=False)
    scene: slice | None = field(init=False, repr=False)
    size: int = field(init=False, repr=False)
    goal_dict_observation: np.ndarray = field(init=False, repr=False, compare=False)
    """Indices of the flat observation that make the goal dict's `observation`."""
    achieved_goal: np.ndarray = field(init=False, repr=False, compare=False)
    desired_goal: np.ndarray = field(init=False, repr=False, compare=False)
    """Indices of the flat observation that make the goal dict's `achieved_goal` and `desired_goal`."""

    def __post_init__(self) -> None:
        n = validation.integer("n_joints", self.n_joints, "a whole number >= 1", lambda k: k >= 1)
        validation.integer("n_goals", self.n_goals, "a whole number >= 1", lambda k: k >= 1)
        validation.choice("obs_mode", self.mode, OBS_MODES)
        validation.choice("goal_type", self.goal_type, GOAL_TYPES)
        validation.real("horizon_s", self.horizon_s, "a time > 0 s", lambda t: t > 0)
        scale = self.error_scale_m
        if scale is not None:
            validation.real("obs_error_scale_m", scale, "None or a length > 0 m", lambda x: x > 0)
            if self.mode != "flat":
                raise ValueError(
                    "obs_error_scale_m needs obs_mode='flat' (the features depend on the goal, which hindsight "
                    "relabelling changes); pass obs_error_scale_m=None with 'goal_dict'"
                )
            object.__setattr__(self, "error_scale_m", float(scale))
        slots = validation.integer("obs_scene_slots", self.scene_slots, "a whole number >= 0", lambda k: k >= 0)
        if slots and self.mode != "flat":
            raise ValueError("obs_scene_slots needs obs_mode='flat' (the goal dict has no room for the scene)")
        end = 2 * n + 11 + (0 if scale is None else 3)
        pose = self.goal_type == "pose"
        pose_end, scene_size = end + (11 if pose else 0), slots * len(PRIMITIVE_FEATURES)
        parts = {
            "q": slice(0, n),
            "dq": slice(n, 2 * n),
            "p_world_ee": slice(2 * n, 2 * n + 3),
            "p_world_goal": slice(2 * n + 3, 2 * n + 6),
            "e_world_goal": slice(2 * n + 6, 2 * n + 9),
            "time_left_s": 2 * n + 9,
            "goal_index": 2 * n + 10,
            "error_features": None if scale is None else slice(2 * n + 11, 2 * n + 14),
            "quat_world_ee": slice(end, end + 4) if pose else None,
            "quat_world_goal": slice(end + 4, end + 8) if pose else None,
            "r_world_goal": slice(end + 8, end + 11) if pose else None,
            "scene": slice(pose_end, pose_end + scene_size) if slots else None,
            "size": pose_end + scene_size,
            "goal_dict_observation": np.r_[0 : 2 * n + 3, 2 * n + 9, 2 * n + 10],
            "achieved_goal": np.r_[2 * n : 2 * n + 3, end : end + 4] if pose else np.r_[2 * n : 2 * n + 3],
            "desired_goal": np.r_[2 * n + 3 : 2 * n + 6, end + 4 : end + 8] if pose else np.r_[2 * n + 3 : 2 * n + 6],
        }
        for name, value in parts.items():
            object.__setattr__(self, name, value)

    @property
    def goal_size(self) -> int:
        """Numbers of the goal dict's `achieved_goal` and `desired_goal`: 3, or 7 for pose goals."""
        return int(self.achieved_goal.size)

    # ------------------------------------------------------------------------------ writing
    def pack(
        self,
        q: list[float],
        dq: list[float],
        p_world_ee: list[float],
        p_world_goal: list[float],
        time_left_s: float,
        goal_index: int,
        orientation: tuple[list[float], list[float], list[float]] | None = None,
        scene: list[float] | None = None,
    ) -> np.ndarray:
        """The flat float32 observation of one state, from Python lists (q, dq [rad, rad/s], positions
        [m]; pose goals: `orientation` = (quat_world_ee, quat_world_goal, r_world_goal [rad]); with scene slots,
        `scene` = `iiwa_env.scenes.scene_features` of the episode's scene). The env's
        hot path: one list and one array call, since numpy's per-call overhead on 7-vectors is most of
        the cost of a step."""
        ex, ey, ez = p_world_ee
        gx, gy, gz = p_world_goal
        obs = [*q, *dq, ex, ey, ez, gx, gy, gz, gx - ex, gy - ey, gz - ez, time_left_s, float(goal_index)]
        if self.error_scale_m is not None:
            obs += saturated_error(gx - ex, gy - ey, gz - ez, self.error_scale_m)
        if self.quat_world_ee is not None:
            quat_world_ee, quat_world_goal, r_world_goal = orientation
            obs += [*quat_world_ee, *quat_world_goal, *r_world_goal]
        if self.scene is not None:
            obs += scene
        return np.array(obs, dtype=np.float32)

    def pack_rows(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        p_world_ee: np.ndarray,
        p_world_goal: np.ndarray,
        time_left_s: np.ndarray,
        goal_index: np.ndarray,
        orientation: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """`pack` for a batch of arms, one per row: (batch, size) float32 from float64 arrays q, dq
        (batch, n) [rad, rad/s], positions (batch, 3) [m], time left and goal index (batch,), and for pose
        goals `orientation` = (quaternions (batch, 4), (batch, 4), rotation vectors (batch, 3) [rad]).

        The same float64 operations as `pack` element by element (IEEE-exact), so each row equals
        `pack` of that arm to the bit. Not with scene slots (scenes run on the single env)."""
        if self.scene is not None:
            raise ValueError("pack_rows has no scene: obs_scene_slots needs the single env")
        e_world_goal = p_world_goal - p_world_ee
        columns = [q, dq, p_world_ee, p_world_goal, e_world_goal, time_left_s[:, None], goal_index[:, None]]
        if self.error_scale_m is not None:
            dx, dy, dz = e_world_goal[:, 0], e_world_goal[:, 1], e_world_goal[:, 2]
            k = 1.0 / (np.sqrt(dx * dx + dy * dy + dz * dz) + self.error_scale_m)
            columns.append(e_world_goal * k[:, None])
        if self.quat_world_ee is not None:
            columns.extend(orientation)
        return np.concatenate(columns, axis=1, dtype=np.float32)

    def to_goal_dict(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """The goal-dict form of a flat observation, or of a batch of them along the last axis (new arrays)."""
        return {
            "observation": flat[..., self.goal_dict_observation],
            "achieved_goal": flat[..., self.achieved_goal],
            "desired_goal": flat[..., self.desired_goal],
        }

    def observation(self, flat: np.ndarray) -> Any:
        """The observation in this layout's mode, from a flat one made by `pack` (or rows of `pack_rows`)."""
        return flat if self.mode == "flat" else self.to_goal_dict(flat)

    def with_error_features(self, obs: np.ndarray, scale_m: float) -> np.ndarray:
        """A flat observation of this layout (without features) with e / (norm(e) + scale_m) appended:
        the observation of the same state in `replace(self, error_scale_m=scale_m)`."""
        if self.mode != "flat" or self.error_scale_m is not None:
            raise ValueError("with_error_features needs a flat layout without error features")
        dx, dy, dz = obs[self.e_world_goal].tolist()
        features = np.asarray(saturated_error(dx, dy, dz, scale_m), dtype=np.float32)
        split = self.goal_index + 1  # the features sit after the goal index, before any orientation parts
        return np.concatenate([obs[:split], features, obs[split:]])

    # ------------------------------------------------------------------------------ reading
    def flat(self, obs: Any) -> np.ndarray:
        """The flat float64 observation (q, dq, ..., goal index, features) of `obs` in this layout's mode."""
        if self.mode == "flat":
            return np.asarray(obs, dtype=np.float64)
        robot_and_clock = np.asarray(obs["observation"], dtype=np.float64)
        achieved = np.asarray(obs["achieved_goal"], dtype=np.float64)
        desired = np.asarray(obs["desired_goal"], dtype=np.float64)
        ee, goal = achieved[:3], desired[:3]
        head, clock = robot_and_clock[: self.p_world_ee.stop], robot_and_clock[self.p_world_ee.stop :]
        if self.quat_world_ee is None:
            return np.concatenate([head, goal, goal - ee, clock])
        # The rotation vector from the (float32) quaternions: within float32 rounding of the flat one.
        quat_ee, quat_goal = achieved[3:], desired[3:]
        r_world_goal = rotations.rotation_vector_world(rotations.to_matrix(quat_ee), rotations.to_matrix(quat_goal))
        return np.concatenate([head, goal, goal - ee, clock, quat_ee, quat_goal, r_world_goal])

    def joint_state(self, obs: Any) -> tuple[np.ndarray, np.ndarray]:
        """(q [rad], dq [rad/s]) of an observation as float64 arrays: the part every step needs; of a batch
        of observations (N, ...), as (N, n) rows."""
        head = obs["observation"] if self.mode == "goal_dict" else obs
        state = np.asarray(head[..., : self.dq.stop], dtype=np.float64)
        return state[..., self.q], state[..., self.dq]

    def unpack(self, obs: Any) -> ObsParts:
        """Every named part of an observation (flat or goal-dict, as this layout's mode)."""
        flat = self.flat(obs)
        if flat.shape != (self.size,):
            raise ValueError(f"observation must have {self.size} values in this layout, got shape {flat.shape}")
        features = None if self.error_features is None else flat[self.error_features]
        return ObsParts(
            q=flat[self.q],
            dq=flat[self.dq],
            p_world_ee=flat[self.p_world_ee],
            p_world_goal=flat[self.p_world_goal],
            e_world_goal=flat[self.e_world_goal],
            time_left_s=float(flat[self.time_left_s]),
            goal_index=round(float(flat[self.goal_index])),
            error_features=features,
            **{name: flat[getattr(self, name)] for name in ("quat_world_ee", "quat_world_goal", "r_world_goal")}
            if self.quat_world_ee is not None
            else {},
            scene=None if self.scene is None else flat[self.scene].reshape(self.scene_slots, len(PRIMITIVE_FEATURES)),
        )

    def clock(self, obs: Any) -> tuple[Any, Any]:
        """(time left to the active deadline [s], active goal index) of an observation; of a batch of
        observations, as (N,) arrays (float64, int64)."""
        head = obs if self.mode == "flat" else obs["observation"]
        if self.mode == "flat":
            time_left, index = head[..., self.time_left_s], head[..., self.goal_index]
        else:  # the goal dict's observation ends with them
            time_left, index = head[..., -2], head[..., -1]
        if head.ndim == 1:
            return float(time_left), round(float(index))
        return np.asarray(time_left, dtype=np.float64), np.rint(index).astype(np.int64)

    # ------------------------------------------------------------------------------ spaces
    def space(self, max_joint_speed_radps: float, noisy_joints: bool = False) -> spaces.Space:
        """The observation space: joint positions within +-2 pi, speeds within the simulator's clamp
        (both unbounded when `noisy_joints`: Gaussian sensor noise has no bound), positions within
        +-4 m, time left within [0, horizon], the goal index within [0, n_goals - 1], the error
        features within [-1, 1]."""
        low = np.empty(self.size)
        high = np.empty(self.size)
        q_bound, dq_bound = (np.inf, np.inf) if noisy_joints else (2.0 * np.pi, max_joint_speed_radps)
        low[self.q], high[self.q] = -q_bound, q_bound
        low[self.dq], high[self.dq] = -dq_bound, dq_bound
        for part in (self.p_world_ee, self.p_world_goal):
            low[part], high[part] = -POSITION_BOUND_M, POSITION_BOUND_M
        low[self.e_world_goal], high[self.e_world_goal] = -2 * POSITION_BOUND_M, 2 * POSITION_BOUND_M
        low[self.time_left_s], high[self.time_left_s] = 0.0, float(self.horizon_s)
        low[self.goal_index], high[self.goal_index] = 0.0, float(self.n_goals - 1)
        if self.error_features is not None:
            low[self.error_features], high[self.error_features] = -1.0, 1.0
        if self.quat_world_ee is not None:
            for part in (self.quat_world_ee, self.quat_world_goal):
                low[part], high[part] = -1.0, 1.0
            low[self.r_world_goal], high[self.r_world_goal] = -np.pi, np.pi
        if self.scene is not None:
            low[self.scene], high[self.scene] = np.tile(_scene_row_bounds(), (1, self.scene_slots))
        low32, high32 = low.astype(np.float32), high.astype(np.float32)
        if self.mode == "flat":
            return spaces.Box(low32, high32, dtype=np.float32)
        keep = self.goal_dict_observation
        goal_box = spaces.Box(low32[self.achieved_goal], high32[self.achieved_goal], dtype=np.float32)
        return spaces.Dict(
            {
                "observation": spaces.Box(low32[keep], high32[keep], dtype=np.float32),
                "achieved_goal": goal_box,
                "desired_goal": goal_box,
            }
        )

    # ------------------------------------------------------------------------------ saved runs
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready constructor arguments (for a saved run's config.json)."""
        return {
            "n_joints": self.n_joints,
            "n_goals": self.n_goals,
            "horizon_s": self.horizon_s,
            "mode": self.mode,
            "error_scale_m": self.error_scale_m,
            "goal_type": self.goal_type,
            "scene_slots": self.scene_slots,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ObsLayout:
        """The layout `to_dict` described."""
        return cls(**data)


def _scene_row_bounds() -> np.ndarray:
    """(2, 14): the low and high bounds of one scene row: flags in [0, 1], the centre within +-4 m, the
    quaternion within [-1, 1] (w in [0, 1]), the half-sizes within [0, 4] m."""
    low = [0.0] * 4 + [-POSITION_BOUND_M] * 3 + [-1.0, -1.0, -1.0, 0.0] + [0.0] * 3
    high = [1.0] * 4 + [POSITION_BOUND_M] * 3 + [1.0] * 4 + [POSITION_BOUND_M] * 3
    return np.array([low, high])
