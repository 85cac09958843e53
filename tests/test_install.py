"""Installed use: the wheel built from the repository, installed apart from the checkout and used from another
folder, imports every module, registers every id, finds every URDF and loads the shipped agents by name."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parent.parent

PROBE = """
import json, pkgutil, importlib, sys
from pathlib import Path
import gymnasium as gym
import iiwa_env, baselines
from iiwa_env import ENV_IDS, ROBOTS
from baselines.learning.agents import load_agent
from baselines.learning.run_folder import shipped_agents

site = Path(sys.argv[1]).resolve()
modules = []
for package in (iiwa_env, baselines):
    for info in pkgutil.walk_packages(package.__path__, package.__name__ + "."):
        modules.append(importlib.import_module(info.name).__file__)
for env_id in ENV_IDS:
    gym.make(env_id).close()
urdfs = {name: ROBOTS[name].urdf_path for name in ROBOTS}
agents = {name: load_agent(name).source[0] for name in shipped_agents()}
print(json.dumps({
    "files": [iiwa_env.__file__, baselines.__file__, *modules],
    "site": str(site),
    "urdfs": urdfs,
    "urdfs_exist": all(Path(p).is_file() for p in urdfs.values()),
    "agents": agents,
    "agent_dirs": [str(Path(load_agent(name).source[0]).resolve()) for name in shipped_agents()],
}))
"""


def test_the_wheel_works_without_the_checkout(tmp_path):
    wheels, site, elsewhere = tmp_path / "wheels", tmp_path / "site", tmp_path / "elsewhere"
    elsewhere.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(ROOT)], check=True)
    (wheel,) = wheels.glob("iiwa_reach-*.whl")
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True)
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(site)],
        cwd=elsewhere,
        env={"PYTHONPATH": str(site), "PATH": str(Path(sys.executable).parent), "HOME": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    found = json.loads(done.stdout.strip().splitlines()[-1])
    site_dir = str(site.resolve())
    outside = [f for f in found["files"] if not str(Path(f).resolve()).startswith(site_dir)]
    assert outside == []  # every module came from the installed wheel, none from the checkout
    assert len(found["files"]) > 40
    assert found["urdfs_exist"] and set(found["urdfs"]) >= {"iiwa14", "iiwa14_cad", "panda"}
    assert set(found["agents"]) == {
        "iiwa14-reach-random",
        "iiwa14-reach-random-ppo",
        "iiwa14-reach-precise",
        "iiwa14-pose-reach-random",
        "iiwa14-reach-robust",
        "iiwa14-reach-rl",
    }
    assert all(d.startswith(site_dir) for d in found["agent_dirs"])


def test_the_package_list_names_every_package():
    """pyproject.toml lists the packages by name (the shipped agents install under another name): a new
    package folder must be added there, or the wheel would leave it out."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    folders = {
        ".".join(path.parent.relative_to(ROOT).parts)
        for top in ("iiwa_env", "baselines")
        for path in (ROOT / top).rglob("__init__.py")
    }
    assert folders and listed == folders | {"iiwa_reach_models"}
