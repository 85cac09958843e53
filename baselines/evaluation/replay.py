"""See a scored episode: a Meshcat replay page (one self-contained HTML file) and MP4 videos.

The replay draws the arm's meshes from the same URDF the env loads (Pinocchio's geometry model
of it), the goals as spheres in the report's colours (pose goals with their frame as a triad, x red,
y green, z blue, beside an end-effector triad that moves with the arm), the end-effector path and the
policy's reference path, and animates the episode at `fps` frames per simulated second; Meshcat's page has
the time controls (play, pause, scrub) in its "Animations" panel. The video streams frames of the
env's headless renderer to ffmpeg (imageio-ffmpeg) as the episode runs, `fps` frames per
simulated second, so memory stays bounded whatever the episode's length.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.evaluation.scoring import EpisodeTrace
from iiwa_env.robots import RobotSpec
from iiwa_env.world import GOAL_COLOURS_RGBA

EE_PATH_COLOUR = 0x1F77B4  # blue: where the end effector went
REFERENCE_PATH_COLOUR = 0x2CA02C  # green: where the policy wanted it
TRIAD_LENGTH_M = 0.12
"""Length of the axes drawn for a pose goal's frame and the end-effector frame [m]."""
CAMERA_POSITION = (0.9, 1.1, -2.6)
"""Meshcat's camera position in its y-up frame [m]: world (0.9, 2.6, 1.1), beside the arm on the +y
side, so reaches along +x are seen side on, not end on (meshcat's default looks along -x)."""


def _require(module: str) -> Any:
    """Import an optional dependency of the `viz` extra, or say how to install it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(f'{module} is needed for replays and videos: pip install -e ".[viz]"') from None


def check_installed(*, html: bool, video: bool) -> None:
    """ImportError naming the `viz` extra when a replay page (`html`) or a video (`video`) cannot be made here,
    before any episode runs."""
    modules = [
        *(("meshcat", "pinocchio.visualize") if html else ()),
        *(("imageio.v2", "imageio_ffmpeg") if video else ()),
    ]
    for module in modules:
        _require(module)


def _hex(rgba: tuple[float, float, float, float]) -> int:
    r, g, b, _ = (round(255 * c) for c in rgba)
    return (r << 16) | (g << 8) | b


@contextlib.contextmanager
def meshcat_viewer() -> Iterator[Any]:
    """A meshcat Visualizer whose server process is ended on exit (meshcat starts one per viewer)."""
    meshcat = _require("meshcat")
    with open(os.devnull, "w") as quiet, contextlib.redirect_stdout(quiet):  # it prints its URL
        viewer = meshcat.Visualizer()
    try:
        yield viewer
    finally:
        process = viewer.window.server_proc
        if process is not None:
            process.terminate()
            process.wait(timeout=10)


def frame_indices(t_s: np.ndarray, fps: float) -> np.ndarray:
    """Indices of the recorded steps nearest to 0, 1/fps, 2/fps, ... up to the episode's end."""
    times = np.arange(0.0, float(t_s[-1]) + 1e-9, 1.0 / fps)
    return np.minimum(np.searchsorted(t_s, times - 1e-9), len(t_s) - 1)


def _load_arm(viewer: Any, spec: RobotSpec, q0: np.ndarray, goals: np.ndarray) -> tuple[Any, Any, Any]:
    """The arm of `spec` at q0 and the goals in `viewer`; returns (model, visual model, visualizer)."""
    import meshcat.geometry as g
    import pinocchio as pin
    from pinocchio.visualize import MeshcatVisualizer

    model, collision_model, visual_model = pin.buildModelsFromUrdf(spec.urdf_path, package_dirs=list(spec.mesh_dirs))
    visualizer = MeshcatVisualizer(model, collision_model, visual_model)
    visualizer.initViewer(viewer=viewer)
    visualizer.loadViewerModel(rootNodeName="arm")
    # Meshcat's camera frame is y-up: (a, b, c) there is (a, -c, b) in the world.
    viewer["/Cameras/default/rotated/<object>"].set_property("position", list(CAMERA_POSITION))
    # Meshcat's player does not apply an animation track whose value never changes (link 1's
    # position, the base's pose): every link is placed at q0 first, so such a track keeps its value.
    visualizer.display(q0)
    goals = np.asarray(goals, dtype=np.float64)
    for i, goal in enumerate(goals):
        node = viewer[f"goals/goal_{i + 1}"]
        colour = GOAL_COLOURS_RGBA[i % len(GOAL_COLOURS_RGBA)]
        node.set_object(g.Sphere(0.03), g.MeshLambertMaterial(color=_hex(colour), opacity=colour[3]))
        node.set_transform(pin.SE3(np.eye(3), goal[:3]).homogeneous)
        if goal.shape[0] == 7:  # a pose goal: its frame
            viewer[f"goals/frame_{i + 1}"].set_object(g.triad(TRIAD_LENGTH_M))
            viewer[f"goals/frame_{i + 1}"].set_transform(pin.XYZQUATToSE3(goal).homogeneous)
    if goals.shape[1] == 7:
        viewer["end_effector/frame"].set_object(g.triad(TRIAD_LENGTH_M))
        viewer["end_effector/frame"].set_transform(_ee_placement(model, spec, q0).homogeneous)
    return model, visual_model, visualizer


