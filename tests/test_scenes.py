"""Scenes: primitives as JSON, the families, the collision measure against an independent one (PyBullet's
closest points), goals drawn clear of the obstacles, and contact in the info."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pybullet
import pytest

import iiwa_env  # noqa: F401  (registers the ids)
from iiwa_env.robots import IIWA14, RobotModel
from iiwa_env.robots.collision import ArmCollision
from iiwa_env.scenes import FAMILIES, Box, Cylinder, Scene, Sphere, draw_family, scene_from_data

USER_SCENE = [
    {"type": "box", "centre_m": [0.6, 0.0, 0.2], "half_extents_m": [0.2, 0.3, 0.2]},
    {
        "type": "cylinder",
        "centre_m": [0.0, 0.6, 0.5],
        "radius_m": 0.05,
        "half_length_m": 0.5,
        "quat_xyzw": [0.0, 0.0, 0.0, 1.0],
    },
    {"type": "sphere", "centre_m": [-0.5, -0.4, 0.9], "radius_m": 0.1},
]


def test_a_scene_round_trips_through_json_and_bad_primitives_are_named() -> None:
    scene = scene_from_data(USER_SCENE)
    assert [type(p) for p in scene.primitives] == [Box, Cylinder, Sphere]
    again = scene_from_data(json.loads(json.dumps(scene.to_dict())))
    assert again == scene
    drawn = draw_family("bookshelf_tall", np.random.default_rng(3), reach_m=0.9, shoulder_z_m=0.36)
    assert scene_from_data(json.loads(json.dumps(drawn.to_dict()))) == drawn
    with pytest.raises(ValueError, match="scene primitive 1: radius_m must be a finite length > 0"):
        scene_from_data([USER_SCENE[0], {**USER_SCENE[2], "radius_m": -1.0}])
    with pytest.raises(ValueError, match="type one of"):
        scene_from_data([{"type": "cone", "centre_m": [0, 0, 0]}])
    with pytest.raises(ValueError, match="unknown fields"):
        scene_from_data([{**USER_SCENE[0], "colour": "red"}])
    with pytest.raises(ValueError, match="scene must be one of table"):
        gym.make("IiwaReach-v0", scene="kitchen")


@pytest.mark.parametrize("family", list(FAMILIES))
def test_every_family_varies_with_the_seed_and_leaves_the_start_clear(family: str) -> None:
    first = draw_family(family, np.random.default_rng(0), reach_m=0.9, shoulder_z_m=0.36)
    second = draw_family(family, np.random.default_rng(1), reach_m=0.9, shoulder_z_m=0.36)
    assert first.name == family and first != second
    assert draw_family(family, np.random.default_rng(0), reach_m=0.9, shoulder_z_m=0.36) == first
    assert ArmCollision(RobotModel(IIWA14), first).clearance(IIWA14.q_start).distance_m > 0.05


def _bullet_distance(q: np.ndarray, scene: Scene) -> float:
    """The arm's smallest distance to the scene by PyBullet's own closest points (an independent measure)."""
    env = gym.make("IiwaReach-v0", scene=scene.to_dict())
    env.reset(seed=0)
    sim = env.unwrapped.sim
    sim.reset_state(q, np.zeros(7))
    distances = [
        point[8]
        for body in sim._obstacle_ids
        for point in pybullet.getClosestPoints(sim.robot_id, body, 1.0, physicsClientId=sim.client_id)
    ]
    env.close()
    return min(distances)


def test_clearance_agrees_with_pybullets_closest_points() -> None:
    scene = scene_from_data(USER_SCENE)
    collision = ArmCollision(RobotModel(IIWA14), scene)
    rng = np.random.default_rng(5)
    lower, upper = IIWA14.position_limits
    near = 0
    for _ in range(12):
        q = rng.uniform(lower, upper)
        ours = collision.clearance(q).distance_m
        theirs = _bullet_distance(q, scene)
        near += ours < 0.2
        # Both measure the URDF's collision meshes as convex hulls; PyBullet adds its collision margin.
        assert ours == pytest.approx(theirs, abs=0.01)
    assert near >= 3  # some of the postures come close to an obstacle


def _sphere_at_gap(collision: ArmCollision, q: np.ndarray, gap_m: float, radius_m: float = 0.05) -> Scene:
    """A sphere whose surface is `gap_m` from the arm at q, along the line from the arm's nearest point to a probe
    sphere's centre (the closest direction of a convex hull to a sphere)."""
    nearest = collision.clearance(q)
    direction = nearest.p_world_obstacle - nearest.p_world_link
    centre = nearest.p_world_link + (gap_m + radius_m) * direction / np.linalg.norm(direction)
    return Scene("gap", (Sphere(tuple(centre), radius_m),))


def test_a_contact_is_a_touch_not_pybullets_points_still_apart() -> None:
    """PyBullet keeps manifold points a few mm apart (positive contactDistance); 1.5 mm apart is no contact, and
    1.5 mm of overlap is, on the link the coal distance names."""
    q = np.array([0.3, 0.6, 0.0, -1.2, 0.0, 0.8, 0.0])
    probe = Scene("probe", (Sphere((0.75, 0.1, 0.35), 0.05),))
    model = RobotModel(IIWA14)
    collision = ArmCollision(model, probe)
    link = collision.clearance(q).link
    env = gym.make("IiwaReach-v0", scene=probe)
    env.reset(seed=0)
    sim = env.unwrapped.sim
    found = {}
    for gap_m in (0.0015, -0.0015):
        scene = _sphere_at_gap(collision, q, gap_m)
        assert ArmCollision(model, scene).clearance(q).distance_m == pytest.approx(gap_m, abs=5e-4)
        sim.load_scene(scene)
        sim.reset_state(q, np.zeros(7))
        pybullet.performCollisionDetection(physicsClientId=sim.client_id)
        points = [p[8] for p in pybullet.getContactPoints(bodyA=sim.robot_id, physicsClientId=sim.client_id)]
        found[gap_m] = (points, sim.obstacle_contact())
    env.close()
    apart, touching = found[0.0015], found[-0.0015]
    assert apart[0] and min(apart[0]) > 0.0  # PyBullet reports points that are still apart ...
    assert apart[1] is None  # ... which are no contact
    assert min(touching[0]) < 0.0 and touching[1] == (link, 0)


