"""The command-line entry points: the main job end to end (small), and clear errors on bad input."""

from __future__ import annotations

import json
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
    done = run_script("--episodes", "1", "--env-kwargs", env_kwargs, "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert "| joint_pd_ik | 1 |" in done.stdout and "| impedance | 1 |" in done.stdout
    summary = json.loads((tmp_path / "results.json").read_text())["summary"]
    assert set(summary) == {"report_goals", "random_goals"}
    assert (tmp_path / "results.csv").read_text().count("\n") == 7
    assert len(list((tmp_path / "figures").glob("*.png"))) == 12


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--policies", "lqr"], "unknown policy 'lqr'"),
        (["--env-kwargs", "{not json"], "not valid JSON"),
        (["--env-kwargs", '{"control_freq": 7}'], "divisor"),
    ],
)
def test_evaluate_script_bad_arguments_are_one_clear_line(args, message):
    done = run_script(*args)
    assert done.returncode == 2
    assert message in done.stderr
    assert "Traceback" not in done.stderr