def _ee_placement(model: Any, spec: RobotSpec, q: np.ndarray) -> Any:
    """The end-effector frame's placement (`pinocchio.SE3`) at q in the replay's own model."""
    import pinocchio as pin

    data = model.createData()
    pin.forwardKinematics(model, data, q)
    return pin.updateFramePlacement(model, data, model.getFrameId(spec.ee_frame))


def meshcat_pose_html(spec: RobotSpec, q: np.ndarray, goals: np.ndarray) -> str:
    """A still page of the arm at q [rad] with the goals (the same scene as the replay, no animation)."""
    with meshcat_viewer() as viewer:
        _load_arm(viewer, spec, np.asarray(q, dtype=np.float64), goals)
        return viewer.static_html()


def meshcat_replay_html(spec: RobotSpec, trace: EpisodeTrace, fps: float = 30.0, paths: bool = True) -> str:
    """The self-contained HTML page of the episode in `trace` on the arm of `spec` (see the module
    docstring); `paths=False` leaves out the end-effector and reference paths."""
    import meshcat.geometry as g
    import pinocchio as pin
    from meshcat.animation import Animation

    with meshcat_viewer() as viewer:
        model, visual_model, visualizer = _load_arm(viewer, spec, trace.q[0], trace.goals)
        lines = [("paths/end_effector", trace.p_world_ee, EE_PATH_COLOUR)] if paths else []
        if paths and trace.p_des is not None:
            lines.append(("paths/reference", trace.p_des, REFERENCE_PATH_COLOUR))
        for name, points, colour in lines:
            geometry = g.PointsGeometry(np.ascontiguousarray(points[:: max(1, len(points) // 2000)].T))
            viewer[name].set_object(g.Line(geometry, g.LineBasicMaterial(color=colour, linewidth=2)))

        data, visual_data = model.createData(), visual_model.createData()
        names = [visualizer.getViewerNodeName(obj, pin.GeometryType.VISUAL) for obj in visual_model.geometryObjects]
        scales = [np.append(obj.meshScale, 1.0) for obj in visual_model.geometryObjects]
        animation = Animation(default_framerate=fps)
        pose_goals = np.asarray(trace.goals).shape[1] == 7
        ee_frame = model.getFrameId(spec.ee_frame)
        for frame_number, step in enumerate(frame_indices(trace.t_s, fps)):
            pin.forwardKinematics(model, data, trace.q[step])
            pin.updateGeometryPlacements(model, data, visual_model, visual_data)
            with animation.at_frame(viewer, frame_number) as frame:
                for name, scale, placement in zip(names, scales, visual_data.oMg, strict=True):
                    frame[name].set_transform(placement.homogeneous * scale[None, :])
                if pose_goals:
                    frame["end_effector/frame"].set_transform(
                        pin.updateFramePlacement(model, data, ee_frame).homogeneous
                    )
        viewer.set_animation(animation, play=True, repetitions=1)
        return viewer.static_html()


class VideoRecorder(gym.Wrapper):
    """Streams the env's `rgb_array` frames to an MP4 file at `fps` frames per simulated second.

    A frame is rendered at reset and whenever the env's clock passes the next frame time, so a 1 kHz
    episode costs `fps` renders per second of simulation, not 1000; frames go to the encoder as
    they are made (bounded memory). `close()` finishes the file.
    """

    def __init__(self, env: gym.Env, path: str | Path, fps: float = 40.0) -> None:
        super().__init__(env)
        _require("imageio_ffmpeg")
        imageio = _require("imageio.v2")

        if env.unwrapped.render_mode != "rgb_array":
            raise ValueError("VideoRecorder needs an env made with render_mode='rgb_array'")
        if not 1.0 <= fps <= 1000.0:
            raise ValueError(f"fps must be in [1, 1000] frames per second, got {fps!r}")
        self.fps = float(fps)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = imageio.get_writer(str(self.path), fps=self.fps, codec="libx264", macro_block_size=2)
        self._next_frame_s = 0.0
        self.frames_written = 0

    def _write(self) -> None:
        self._writer.append_data(self.env.render())
        self.frames_written += 1
        self._next_frame_s += 1.0 / self.fps

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        self._next_frame_s = 0.0
        self._write()
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if info["time_s"] >= self._next_frame_s - 1e-9:
            self._write()
        return obs, reward, terminated, truncated, info

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        super().close()


def progress_policy(policy: Callable[[Any], Any], steps: int, label: str) -> Callable[[Any], Any]:
    """`policy` with a tqdm progress bar over the episode's `steps` env steps (reset and names kept)."""
    from tqdm import tqdm

    bar = tqdm(total=steps, desc=label, unit="step", mininterval=0.5)

    class WithProgress:
        name = getattr(policy, "name", label)

        def reset(self, obs: Any, info: dict) -> None:
            if hasattr(policy, "reset"):
                policy.reset(obs, info)

        def __call__(self, obs: Any) -> Any:
            bar.update(1)
            return policy(obs)

        def __getattr__(self, attribute: str) -> Any:  # reference_ee, reference_joints
            return getattr(policy, attribute)

        def close(self) -> None:
            bar.close()

    return WithProgress()
