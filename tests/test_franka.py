"""A Franka arm over libfranka (baselines.robot.franka): the FR3 model against franka_description's URDF, the
errors before anything moves, and the laws reaching goals on franka-sim through the real client library.

franka-sim runs from a virtual environment of its own (`franka_sim.server_environment`, created on first use and
cached): the test is skipped with the reason where the package index cannot be reached, and fails under CI=true.
"""

from __future__ import annotations

import gc
import os
import re
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from baselines import make_controller
from baselines.robot.franka import (
    FrankaError,
    FrankaRobot,
    check_answers,
    check_reachable,
    franka_limits,
    import_pylibfranka,
)
from baselines.robot.reach import reach_goals
from iiwa_env.robots import ROBOTS, RobotModel
from iiwa_env.robots.catalogue import ROBOTS_DIR

pylibfranka = pytest.importorskip("pylibfranka", reason="the franka extra (pip install -e '.[franka]')")
ROOT = Path(__file__).resolve().parents[1]
FR3 = ROBOTS["fr3"]
LOOP_DELAY_S = 0.005
"""The delay the laws' gains are designed for on franka-sim: 2 cycles between command and state (measured),
and the scheduling jitter of a busy 2-core machine (docs/robot.md)."""


def test_the_fr3_spec_is_franka_descriptions_urdf_without_its_geometry():
    root = ET.parse(Path(ROBOTS_DIR) / "fr3.urdf").getroot()
    assert root.find(".//visual") is None and root.find(".//collision") is None and root.find(".//mesh") is None
    joints = [j for j in root.iter("joint") if j.get("type") == "revolute"]
    assert [j.get("name") for j in joints] == [f"joint{k}" for k in range(1, 8)]
    limits = [j.find("limit") for j in joints]
    np.testing.assert_allclose([float(x.get("lower")) for x in limits], FR3.position_limits[0], atol=1e-6)
    np.testing.assert_allclose([float(x.get("upper")) for x in limits], FR3.position_limits[1], atol=1e-6)
    np.testing.assert_allclose([float(x.get("velocity")) for x in limits], FR3.velocity_limits)
    np.testing.assert_allclose([float(x.get("effort")) for x in limits], FR3.torque_limits)
    # libfranka builds its model from the served URDF and needs these (docs/robot.md)
    assert all(j.find("position_based_velocity_limits") is not None for j in joints)
    masses = [m.model.inertias[j].mass for m in [RobotModel(FR3)] for j in range(1, 8)]
    assert sum(masses) == pytest.approx(15.4948, abs=1e-4)  # franka_description's links 1-7


def test_an_unreachable_or_refusing_host_is_one_clear_error_within_seconds():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        free_port = probe.getsockname()[1]
    with pytest.raises(FrankaError, match=rf"cannot reach a robot at 127.0.0.1:{free_port}: Connection refused$"):
        check_reachable("127.0.0.1", port=free_port)
    started = time.monotonic()
    # a private address nothing should answer on: no TCP answer in time, a refusal, or (behind a proxy that
    # accepts every connection) no libfranka handshake
    with pytest.raises(FrankaError, match=r"10.255.255.1:1337(: no answer within 0.5 s|: \w| accepts connections but)"):
        check_reachable("10.255.255.1", timeout_s=0.5)
        check_answers("10.255.255.1", timeout_s=2.0)
    assert time.monotonic() - started < 5.0
    with pytest.raises(ValueError, match="host must be a robot's address"):
        FrankaRobot("", spec=FR3)


def test_a_missing_pylibfranka_names_the_extra(monkeypatch):
    import importlib

    def missing(name, *args):
        raise ImportError(name)

    monkeypatch.setattr(importlib, "import_module", missing)
    with pytest.raises(ImportError, match=r"pip install 'iiwa-reach\[franka\]'"):
        import_pylibfranka()


