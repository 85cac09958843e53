"""The scene in the observation (`obs_scene_slots`): each row read back against the reset's info["scene"], the
layout's bounds, and the refusals."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest

import iiwa_env  # noqa: F401  (registers the ids)
from iiwa_env.observation import ObsLayout
from iiwa_env.scenes import PRIMITIVE_FEATURES

ROTATED_SCENE = [
    {"type": "box", "centre_m": [0.6, 0.0, 0.2], "half_extents_m": [0.2, 0.3, 0.1], "quat_xyzw": [0, 0, -0.6, -0.8]},
    {"type": "cylinder", "centre_m": [0.0, 0.6, 0.5], "radius_m": 0.05, "half_length_m": 0.5},
    {"type": "sphere", "centre_m": [-0.5, -0.4, 0.9], "radius_m": 0.1},
]


def _expected_row(primitive: dict) -> list[float]:
    """A row built from the info's JSON dict by hand, independently of `primitive_features`."""
    kind = primitive["type"]
    quat = primitive.get("quat_xyzw", [0.0, 0.0, 0.0, 1.0])
    quat = [-v for v in quat] if quat[3] < 0 else list(quat)
    if kind == "box":
        sizes = primitive["half_extents_m"]
    elif kind == "cylinder":
        sizes = [primitive["radius_m"], primitive["radius_m"], primitive["half_length_m"]]
    else:
        sizes = [primitive["radius_m"]] * 3
    flags = [kind == "box", kind == "cylinder", kind == "sphere"]
    return [1.0, *map(float, flags), *primitive["centre_m"], *quat, *sizes]


@pytest.mark.parametrize("scene", ["cage", "table_pick", "user"])
def test_the_scene_rows_are_the_resets_primitives(scene: str) -> None:
    slots = 9
    env = gym.make("IiwaReach-v0", goal_sampling="random", scene=ROTATED_SCENE if scene == "user" else scene,
                   obs_scene_slots=slots)  # fmt: skip
    layout = env.unwrapped.obs_layout
    for seed in (0, 1):
        obs, info = env.reset(seed=seed)
        assert env.observation_space.contains(obs)
        rows = layout.unpack(obs).scene
        primitives = info["scene"]["primitives"]
        assert rows.shape == (slots, len(PRIMITIVE_FEATURES)) and 1 <= len(primitives) < slots
        expected = np.array([_expected_row(p) for p in primitives], dtype=np.float32)
        np.testing.assert_array_equal(rows[: len(primitives)], expected)
        assert not rows[len(primitives) :].any()  # the empty slots
        assert np.all(rows[: len(primitives), 10] >= 0.0)  # qw >= 0
        for _ in range(3):  # the scene stays put through the episode
            later, *_ = env.step(np.zeros(7, dtype=np.float32))
            np.testing.assert_array_equal(later[layout.scene], obs[layout.scene])
        twin = copy.deepcopy(env.unwrapped)
        np.testing.assert_array_equal(twin.step(np.zeros(7, dtype=np.float32))[0][layout.scene], obs[layout.scene])
    if scene == "user":  # the quaternion (0, 0, -0.6, -0.8) is read as its equal (0, 0, 0.6, 0.8)
        np.testing.assert_allclose(rows[0, 7:11], [0.0, 0.0, 0.6, 0.8], atol=1e-7)
    env.close()


def test_without_scene_slots_the_observation_is_unchanged() -> None:
    plain = gym.make("IiwaReach-v0", goal_sampling="random", scene="box")
    slotted = gym.make("IiwaReach-v0", goal_sampling="random", scene="box", obs_scene_slots=5)
    obs, _ = plain.reset(seed=4)
    obs_slotted, _ = slotted.reset(seed=4)
    layout = slotted.unwrapped.obs_layout
    assert obs.shape == (25,) and obs_slotted.shape == (25 + 5 * 14,) and layout.scene == slice(25, 95)
    np.testing.assert_array_equal(np.delete(obs_slotted, np.arange(95)[layout.scene]), obs)
    assert ObsLayout.from_dict(layout.to_dict()) == layout


def test_bad_scene_slots_are_refused_by_name() -> None:
    with pytest.raises(ValueError, match="obs_scene_slots must be at least the scene's 8 primitives, got 7"):
        gym.make("IiwaReach-v0", scene="cage", obs_scene_slots=7)
    with pytest.raises(ValueError, match="obs_scene_slots must be a whole number >= 0, got -1"):
        gym.make("IiwaReach-v0", scene="cage", obs_scene_slots=-1)
    with pytest.raises(ValueError, match="obs_scene_slots needs obs_mode='flat'"):
        gym.make("IiwaReach-v0", scene="cage", obs_scene_slots=8, obs_mode="goal_dict")
    with pytest.raises(ValueError, match="obs_scene_slots needs a scene"):
        gym.make("IiwaReach-v0", obs_scene_slots=8)
    with pytest.raises(ValueError, match="obs_scene_slots must be at least the scene's 3 primitives"):
        gym.make("IiwaReach-v0", scene=ROTATED_SCENE, obs_scene_slots=2)
