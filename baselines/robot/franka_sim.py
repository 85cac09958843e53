"""franka-sim, a MuJoCo server that speaks libfranka's network protocol, run as a separate process like a robot
on the network: libfranka's client code runs unchanged against it.

franka-sim pins numpy 1.26 and mujoco < 3.3, so it lives in a virtual environment of its own
(`server_environment`, created on first use under the cache folder and reused). Its physics model is the
project's FR3 URDF compiled by MuJoCo with the joint armature and damping of MuJoCo Menagerie's `franka_fr3`
model (`PLANT_ARMATURE_KGM2`, `PLANT_DAMPING_NMS`; Apache 2.0), written by `franka_sim_plant.py` with
franka-sim's own interpreter. franka-sim compensates the arm's gravity itself, as the robot does.

`FrankaSimServer` starts the server with the real robot's enforcement of its communication and motion limits
(a reflex instead of a warning), waits until it accepts connections, and stops it on exit.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from baselines.robot.franka import FCI_COMMAND_PORT, FrankaError, check_reachable
from iiwa_env.robots import RobotSpec
from iiwa_env.robots.urdf import cache_dir

FRANKA_SIM_REQUIREMENT = "franka-sim==1.1.7"
"""The franka-sim release the server environment installs (the one this project was tried against)."""
PLANT_ARMATURE_KGM2 = 0.1
"""Each joint's armature in franka-sim's plant [kg m^2]: MuJoCo Menagerie's franka_fr3 (its `fr3` class)."""
PLANT_DAMPING_NMS = 1.0
"""Each joint's viscous damping in franka-sim's plant [N m s/rad]: MuJoCo Menagerie's franka_fr3."""
START_TIMEOUT_S = 60.0
"""How long the server may take to accept connections [s]."""
INSTALL_TIMEOUT_S = 900.0
"""How long creating the server's environment may take [s]."""
PLANT_SCRIPT = Path(__file__).with_name("franka_sim_plant.py")


def server_environment(root: Path | None = None) -> Path:
    """The python of franka-sim's own virtual environment, created (and franka-sim installed from the package
    index) on first use; FrankaError with pip's last line when the install fails."""
    root = (cache_dir() / FRANKA_SIM_REQUIREMENT.replace("==", "-")) if root is None else Path(root)
    python = root / "bin" / "python"
    if python.exists():
        return python
    root.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=root.name + ".", dir=root.parent))
    steps = (
        [sys.executable, "-m", "venv", str(staging)],
        [str(staging / "bin" / "python"), "-m", "pip", "install", "--quiet", FRANKA_SIM_REQUIREMENT],
    )
    for step in steps:
        done = subprocess.run(step, capture_output=True, text=True, timeout=INSTALL_TIMEOUT_S, check=False)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no output"])[-1]
            raise FrankaError(f"could not install {FRANKA_SIM_REQUIREMENT} into {staging}: {last}")
    staging.rename(root)  # atomic: a half-made environment is never taken for a finished one
    return python


def plant_model(python: Path, spec: RobotSpec) -> Path:
    """franka-sim's MJCF of `spec` (cached beside its URDF), written by `franka_sim_plant.py` under `python`."""
    target = Path(spec.urdf_path).with_suffix(f".franka-sim-{PLANT_ARMATURE_KGM2:g}-{PLANT_DAMPING_NMS:g}.xml")
    if not target.exists():
        partial = target.with_suffix(f".{os.getpid()}.partial")
        arguments = [spec.urdf_path, str(partial), str(PLANT_ARMATURE_KGM2), str(PLANT_DAMPING_NMS)]
        done = subprocess.run([str(python), str(PLANT_SCRIPT), *arguments], capture_output=True, text=True, check=False)
        if done.returncode != 0:
            raise FrankaError(f"franka-sim could not compile the {spec.name} plant: {done.stderr.strip()[-300:]}")
        partial.replace(target)
    return target


class FrankaSimServer:
    """franka-sim serving `spec` on this machine's FCI port, as a context manager.

    Args:
        spec: the arm (the FR3 of `iiwa_env.robots.ROBOTS`).
        python: franka-sim's interpreter (default: `server_environment()`).
        log_path: where the server's output goes (default: discarded).

    Raises FrankaError when the port is taken, or the server exits or does not answer within START_TIMEOUT_S.
    """

    def __init__(self, spec: RobotSpec, *, python: Path | None = None, log_path: Path | None = None) -> None:
        self.spec, self.python, self.log_path = spec, python, log_path
        self.process: subprocess.Popen | None = None

    def __enter__(self) -> FrankaSimServer:
        try:
            check_reachable("127.0.0.1", timeout_s=0.5)
        except FrankaError:
            pass  # the port is free
        else:
            raise FrankaError(f"something already listens on port {FCI_COMMAND_PORT}: stop it first")
        python = server_environment() if self.python is None else self.python
        environment = {**os.environ, "FR3_MJCF": str(plant_model(python, self.spec))}
        command = [
            str(python),
            "-m",
            "franka_sim.run_server",
            "--no-gripper",
            "--enforce-comm-constraints",
            "--enforce-motion-limits",
        ]
        output = open(self.log_path, "w") if self.log_path is not None else subprocess.DEVNULL
        self.process = subprocess.Popen(command, env=environment, stdout=output, stderr=subprocess.STDOUT)
        self._wait_until_ready()
        return self

    def _wait_until_ready(self) -> None:
        deadline_s = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline_s:
            if self.process.poll() is not None:
                raise FrankaError(f"franka-sim exited with code {self.process.returncode} before accepting connections")
            try:
                check_reachable("127.0.0.1", timeout_s=0.5)
                return
            except FrankaError:
                time.sleep(0.2)
        self.stop()
        raise FrankaError(f"franka-sim did not accept connections within {START_TIMEOUT_S:g} s")

    def stop(self) -> None:
        """Stop the server (terminate, then kill after 10 s)."""
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()

    def __exit__(self, *exc: object) -> None:
        self.stop()
