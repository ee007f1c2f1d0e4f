"""Offscreen videos: pacing by simulation time, the mp4 read back, the ghost and the table seen.

End to end through ``rtht render`` on the mujoco plant (one short video), plus in-process
checks of the recorder's schedule and of frames with and without the ghost (ideal plant,
the twin box as its PS). Rendering runs headless on the CPU (EGL, Mesa).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bench import scenarios
from bench.app import render
from bench.config import DT
from bench.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def rtht(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "egl"}
    return subprocess.run([sys.executable, "-m", "bench", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=240)


def ghost_pixels(frame: np.ndarray) -> int:
    """Pixels of the ghost's green (GHOST_RGBA blended over the scene; mp4 shifts colours a
    little, hence the 60-level margins)."""
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    return int(((g > r + 60) & (g > b + 60)).sum())


def table_pixels(frame: np.ndarray) -> int:
    """Pixels of the blue table plate (material "table", 0.25 0.42 0.62) / the twin box."""
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    return int(((b > r + 50) & (b > g + 20)).sum())


def test_rtht_render_writes_a_paced_mp4_with_ghost_and_table(tmp_path):
    import imageio.v2 as imageio

    duration, fps, width, height = 1.0, 10, 320, 240
    out = tmp_path / "video"
    proc = rtht("render", "mujoco", "--duration", str(duration), "--fps", str(fps),
                "--width", str(width), "--height", str(height), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "frames/s" in proc.stdout
    reader = imageio.get_reader(out / render.VIDEO_FILE)
    frames = [np.asarray(f) for f in reader]
    reader.close()
    assert len(frames) == round(duration * fps)
    assert frames[0].shape == (height, width, 3)
    view = frames[-1][: height - round(height * render.PANEL_SHARE)]
    assert ghost_pixels(view) > 200, "the NS ghost is not visible"
    assert table_pixels(view) > 200, "the table is not visible"


def test_recorder_is_paced_by_simulation_time():
    scenario = scenarios.load("ideal", ["run.duration=2"])
    recorder = render.FrameRecorder(scenario, fps=30)
    steps = recorder.frame_steps
    assert steps.shape == (60,)
    assert np.all(np.diff(steps) > 0)
    # Frame i shows t_i = i / fps to within half a control step (the first after step 1).
    assert np.all(np.abs(steps[1:] * DT - np.arange(1, 60) / 30) <= DT / 2 + 1e-12)
    # The hook records exactly at the scheduled steps.
    plant = SimpleNamespace(q_true=np.zeros(6), q=np.zeros(6))
    ns = SimpleNamespace(q=np.zeros(6))
    for k in range(scenario.steps):
        plant.q_true[0] = k + 1
        plant.q[0] = 3 * (k + 1)          # the measured pose, apart from the true one
        ns.q[0] = -(k + 1)
        recorder(k, plant, ns)
    frames = recorder.frames
    assert frames.count == 60
    np.testing.assert_array_equal(frames.q_ps[:, 0], steps)
    np.testing.assert_array_equal(frames.eps_q_true[:, 0], 2 * steps)
    np.testing.assert_array_equal(frames.eps_q[:, 0], 4 * steps)
    np.testing.assert_allclose(frames.t, steps * DT)


def test_ghost_is_drawn_and_moves_with_the_ns(tmp_path):
    """Ideal plant: the twin box at q_PS and the ghost at q_NS; a frame with the ghost differs
    from one without, and shows its green."""
    from bench.loop.hybrid import run_hybrid

    scenario = scenarios.load("ideal", ["run.duration=0.5", "run.compare_reference=false"])
    recorder = render.FrameRecorder(scenario, fps=8)
    run_hybrid(scenario, on_step=recorder)
    frames = recorder.frames
    assert frames.count == 4
    # Move the recorded NS pose so the ghost stands clear of the PS box.
    frames.q_ns[:, 0] += 0.6
    with render.VideoRenderer(scenario, frames, width=256, height=192, panel=False) as renderer:
        with_ghost = renderer.frame(2).copy()
        without = renderer.frame(2, ghost=False).copy()
    assert with_ghost.shape == (192, 256, 3)
    assert np.abs(with_ghost.astype(int) - without.astype(int)).sum() > 0
    assert ghost_pixels(with_ghost) > 100 + ghost_pixels(without)
    assert table_pixels(without) > 100


def test_panel_holds_the_residual_strip():
    scenario = scenarios.load("ideal", ["run.duration=0.5"])
    frames = render.Frames(t=np.array([0.1, 0.2]), qpos=np.zeros((2, 0)), q_ns=np.zeros((2, 6)),
                           q_ps=np.full((2, 6), 1e-3), q_ps_measured=np.full((2, 6), 1e-3),
                           count=2)
    with render.VideoRenderer(scenario, frames, width=320, height=240, panel=True) as renderer:
        first = renderer.frame(0).copy()
        second = renderer.frame(1).copy()
        empty = renderer._panel_empty
        full = renderer._panel
    panel = slice(240 - renderer.panel_height, 240)
    # The cursor moves with the frame's time.
    assert np.any(first[panel] != second[panel])
    # The trace is drawn up to the frame's time only: right of the first frame's cursor the
    # strip is the empty panel, while the full panel has trace pixels there.
    col = int(round(renderer._x0 + (renderer._x1 - renderer._x0) * 0.1 / renderer._t_end))
    right = slice(col + 2, int(renderer._x1) - 1)
    assert np.array_equal(first[panel][:, right], empty[:, right])
    assert np.any(full[:, right] != empty[:, right])


def test_exaggerate_moves_the_ghost_away_from_the_rig():
    """K = 50 draws a 1 mm residual 50 mm away: the ghost's pixels move."""
    scenario = scenarios.load("ideal", ["run.duration=0.5"])
    q_ps = np.zeros((1, 6))
    q_ns = np.array([[1e-3, 0.0, 0.0, 0.0, 0.0, 0.0]])
    frames = render.Frames(t=np.array([0.1]), qpos=np.zeros((1, 0)), q_ns=q_ns, q_ps=q_ps,
                           q_ps_measured=q_ps, count=1)
    images = []
    for k in (1.0, 50.0):
        with render.VideoRenderer(scenario, frames, width=320, height=240, panel=False,
                                  exaggerate=k) as renderer:
            images.append(renderer.frame(0).copy())
    assert np.abs(images[0].astype(int) - images[1].astype(int)).sum() > 1000
    with pytest.raises(ConfigError, match="--exaggerate"):
        render.check_exaggerate(0.5)


