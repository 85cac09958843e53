"""No result lost: evaluate.py and robustness.py save each finished episode or sweep point as it
finishes, sweep.py each scored trial; a run stopped partway by SIGINT (Ctrl-C) or SIGKILL and rerun with
--resume runs only what is missing and writes the JSON, CSV and tables of an uninterrupted run. The
journal itself (baselines.evaluation.journal): torn last lines, other settings. (clone.py --resume:
tests/test_cloning.py.)"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from baselines.evaluation.journal import Journal, JournalMismatchError

ROOT = Path(__file__).resolve().parents[1]
SHORT = json.dumps({"deadlines": [0.3, 0.6]})  # 600 steps at 1 kHz: about 0.1 s an episode
TIME_FIELDS = ("wall_time_s", "median_compute_us", "plan_time_s")
EVALUATE = ["--policies", "joint_pd_ik", "resolved_rate", "--fixed-episodes", "1", "--episodes", "16", "--no-plots"]
ROBUSTNESS = ["--quick", "--policies", "joint_pd_ik", "--robust", "off", "--episodes", "1"]
ROBUSTNESS += ["--sweeps", "payload_mass", "joint_friction", "loop_delay_ms"]  # 11 sweep points


def script(name: str, *args: str) -> list[str]:
    return [sys.executable, str(ROOT / "scripts" / name), *args]


def default_sigint() -> None:
    """In the child: SIGINT raises KeyboardInterrupt, as at a terminal, even where the test runner was started
    in the background (a shell's `&` makes a job ignore SIGINT, and Python keeps an inherited ignore)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def saved_lines(path: Path) -> int:
    return len(path.read_text().splitlines()) if path.is_file() else 0


def interrupt_partway(command: list[str], journal: Path, sig: int, after: int) -> subprocess.CompletedProcess:
    """Start `command`, send `sig` once `journal` holds `after` finished jobs, and wait for the end."""
    process = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint
    )
    deadline = time.monotonic() + 300
    while saved_lines(journal) < 1 + after and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert process.poll() is None, "the run ended before it could be interrupted"
    process.send_signal(sig)
    stdout, stderr = process.communicate(timeout=120)
    return subprocess.CompletedProcess(command, process.returncode, stdout, stderr)


def without_times(results: dict) -> dict:
    """results.json without the per-episode wall and compute times, and the summary's time columns."""
    episodes = {
        key: [{k: v for k, v in e.items() if k not in TIME_FIELDS} for e in values]
        for key, values in results["episodes"].items()
    }
    summary = {
        key: [{k: v for k, v in row.items() if "time" not in k and "compute" not in k} for row in rows]
        for key, rows in results["summary"].items()
    }
    return {**results, "episodes": episodes, "summary": summary}


