"""Every flag and script that needs an extra answers, where the extra is missing, with one line naming it and
exit status 2, before any episode runs: tried with the extra's packages hidden from a fresh interpreter."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

HIDE = """
import importlib.abc, importlib.metadata, sys
HIDDEN_MODULES = {modules!r}
HIDDEN_DISTRIBUTIONS = {distributions!r}


class _Hidden(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in HIDDEN_MODULES:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None


sys.meta_path.insert(0, _Hidden())
_distribution = importlib.metadata.distribution


def _without_hidden(name):
    if name in HIDDEN_DISTRIBUTIONS:
        raise importlib.metadata.PackageNotFoundError(name)
    return _distribution(name)


importlib.metadata.distribution = _without_hidden
"""

CASES = [
    ("viz", ["meshcat"], [], ["visualize.py", "--policy", "impedance", "--seed", "0", "--html", "{tmp}/x.html"]),
    ("viz", ["imageio", "imageio_ffmpeg"], [], ["visualize.py", "--policy", "impedance", "--video", "{tmp}/x.mp4"]),
    ("arms", [], ["example-robot-data"], ["evaluate.py", "--robot", "panda", "--episodes", "1", "--out", "{tmp}"]),
    (
        "arms",
        [],
        ["example-robot-data"],
        ["visualize.py", "--policy", "impedance", "--robot", "panda", "--html", "{tmp}/x.html"],
    ),
    ("scale", ["ray"], [], ["evaluate.py", "--workers", "2", "--episodes", "1", "--out", "{tmp}"]),
    (
        "mujoco",
        ["mujoco"],
        [],
        ["evaluate.py", "--env-kwargs", '{"backend": "mujoco"}', "--episodes", "1", "--out", "{tmp}"],
    ),
    ("scale", ["ray"], [], ["robustness.py", "--quick", "--workers", "2", "--out", "{tmp}"]),
    ("scale", ["ray"], [], ["sweep.py", "--seeds", "0", "--out", "{tmp}"]),
    (
        "rl",
        ["stable_baselines3", "torch", "sb3_contrib"],
        [],
        ["evaluate.py", "--model", "iiwa14-reach-random", "--out", "{tmp}"],
    ),
    ("rl", ["stable_baselines3", "torch", "sb3_contrib"], [], ["train.py", "--out", "{tmp}"]),
    ("rl", ["stable_baselines3", "torch", "sb3_contrib"], [], ["clone.py", "--out", "{tmp}"]),
]


@pytest.mark.parametrize(
    ("extra", "modules", "distributions", "argv"), CASES, ids=lambda v: v if isinstance(v, str) else None
)
def test_a_missing_extra_is_one_line_naming_it(extra, modules, distributions, argv, tmp_path):
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text(HIDE.format(modules=set(modules), distributions=set(distributions)))
    args = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / args[0]), *args[1:]],
        cwd=tmp_path,
        env={"PYTHONPATH": str(hide), "PATH": str(Path(sys.executable).parent), "HOME": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    lines = [line for line in done.stderr.splitlines() if line and not line.startswith("pybullet build time")]
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert len(lines) == 1 and f".[{extra}]" in lines[0], lines


def test_the_hiding_is_real(tmp_path):
    """The same interpreter with meshcat hidden cannot import it (the cases above test something)."""
    hide = tmp_path / "hide"
    hide.mkdir()
    (hide / "sitecustomize.py").write_text(HIDE.format(modules={"meshcat"}, distributions={"example-robot-data"}))
    probe = (
        "import importlib.metadata\n"
        "try:\n    import meshcat\nexcept ModuleNotFoundError:\n    print('hidden')\n"
        "try:\n    importlib.metadata.distribution('example-robot-data')\n"
        "except importlib.metadata.PackageNotFoundError:\n    print('hidden')\n"
        "import pybullet\nprint('others importable')\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe], env={"PYTHONPATH": str(hide)}, capture_output=True, text=True, timeout=60
    )
    assert done.stdout.split("\n")[:3] == ["hidden", "hidden", "others importable"], done.stderr
