"""The Meshcat replay page, drawn by a real headless browser, and MP4 videos read back."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest

from baselines import make_policy
from baselines.evaluation.episode import run_episode
from baselines.evaluation.replay import VideoRecorder, frame_indices, meshcat_pose_html, meshcat_replay_html

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"deadlines": [0.6, 1.2]}
BROWSER_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
    "--window-size=640,480",
]


def chromium() -> str:
    """The system browser; CI installs Debian's chromium (.ci/run), elsewhere: apt-get install chromium."""
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed: .ci/run installs it with apt-get install chromium")
        pytest.skip("needs a headless chromium: apt-get install chromium (CI installs it and runs this test)")
    return path


def screenshot(page: Path, out: Path, after_ms: int) -> np.ndarray:
    done = subprocess.run(
        [chromium(), *BROWSER_FLAGS, f"--virtual-time-budget={after_ms}", f"--screenshot={out}", page.as_uri()],
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert out.is_file(), done.stderr[-2000:]
    return imageio.imread(out)[:, :, :3].astype(np.int16)


def orange_pixels(image: np.ndarray) -> np.ndarray:
    """The iiwa's orange links (pybullet_data's meshes): red high, green middling, blue low."""
    r, g, b = image[:, :, 0], image[:, :, 1], image[:, :, 2]
    return (r > 180) & (g > 60) & (g < 170) & (b < 90)


def test_replay_page_draws_the_arm_and_animates_it_in_a_real_browser(tmp_path):
    env = gym.make("IiwaReach-v0", deadlines=[1.5, 3.0])
    result = run_episode(env, make_policy("impedance", env), seed=0, record=True)
    spec = env.unwrapped.spec_robot
    env.close()
    page = tmp_path / "replay.html"
    page.write_text(meshcat_replay_html(spec, result.trace, fps=30))
    assert page.stat().st_size > 1_000_000  # meshes, scene and player in one file
    during = screenshot(page, tmp_path / "during.png", 1000)
    after = screenshot(page, tmp_path / "after.png", 6000)  # the 3 s animation has ended on its last frame
    # The arm is drawn: its orange links stand out from meshcat's blue background, in mid-frame.
    for image in (during, after):
        orange = orange_pixels(image)
        assert orange.sum() > 200, orange.sum()
        rows, cols = np.nonzero(orange)
        assert 0.1 * image.shape[0] < rows.mean() < 0.9 * image.shape[0]
        assert 0.1 * image.shape[1] < cols.mean() < 0.9 * image.shape[1]
    # It moves: two times of the animation differ where the arm is.
    assert np.any(np.abs(during - after) > 30, axis=2).sum() > 500
    # And it ends where the episode ended: without the paths, the last frame is a still page of the
    # arm at the last q, built by Pinocchio's own display rather than by the animation, pixel for pixel
    # but for anti-aliasing (one misplaced link differs in hundreds of pixels).
    bare = tmp_path / "bare.html"
    bare.write_text(meshcat_replay_html(spec, result.trace, fps=30, paths=False))
    still = tmp_path / "still.html"
    still.write_text(meshcat_pose_html(spec, result.trace.q[-1], result.trace.goals))
    end = screenshot(bare, tmp_path / "end.png", 6000)
    expected = screenshot(still, tmp_path / "expected.png", 1000)
    assert np.any(np.abs(end - expected) > 40, axis=2).sum() < 100
    assert np.any(np.abs(during - expected) > 40, axis=2).sum() > 500


def test_pose_replay_draws_goal_and_end_effector_frames_that_end_where_the_arm_ends(tmp_path):
    env = gym.make("IiwaPoseReach-v0", **SHORT)
    result = run_episode(env, make_policy("impedance", env), seed=0, record=True)
    spec = env.unwrapped.spec_robot
    env.close()
    goals = result.trace.goals
    bare = tmp_path / "bare.html"
    bare.write_text(meshcat_replay_html(spec, result.trace, fps=30, paths=False))
    with_frames = tmp_path / "still.html"
    with_frames.write_text(meshcat_pose_html(spec, result.trace.q[-1], goals))
    without = tmp_path / "points.html"
    without.write_text(meshcat_pose_html(spec, result.trace.q[-1], goals[:, :3]))
    end = screenshot(bare, tmp_path / "end.png", 3000)
    framed = screenshot(with_frames, tmp_path / "framed.png", 1000)
    plain = screenshot(without, tmp_path / "plain.png", 1000)
    drawn = np.any(np.abs(framed - plain) > 40, axis=2).sum()  # the goal and end-effector triads
    moved = np.any(np.abs(end - framed) > 40, axis=2).sum()
    assert drawn > 60 and moved < 0.2 * drawn, (drawn, moved)  # the animated triad ends at the last q


def test_replay_frames_sample_the_episode_at_the_frame_rate():
    t_s = np.arange(1, 1001) * 1e-3  # 1 s at 1 kHz
    indices = frame_indices(t_s, fps=40)
    assert len(indices) == 41 and indices[0] == 0 and indices[-1] == 999
    np.testing.assert_allclose(t_s[indices[1:]], np.arange(1, 41) / 40, atol=1e-3)


@pytest.mark.parametrize(("control_freq", "fps"), [(1000, 40), (100, 30)])
def test_video_of_a_short_episode_reads_back_with_its_frames_and_size(tmp_path, control_freq, fps):
    env = gym.make(
        "IiwaReach-v0",
        control_freq=control_freq,
        render_mode="rgb_array",
        render_width=320,
        render_height=240,
        **SHORT,
    )
    recorder = VideoRecorder(env, tmp_path / "episode.mp4", fps=fps)
    result = run_episode(recorder, make_policy("joint_pd_ik", env), seed=0)
    recorder.close()
    assert result.sim_time_s == pytest.approx(1.2)
    reader = imageio.get_reader(tmp_path / "episode.mp4")
    frames = [frame for frame in reader]
    assert reader.get_meta_data()["fps"] == fps
    assert len(frames) == recorder.frames_written == round(1.2 * fps) + 1
    assert frames[0].shape == (240, 320, 3)
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).max() > 50  # the arm moved


def test_visualize_script_writes_page_and_video_in_one_run(tmp_path):
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "visualize.py"),
            "--policy",
            "resolved_rate",
            "--env-kwargs",
            '{"deadlines": [0.3, 0.6]}',
            "--html",
            str(tmp_path / "page.html"),
            "--video",
            str(tmp_path / "video.mp4"),
            "--width",
            "160",
            "--height",
            "120",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "page.html").stat().st_size > 1_000_000
    assert imageio.get_reader(tmp_path / "video.mp4").count_frames() == round(0.6 * 40) + 1
    assert "deadline errors" in done.stdout


def test_video_recorder_needs_an_rgb_array_env(tmp_path):
    env = gym.make("IiwaReach-v0")
    with pytest.raises(ValueError, match="rgb_array"):
        VideoRecorder(env, tmp_path / "x.mp4")
    env.close()


@pytest.mark.parametrize("control_freq", [50, 100, 1000])
def test_render_fps_is_the_control_rate_so_a_frame_per_step_plays_in_real_time(control_freq):
    """Gymnasium's RecordVideo takes one frame per env step at metadata["render_fps"]."""
    env = gym.make("IiwaReach-v0", control_freq=control_freq, render_mode="rgb_array")
    assert env.metadata["render_fps"] == control_freq == round(1.0 / env.unwrapped.dt)
    env.close()
