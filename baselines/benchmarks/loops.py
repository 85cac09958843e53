"""The loops the suites time: a bare torque loop, an env or vector env stepping with zero actions."""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
import pybullet

import iiwa_env  # noqa: F401  (registers the env ids)
from iiwa_env.engines.bullet import BulletSim


def control_dt_s(env: gym.Env) -> float:
    """A peer env's control period [s]: its `dt`, or its simulation's (panda-gym keeps it there)."""
    return float(getattr(env.unwrapped, "dt", None) or env.unwrapped.sim.dt)


def vector_stepper(vec: gym.vector.VectorEnv) -> Callable[[], None]:
    """One zero-action step of every arm of a vector env (it resets ended arms itself)."""
    actions = np.zeros(vec.action_space.shape, dtype=np.float32)
    return lambda: vec.step(actions)


def make_batched(n_arms: int, env_id: str = "IiwaReach-v0", **kwargs) -> gym.vector.VectorEnv:
    vec = gym.make_vec(env_id, num_envs=n_arms, vectorization_mode="vector_entry_point", **kwargs)
    vec.reset(seed=0)
    return vec


VEC_CONTROL_HZ = 100


def torque_loop(sim: BulletSim) -> Callable[[], None]:
    """The bare torque loop on sim's body: read the joint states, send the torques, step."""
    cid, body, joints = sim.client_id, sim.robot_id, sim.joint_indices
    zeros = [0.0] * len(joints)

    def loop() -> None:
        pybullet.getJointStates(body, joints, physicsClientId=cid)
        pybullet.setJointMotorControlArray(body, joints, pybullet.TORQUE_CONTROL, forces=zeros, physicsClientId=cid)
        pybullet.stepSimulation(physicsClientId=cid)

    return loop


def stepper(env: gym.Env) -> Callable[[], None]:
    """One zero-action step of env, resetting at the end of an episode."""
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    return step