def test_run_robot_refuses_a_goal_out_of_reach_before_connecting():
    done = subprocess.run(
        [
            sys.executable,
            "scripts/run_robot.py",
            "--host",
            "192.0.2.1",
            "--law",
            "impedance",
            "--goals",
            "[[2, 0, 0.5]]",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and "goal 1 [2.0, 0.0, 0.5] lies" in done.stderr and "beyond" in done.stderr


@pytest.fixture(scope="module")
def franka_sim(tmp_path_factory):
    from baselines.robot.franka_sim import FrankaSimServer, server_environment

    try:
        python = server_environment()
    except FrankaError as error:
        if os.environ.get("CI") == "true":
            pytest.fail(f"franka-sim could not be installed under CI: {error}")
        pytest.skip(f"franka-sim could not be installed (is the package index reachable?): {error}")
    log_path = tmp_path_factory.mktemp("franka-sim") / "server.log"
    with FrankaSimServer(FR3, python=python, log_path=log_path) as server:
        yield server


def _connect() -> FrankaRobot:
    gc.collect()  # a closed client's connection is released when its pylibfranka.Robot goes
    return FrankaRobot("127.0.0.1", spec=FR3)


@pytest.mark.parametrize(("law", "robust"), [("impedance", False), ("joint_pd_ik", True)])
def test_laws_reach_the_fr3s_goals_on_franka_sim_through_libfranka(franka_sim, law, robust):
    robot = _connect()
    try:
        robot.move_to(FR3.q_start)
        offset_m = robot.align_end_effector(RobotModel(FR3))
        # franka-sim reports link7's origin as O_T_EE: the flange lies 0.107 m further along its axis
        assert np.linalg.norm(offset_m) == pytest.approx(0.107, abs=1e-3)
        controller = make_controller(
            law, robot=FR3, control_freq=1000, gravity_by_robot=True, robust=robust, loop_delay_s=LOOP_DELAY_S
        )
        goals = np.array(FR3.default_goals_m)
        run = reach_goals(
            robot, controller, franka_limits(FR3), goals=goals, deadlines_s=np.array([5.0, 10.0]), period_s=1e-3
        )
        assert max(run.deadline_errors_m) <= 1e-3, run.deadline_errors_m  # measured from the robot's O_T_EE
        # a lost cycle is one the client, sharing 2 cores with the rest of the suite, did not answer in time
        assert run.control_success_rate >= 0.9 and run.timing["cycles"] >= 9900
        time.sleep(0.5)
        robot.state = robot.robot.read_once()  # the robot holds the last goal after the loop stopped
        assert np.linalg.norm(robot.ee_pose()[:3, 3] - goals[-1]) <= 1e-3
    finally:
        robot.close()


def test_a_reflex_is_a_clear_error_naming_what_the_robot_reported(franka_sim):
    robot = _connect()
    try:
        robot.read()
        with pytest.raises(FrankaError, match=r"aborted by reflex.*the robot reports: controller_torque_discontinuity"):
            for _ in range(5):  # 20 N m in one 1 ms cycle: 20,000 N m/s against the robot's 1,000
                robot.write(np.array([20.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
                robot.read()
        robot.stop()
        assert robot.robot.read_once().robot_mode == pylibfranka.RobotMode.Reflex
        robot.recover()
        assert robot.state.robot_mode == pylibfranka.RobotMode.Idle
    finally:
        robot.close()


def test_run_robot_reaches_seeded_random_goals_and_prints_the_robots_own_errors(franka_sim):
    gc.collect()
    done = subprocess.run(
        [
            sys.executable,
            "scripts/run_robot.py",
            "--host",
            "127.0.0.1",
            "--law",
            "resolved_rate",
            "--random-goals",
            "1",
            "--seed",
            "1000",
            "--loop-delay-s",
            str(LOOP_DELAY_S),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "seed 1000: deadline errors from O_T_EE" in done.stdout
    # The rate is the machine's timing (0.95-1.000 on this 2-core machine under load), reported, not asserted: the
    # robot itself stops a loop that loses too many commands, which the zero exit code above rules out.
    rate = float(re.search(r"control_command_success_rate ([0-9.]+)", done.stdout).group(1))
    assert 0.0 < rate <= 1.0
    assert "resolved_rate: 1 of 1 within 1 cm at both deadlines" in done.stdout