@pytest.mark.parametrize("args, key", [
    (("render", "twin"), "run.plant"),
    (("render", "ideal", "--width", "333"), "--width"),
    (("render", "ideal", "--camera", "nowhere"), "--camera"),
    (("render", "ideal", "--fps", "0"), "--fps"),
    (("run", "reference", "--video"), "run.plant"),
])
def test_bad_video_options_exit_2_before_running(tmp_path, args, key):
    proc = rtht(*args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0], proc.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("plant", ["ideal", "mujoco"])
def test_ghost_draws_a_line_per_link_to_its_fixed_anchor(plant):
    """A hexagon of six links, each to a fixed point of its own (not O): the ghost is the box
    and six lines, each from the ghost's bench anchor to its link's fixed anchor in the scene
    (the twin's for the ideal plant, the rig's for the mujoco plant)."""
    from test_layouts import LAYOUTS

    scenario = scenarios.load(plant, [LAYOUTS["hexagon"], "run.duration=0.5"])
    links = scenario.links
    nq = 0
    if plant == "mujoco":
        from models.hexapod import build_model

        nq = build_model(scenario).nq
    frames = render.Frames(t=np.array([0.1]), qpos=np.zeros((1, nq)), q_ns=np.zeros((1, 6)),
                           q_ps=np.zeros((1, 6)), q_ps_measured=np.zeros((1, 6)), count=1)
    with render.VideoRenderer(scenario, frames, width=128, height=96, panel=False) as renderer:
        if plant == "mujoco":
            frames.qpos[0] = renderer.scene.model.qpos0
        renderer.frame(0, ghost=False)
        before = renderer._scn.ngeom
        renderer._add_ghost(np.zeros(6))
        assert renderer._scn.ngeom == before + 1 + links.n
        fixed = renderer.scene.fixed_points()
        np.testing.assert_allclose(fixed - renderer.scene.neutral_top, links.fixed, atol=1e-12)
        for i in range(links.n):
            line = renderer._scn.geoms[before + 1 + i]
            # A connector capsule sits at the midpoint of its two ends.
            ends = renderer.scene.neutral_top + links.anchors[i], fixed[i]
            np.testing.assert_allclose(line.pos, (ends[0] + ends[1]) / 2, atol=1e-6)
