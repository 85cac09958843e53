"""Episodes, sweep points and training runs as Ray tasks: the serial results, episode by episode, on a
local Ray instance and on a simulated two-node cluster, also when a worker is killed or a node removed
mid-run (sweep.py end to end: tests/test_resume.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import iiwa_env  # noqa: F401
from baselines import make_policy
from baselines.evaluation.episode import EpisodeResult, episode_job, evaluate
from baselines.evaluation.parallel import run_jobs

ray = pytest.importorskip("ray")  # the `scale` extra; the test command installs it
# Ray's workers cannot import this test module: its functions travel by value.
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"deadlines": [0.3, 0.6], "goal_sampling": "random"}
TIMING = {"wall_time_s", "median_compute_us", "plan_time_s"}


def scores(result: EpisodeResult) -> str:
    """Everything an episode's result says but its wall-clock timings, as JSON (so NaN equals NaN)."""
    return json.dumps({k: v for k, v in result.to_dict().items() if k not in TIMING}, sort_keys=True)


def make_short_env(**kwargs):
    return gym.make("IiwaReach-v0", **{**SHORT, **kwargs})


POLICIES = {name: (lambda env, name=name: make_policy(name, env)) for name in ("joint_pd_ik", "impedance")}


def test_evaluate_on_local_ray_equals_the_serial_run_episode_by_episode():
    serial = evaluate(make_short_env, POLICIES, seeds=range(4))
    parallel = evaluate(make_short_env, POLICIES, seeds=range(4), workers=2)
    assert [scores(r) for r in parallel] == [scores(r) for r in serial]
    assert len({tuple(r.deadline_errors_m) for r in serial}) == 8  # different goals, different episodes


def test_tasks_run_on_both_nodes_of_a_simulated_cluster_with_unchanged_results():
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()

    def episode_on_a_node(seed: int) -> tuple[str, str]:
        import time

        import ray as worker_ray

        result = episode_job(make_short_env, POLICIES["joint_pd_ik"], {}, "joint_pd_ik", seed)
        time.sleep(0.5)  # long enough that one node alone could not take every task at once
        return worker_ray.get_runtime_context().get_node_id(), scores(result)

    try:
        ray.init(address=cluster.address, log_to_driver=False)
        out = run_jobs(episode_on_a_node, [(seed,) for seed in range(6)], workers=2, ray_address=cluster.address)
        node_ids = {node["NodeID"] for node in ray.nodes() if node["Alive"]}
    finally:
        ray.shutdown()
        cluster.shutdown()
    assert len(node_ids) == 2 and {node for node, _ in out} == node_ids
    serial = evaluate(make_short_env, {"joint_pd_ik": POLICIES["joint_pd_ik"]}, seeds=range(6))
    assert [result for _, result in out] == [scores(r) for r in serial]


def run_script(script: str, *args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), *args], capture_output=True, text=True, timeout=timeout
    )


def test_robustness_quick_on_local_ray_equals_the_serial_run(tmp_path):
    sweeps = ["--sweeps", "payload_mass", "joint_friction", "loop_delay_ms", "plant"]
    common = ["--quick", "--policies", "joint_pd_ik", "--robust", "off", *sweeps]
    serial = run_script("robustness.py", *common, "--out", str(tmp_path / "serial"))
    parallel = run_script("robustness.py", *common, "--workers", "2", "--out", str(tmp_path / "ray"))
    assert serial.returncode == 0, serial.stderr[-2000:]
    assert parallel.returncode == 0, parallel.stderr[-2000:]
    rows = [json.loads((tmp_path / run / "results.json").read_text()) for run in ("serial", "ray")]
    assert len(rows[0]) > 10 and rows[0] == rows[1]  # every point of the four sweeps, joint_pd_ik only