def table_rows(stdout: str) -> list[str]:
    """The printed tables' rows without their time columns (compute us/step, real-time factor)."""
    rows = [line.split("|") for line in stdout.splitlines() if line.startswith("| ") and "policy" not in line]
    return ["|".join(cells[:-4] + cells[-2:]) for cells in rows]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> tuple[dict, str]:
    out = tmp_path_factory.mktemp("whole")
    done = subprocess.run(
        script("evaluate.py", *EVALUATE, "--env-kwargs", SHORT, "--out", str(out)),
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads((out / "results.json").read_text()), done.stdout


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_evaluate_resumes_to_the_uninterrupted_results(tmp_path, uninterrupted, sig):
    whole, whole_stdout = uninterrupted
    command = script("evaluate.py", *EVALUATE, "--env-kwargs", SHORT, "--out", str(tmp_path))
    journal = tmp_path / "episodes.jsonl"
    stopped = interrupt_partway(command, journal, sig, after=10)
    saved = saved_lines(journal) - 1
    assert 10 <= saved < 34, saved
    if sig == signal.SIGINT:  # Ctrl-C: one line saying what is saved, no traceback
        assert stopped.returncode == 130
        assert "Traceback" not in stopped.stderr
        last = stopped.stderr.strip().splitlines()[-1]
        assert last.startswith("evaluate.py: interrupted:") and f"{saved} episodes saved" in last and "--resume" in last
    else:
        assert stopped.returncode == -signal.SIGKILL
    before = [json.loads(line) for line in journal.read_text().splitlines()[1:]]
    resumed = subprocess.run([*command, "--resume"], cwd=ROOT, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    results = json.loads((tmp_path / "results.json").read_text())
    assert without_times(results) == without_times(whole)
    assert table_rows(resumed.stdout) == table_rows(whole_stdout) and len(table_rows(whole_stdout)) == 4
    # The episodes saved before the stop were read back, not run again: their wall times are the first run's.
    by_key = {(k, e["policy"], e["seed"]): e for k, values in results["episodes"].items() for e in values}
    for record in before:
        goal_set, policy, seed = record["key"].split("/")
        assert by_key[(goal_set, policy, int(seed))]["wall_time_s"] == record["value"]["wall_time_s"]
    assert len(before) >= 10 and saved_lines(journal) == 1 + 34


def test_evaluate_refuses_to_resume_a_run_with_other_settings(tmp_path, uninterrupted):
    command = script("evaluate.py", "--policies", "joint_pd_ik", "--fixed-episodes", "1", "--episodes", "0")
    first = subprocess.run([*command, "--env-kwargs", SHORT, "--out", str(tmp_path)], cwd=ROOT, capture_output=True)
    assert first.returncode == 0
    other = json.dumps({"deadlines": [0.3, 0.7]})
    done = subprocess.run(
        [*command, "--env-kwargs", other, "--out", str(tmp_path), "--resume"], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "written with other settings (env_kwargs" in done.stderr.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def whole_study(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("study")
    whole = subprocess.run(
        script("robustness.py", *ROBUSTNESS, "--out", str(out)), cwd=ROOT, capture_output=True, text=True
    )
    assert whole.returncode == 0, whole.stderr[-2000:]
    return out


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGKILL], ids=["SIGINT", "SIGKILL"])
def test_robustness_resumes_to_the_uninterrupted_table(tmp_path, whole_study, sig):
    command = script("robustness.py", *ROBUSTNESS, "--out", str(tmp_path))
    stopped = interrupt_partway(command, tmp_path / "points.jsonl", sig, after=4)
    assert stopped.returncode == (130 if sig == signal.SIGINT else -signal.SIGKILL)
    if sig == signal.SIGINT:
        assert "sweep points saved in" in stopped.stderr.strip().splitlines()[-1]
    kept = saved_lines(tmp_path / "points.jsonl") - 1
    resumed = subprocess.run([*command, "--resume"], cwd=ROOT, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert f"; {kept} points read back" in resumed.stdout and 4 <= kept < 11
    for name in ("table.md", "results.json"):
        assert (tmp_path / name).read_text() == (whole_study / name).read_text()


def test_a_journal_drops_a_torn_last_line_and_keeps_whole_ones(tmp_path):
    path = tmp_path / "jobs.jsonl"
    journal = Journal(path, {"setting": 1}, resume=False)
    journal.record("a", {"x": 0.1 + 0.2})
    journal.record("b", [float("nan"), 1e-300])
    with path.open("a") as handle:  # a kill in the middle of a write
        handle.write('{"key": "c", "val')
    again = Journal(path, {"setting": 1}, resume=True)
    assert set(again.done) == {"a", "b"} and again.resumed == 2
    assert again.done["a"]["x"] == 0.1 + 0.2 and np.isnan(again.done["b"][0]) and again.done["b"][1] == 1e-300
    again.record("c", 3)
    assert set(Journal(path, {"setting": 1}, resume=True).done) == {"a", "b", "c"}
    assert len(Journal(path, {"setting": 1}, resume=False)) == 0  # a run without --resume starts afresh
    with pytest.raises(JournalMismatchError, match="setting: saved 1, now 2"):
        Journal(path, {"setting": 2}, resume=True)


SWEEP = [
    *("--algo", "sac", "--seeds", "0", "1", "--timesteps", "300", "--episodes", "1", "--fixed-episodes", "1"),
    *(
        "--env-kwargs",
        json.dumps({"deadlines": [0.2, 0.4]}),
        "--eval-env-kwargs",
        json.dumps({"deadlines": [0.2, 0.4]}),
    ),
    *("--grid", json.dumps({"learning_starts": [100], "batch_size": [32], "buffer_size": [2000]})),
    *("--train-args", "--eval-freq 200 --eval-episodes 1 --checkpoint-freq 200", "--workers", "1"),
]


def without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in row.items() if k != "wall_min"} for row in rows]


@pytest.fixture(scope="module")
def whole_sweep(tmp_path_factory) -> Path:
    """An uninterrupted two-trial sweep (each trial a 300-step SAC run, then scored)."""
    pytest.importorskip("stable_baselines3")
    pytest.importorskip("ray")
    out = tmp_path_factory.mktemp("sweep")
    done = subprocess.run(script("sweep.py", *SWEEP, "--out", str(out)), cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


def test_the_sweep_scores_each_trained_trial(whole_sweep):
    rows = json.loads((whole_sweep / "summary.json").read_text())
    assert [row["seed"] for row in rows] == [0, 1]
    for row in rows:
        assert row["steps"] >= 300 and 0.0 <= row["random_success"] <= 1.0
        assert row["report_mean_error_mm"] > 0 and row["batch_size"] == 32
        assert (whole_sweep / row["trial"] / "run" / "model.zip").is_file()
    assert "| trial |" in (whole_sweep / "summary.md").read_text()


def test_a_sweep_stopped_by_ctrl_c_resumes_to_the_uninterrupted_summary(tmp_path, whole_sweep):
    """SIGINT once the first trial is scored (Ray Tune stops its trials; the driver says what is saved);
    a SIGKILL leaves the same files behind, since a trial's scores.json is written last and renamed."""
    command = script("sweep.py", *SWEEP, "--out", str(tmp_path))
    process = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=default_sigint
    )
    deadline = time.monotonic() + 300
    while not list(tmp_path.glob("seed0_*/scores.json")) and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert process.poll() is None, "the sweep ended before it could be interrupted"
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stderr[-2000:]
    assert stderr.strip().splitlines()[-1].startswith("sweep.py: interrupted: 1 of 2 trials saved in")
    resumed = subprocess.run([*command, "--resume"], cwd=ROOT, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert "(2 trials, 1 kept from the saved run)" in resumed.stdout
    rows = json.loads((tmp_path / "summary.json").read_text())
    assert without_wall_time(rows) == without_wall_time(json.loads((whole_sweep / "summary.json").read_text()))