@pytest.mark.parametrize("goal_type", ["position", "pose"])
def test_random_goals_have_a_configuration_clear_of_the_scene(goal_type: str) -> None:
    env_id = "IiwaPoseReach-v0" if goal_type == "pose" else "IiwaReach-v0"
    env = gym.make(env_id, goal_sampling="random", scene="bookshelf_small")
    for seed in range(3):
        _, info = env.reset(seed=seed)
        scene = scene_from_data(info["scene"])
        assert scene.name == "bookshelf_small" and scene.goal_zones
        for goal in info["goals"]:
            assert scene.in_goal_zone(goal[:3])  # inside a shelf's cell
    env.close()


def test_scene_none_is_the_task_unchanged_to_the_bit() -> None:
    plain, explicit = (
        gym.make("IiwaReach-v0", goal_sampling="random"),
        gym.make("IiwaReach-v0", goal_sampling="random", scene=None),
    )
    for env in (plain, explicit):
        env.action_space.seed(0)
    obs_a, info_a = plain.reset(seed=4)
    obs_b, _ = explicit.reset(seed=4)
    assert "scene" not in info_a and np.array_equal(obs_a, obs_b)
    action = np.full(7, 0.05, dtype=np.float32)
    for _ in range(50):
        step_a, step_b = plain.step(action), explicit.step(action)
        assert np.array_equal(step_a[0], step_b[0]) and "min_clearance_m" not in step_a[4]


def test_contact_is_reported_scored_and_can_end_the_episode() -> None:
    from baselines import make_policy

    env = gym.make("IiwaReach-v0", goal_sampling="random", scene="bookshelf_small", terminate_on_contact=True)
    policy = make_policy("impedance", env, avoid_obstacles=False)  # the law as written meets the shelf
    obs, info = env.reset(seed=0)
    policy.reset(obs, info)
    for _ in range(env.unwrapped.max_episode_steps):
        obs, _, terminated, truncated, step = env.step(policy(obs))
        assert step["min_clearance_m"] > -0.01  # the engine stops the arm at the obstacle's surface
        if terminated or truncated:
            break
    assert terminated and step["contact"] is not None and not step["is_success"]
    assert step["contact"]["link"].startswith("lbr_iiwa_link") and 0 <= step["contact"]["obstacle"] < 6


def _first_contacts(backend: str, family: str, seeds: range) -> list[tuple]:
    """Per seed: (step, link, obstacle) of the report's impedance law's first contact, or None."""
    from baselines import make_policy

    env = gym.make("IiwaReach-v0", goal_sampling="random", scene=family, backend=backend)
    policy, out = make_policy("impedance", env, avoid_obstacles=False), []
    for seed in seeds:
        obs, info = env.reset(seed=seed)
        policy.reset(obs, info)
        first = None
        for step in range(env.unwrapped.max_episode_steps):
            obs, _, _, _, step_info = env.step(policy(obs))
            if first is None and step_info["contact"] is not None:
                first = (step, step_info["contact"]["link"], step_info["contact"]["obstacle"])
                break
        out.append(first)
    env.close()
    return out


@pytest.mark.parametrize("family", ["bookshelf_small", "table"])
def test_the_engines_agree_on_which_episodes_touch_and_where(family: str) -> None:
    bullet = _first_contacts("pybullet", family, range(2))
    mujoco = _first_contacts("mujoco", family, range(2))
    assert [c is None for c in bullet] == [c is None for c in mujoco]
    for ours, theirs in zip(bullet, mujoco, strict=True):
        if ours is not None:
            assert ours[1:] == theirs[1:]  # the same link meets the same obstacle
            assert abs(ours[0] - theirs[0]) <= 50  # PyBullet's contact margin reports it a few ms earlier
    if family == "bookshelf_small":
        assert all(c is not None for c in bullet)  # the report's law meets the shelf


def test_scenes_are_refused_where_they_do_not_run() -> None:
    with pytest.raises(ValueError, match="scene must be None for the vector env"):
        gym.make_vec("IiwaReach-v0", num_envs=2, vectorization_mode="vector_entry_point", scene="table")
    env = gym.make("IiwaReach-v0", scene=[{"type": "sphere", "centre_m": [0.0, 0.0, 0.9], "radius_m": 0.2}])
    with pytest.raises(ValueError, match="the start posture does not clear scene"):
        env.reset(seed=0)


def test_a_copy_continues_the_episode_in_its_scene() -> None:
    import copy

    env = gym.make("IiwaReach-v0", goal_sampling="random", scene="table_pick").unwrapped
    _, info = env.reset(seed=6)
    action = np.full(7, 0.02, dtype=np.float32)
    for _ in range(20):
        env.step(action)
    twin = copy.deepcopy(env)
    for _ in range(30):
        ours, theirs = env.step(action), twin.step(action)
        assert np.array_equal(ours[0], theirs[0])
        # GJK warm-starts from its last query, so two histories agree to its tolerance, not to the bit.
        assert ours[4]["min_clearance_m"] == pytest.approx(theirs[4]["min_clearance_m"], abs=1e-9)
    assert twin.obstacles.scene.to_dict() == info["scene"]
