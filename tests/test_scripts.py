"""The command-line entry points: the main job end to end (small), and clear errors on bad input."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "evaluate.py"), *args], capture_output=True, text=True, timeout=600
    )


def test_evaluate_script_writes_table_json_csv_and_figures(tmp_path):
    env_kwargs = json.dumps({"deadlines": [1.0, 2.0]})
    done = run_script("--episodes", "1", "--fixed-episodes", "2", "--env-kwargs", env_kwargs, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "| joint_pd_ik | 2 |" in done.stdout and "| impedance | 1 |" in done.stdout
    summary = json.loads((tmp_path / "results.json").read_text())["summary"]
    assert set(summary) == {"report_goals", "random_goals"}
    assert (tmp_path / "results.csv").read_text().count("\n") == 7
    assert len(list((tmp_path / "figures").glob("*.png"))) == 12


def test_evaluate_script_random_goals_only(tmp_path):
    env_kwargs = json.dumps({"deadlines": [1.0, 2.0]})
    args = ["--episodes", "1", "--fixed-episodes", "0", "--policies", "joint_pd_ik", "--no-plots"]
    done = run_script(*args, "--env-kwargs", env_kwargs, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    summary = json.loads((tmp_path / "results.json").read_text())["summary"]
    assert set(summary) == {"random_goals"} and summary["random_goals"][0]["episodes"] == 1


def test_evaluate_script_scores_every_arm_into_its_own_folder(tmp_path):
    env_kwargs = json.dumps({"deadlines": [1.0, 2.0]})
    args = ["--robot", "all", "--episodes", "1", "--fixed-episodes", "0", "--policies", "joint_pd_ik", "--no-plots"]
    done = run_script(*args, "--env-kwargs", env_kwargs, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    for arm in ("iiwa14", "iiwa14_cad", "panda", "ur5", "ur10", "xarm7"):
        assert f"**{arm}: ArmReach-v0, 1 seeded random-goal episodes" in done.stdout
        results = json.loads((tmp_path / arm / "results.json").read_text())
        assert results["env_kwargs"]["robot"] == arm
    # the same seed and law on two inertias: the effort differs (the CAD links are heavier)
    effort = {
        arm: json.loads((tmp_path / arm / "results.json").read_text())["summary"]["random_goals"][0][
            "torque_sq_integral"
        ]
        for arm in ("iiwa14", "iiwa14_cad")
    }
    assert effort["iiwa14_cad"] > 1.2 * effort["iiwa14"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policies", "lqr"], "unknown policy 'lqr'"),
        (["--env-kwargs", "{not json"], "not valid JSON"),
        (["--env-kwargs", '{"control_freq": 7}'], "divisor"),
        (["--episodes", "0", "--fixed-episodes", "0"], "not both 0"),
        (["--fixed-episodes", "-1"], "must be >= 0"),
        (["--robot", "iiwa"], "unknown robot 'iiwa'; known: iiwa14, iiwa14_cad"),
        (["--robot", "iiwa14", "--env-kwargs", '{"robot": "iiwa14"}'], "not both"),
        (["--num-envs", "0"], "--num-envs must be >= 1, got 0"),
        (["--num-envs", "4", "--workers", "2"], "without --workers"),
        (["--scene", "kitchen"], "--scene must be one of table, table_pick"),
        (["--scene", "box", "--num-envs", "4"], "--scene runs on a single env"),
        (["--scene", "box", "--env-kwargs", '{"scene": "box"}'], "not both"),
    ],
)
def test_evaluate_script_bad_arguments_are_one_clear_line(args, message):
    done = run_script(*args)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr


def run_named(script: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "scripts" / script), *args], capture_output=True, text=True, timeout=600
    )


def test_soak_script_passes_a_short_soak():
    done = run_named("soak.py", "--steps", "3000", "--resets", "200", "--episode-steps", "500")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "non-finite observations or rewards: 0" in done.stdout and "PASS" in done.stdout


def test_soak_script_watches_the_vector_env():
    done = run_named("soak.py", "--target", "vector", "--steps", "32000", "--arms", "16", "--episode-steps", "500")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "32,000 arm-steps (16 arms x 2,000) in 64 finished episodes" in done.stdout
    assert "non-finite observation or reward: 0" in done.stdout
    assert re.search(r"file descriptors (\d+) -> \1 \(largest \1,", done.stdout), done.stdout


def test_robustness_script_writes_table_and_figures(tmp_path):
    done = run_named("robustness.py", "--quick", "--policies", "joint_pd_ik", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    rows = json.loads((tmp_path / "results.json").read_text())
    sweeps = {"payload_mass", "joint_friction", "obs_noise_std", "loop_delay_ms", "control_freq"}
    sweeps |= {"link_mass_scale", "plant"}
    assert {r["option"] for r in rows} == sweeps
    assert {r["policy"] for r in rows} == {"joint_pd_ik", "joint_pd_ik+robust"}
    nominal_values = {"control_freq": 1000, "plant": "iiwa14"}
    nominal = [r for r in rows if r["value"] == nominal_values.get(r["option"], 0)]
    # every sweep has a nominal point but link_mass_scale, whose values leave out the factor 1
    assert len(nominal) == 2 * (len(sweeps) - 1) and all(r["success_rate"] == 1.0 for r in nominal)
    assert len(list(tmp_path.glob("robustness_*.png"))) == len(sweeps)


@pytest.mark.parametrize(
    ("script", "args", "message"),
    [
        ("robustness.py", ["--policies", "lqr"], "unknown policy 'lqr'"),
        ("robustness.py", ["--sweeps", "wind"], "unknown sweep 'wind'"),
        ("robustness.py", ["--sweeps"], "nothing to run: give --sweeps names or --combined-episodes"),
        ("soak.py", ["--steps", "0"], "must be >= 1"),
        ("benchmark.py", ["--repeats", "0"], "must be >= 1"),
        ("learning_curve.py", ["/no/such/run"], "no /no/such/run"),
    ],
)
def test_scripts_answer_bad_arguments_with_one_line(script, args, message):
    done = run_named(script, *args)
    assert done.returncode == 2
    assert message in done.stderr and "Traceback" not in done.stderr


def test_learning_curve_against_wall_time_needs_the_column(tmp_path):
    run = tmp_path / "old_run" / "eval"
    run.mkdir(parents=True)
    (run / "deadline_log.csv").write_text("timesteps,success_rate,goal1_error_m,goal2_error_m\n1000,0.5,0.01,0.02\n")
    done = run_named("learning_curve.py", str(run.parent), "--x", "wall_minutes", "--out", str(tmp_path / "c.png"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "old_run: no wall_minutes column in the evaluation log" in done.stderr
    done = run_named("learning_curve.py", str(run.parent), "--out", str(tmp_path / "c.png"))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "c.png").stat().st_size > 5_000