def test_a_loaded_agent_travels_to_ray_workers_as_its_files(tmp_path):
    """A loaded VecNormalize cannot be pickled: the agent is reloaded from its run in each worker."""
    import pickle

    pytest.importorskip("stable_baselines3")
    from baselines.learning.agents import load_agent

    hyperparams = tmp_path / "sac.yml"
    hyperparams.write_text(
        "IiwaReachRL-v0:\n  policy: 'MlpPolicy'\n  normalize: true\n  learning_starts: 100\n  batch_size: 32\n"
        "  buffer_size: 2000\n  policy_kwargs: 'dict(net_arch=[32, 32])'\n"
    )
    done = run_script(
        "train.py",
        *("--algo", "sac", "--hyperparams", str(hyperparams), "--timesteps", "200", "--no-progress"),
        *("--env-kwargs", json.dumps({"deadlines": [0.2, 0.4]}), "--out", str(tmp_path / "run")),
    )
    assert done.returncode == 0, done.stderr[-2000:]
    agent = load_agent(tmp_path / "run")
    again = pickle.loads(pickle.dumps(agent))
    assert again.name == agent.name and again.vec_normalize is not None
    make = lambda **kw: gym.make("IiwaReach-v0", deadlines=[0.2, 0.4], **kw)  # noqa: E731
    serial = evaluate(make, {agent.name: agent.bind}, seeds=range(2))
    parallel = evaluate(make, {agent.name: agent.bind}, seeds=range(2), workers=2)
    assert [scores(r) for r in parallel] == [scores(r) for r in serial]


@pytest.mark.parametrize(("args", "message"), [(["--workers", "0"], "--workers"), (["--grid", "[1]"], "JSON object")])
def test_scale_scripts_answer_bad_arguments_with_one_line(args, message):
    done = run_script("sweep.py", *args, timeout=120)
    assert done.returncode == 2
    lines = [line for line in done.stderr.splitlines() if not line.startswith("pybullet build time")]
    assert len(lines) == 1 and message in lines[0], done.stderr


def slow_episode(seed: int, pid_folder: str) -> str:
    """One short episode that leaves its worker's pid in `pid_folder` and takes a second, so that a
    test can kill the worker (or its node) while the task runs."""
    import os
    import time

    import ray as worker_ray

    node = worker_ray.get_runtime_context().get_node_id()
    Path(pid_folder, f"{seed}.{os.getpid()}.{node}").touch()
    result = episode_job(make_short_env, POLICIES["joint_pd_ik"], {}, "joint_pd_ik", seed)
    time.sleep(1.0)
    return scores(result)


def serial_scores(seeds: range) -> list[str]:
    return [scores(r) for r in evaluate(make_short_env, {"joint_pd_ik": POLICIES["joint_pd_ik"]}, seeds=seeds)]


def test_a_killed_worker_s_task_runs_again_and_every_episode_is_scored_once(tmp_path, capsys):
    """SIGKILL of the Ray worker process running seed 2's episode: the driver resubmits that task."""
    import os
    import signal
    import threading

    def kill_first_worker_of_seed_2() -> None:
        for _ in range(3000):
            found = sorted(tmp_path.glob("2.*"))
            if found:
                os.kill(int(found[0].name.split(".")[1]), signal.SIGKILL)
                return
            threading.Event().wait(0.01)

    killer = threading.Thread(target=kill_first_worker_of_seed_2)
    killer.start()
    seeds = range(6)
    out = run_jobs(slow_episode, [(seed, str(tmp_path)) for seed in seeds], workers=2)
    killer.join()
    assert "ray: 6 tasks, 1 retried after a worker or node failure" in capsys.readouterr().err
    assert len(list(tmp_path.glob("2.*"))) == 2  # seed 2 ran twice, in two workers; its result counts once
    assert out == serial_scores(seeds)


def test_a_node_removed_while_its_tasks_run_loses_no_episode(tmp_path, capsys):
    """A two-node ray.cluster_utils.Cluster; the second node is removed while it runs a task: that task
    is resubmitted to the head node and the results are the serial run's."""
    import threading

    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    node = cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    removed: list[str] = []

    def remove_the_node_while_it_runs_a_task() -> None:
        for _ in range(3000):
            running = sorted(tmp_path.glob(f"*.{node.node_id}"))
            if running:
                threading.Event().wait(0.3)  # inside the task's second of sleep
                cluster.remove_node(node)
                removed.append(running[0].name.split(".")[0])
                return
            threading.Event().wait(0.01)

    remover = threading.Thread(target=remove_the_node_while_it_runs_a_task)
    seeds = range(6)
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        remover.start()
        out = run_jobs(slow_episode, [(seed, str(tmp_path)) for seed in seeds], ray_address=cluster.address)
        remover.join()
        alive = [n for n in ray.nodes() if n["Alive"]]
    finally:
        ray.shutdown()
        cluster.shutdown()
    retried = capsys.readouterr().err
    assert removed and len(alive) == 1
    assert "ray: 6 tasks, 1 retried after a worker or node failure" in retried, retried[-500:]
    assert len(list(tmp_path.glob(f"{removed[0]}.*"))) == 2  # the lost task ran again, on the head node
    assert out == serial_scores(seeds)
