"""Offscreen mp4 videos of a hybrid test: the plant in MuJoCo and a translucent ghost of the NS.

What a frame shows:

- the **physical substructure** as the plant has it: for the ``mujoco`` plant the whole rig of
  models/hexapod.py (legs, table, test bench, load cells, cords, support); for the ``ideal``
  plant, which has no MuJoCo model, the twin's box (models/twin.py) posed kinematically at the
  table pose q_PS, with its links to their fixed anchors;
- the **numerical substructure** as a translucent green ghost box (and a line per link of the
  specimen, from its bench anchor to its fixed anchor, whatever links the model has), drawn
  as scene user geoms at the NS pose mapped onto the table frame: its top face sits at
  the neutral table-surface centre moved by the NS q (space-fixed XYZ Euler angles);
- optionally a bottom panel with the residual eps_q = q_PS - q_NS drawn up to the frame's
  time (translations in mm, rotations in mrad, both axes sharing their zero), plus a text
  overlay with the time and the current |eps_q|.

Two residuals, and which one each part shows: the rig is drawn where the table truly is
(the noise-free pose ``q_ps_true``), so the visible offset between the rig and the ghost is
the *true* residual; J1, J2 and ``residuals.png`` use the *measured* pose ``q_ps`` (through the
pose sensor's noise and the conditioning filter), which the coordinator regulates. The panel
draws the measured residual (solid: translations; dotted: rotations), the overlay prints both.
Residuals are millimetres on a metre-sized rig: ``exaggerate = K`` draws the ghost at
q_PS,true + K (q_NS - q_PS,true), K times as far from the rig as it really is (the overlay
says so); K = 1 is the true picture.

Pacing is by simulation time: frame i shows the state at t_i = i / fps (the nearest control
step; the first frame is taken after step 1), so a run of duration T gives round(T fps)
frames whatever the wall clock does. A :class:`FrameRecorder` attached to the loop's
``on_step`` hook copies the few numbers a frame needs (MuJoCo qpos, q_NS, the true and the
measured q_PS) at those steps;
the frames are rendered after the run, so the loop itself is slowed by one integer compare per
step only, and a run without a recorder not at all.

Rendering is headless on the CPU through EGL (``MUJOCO_GL=egl``, set here when unset; Mesa's
software rasterizer works), with shadows, reflections, skybox and multisampling off.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import math  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from bench.config import DOF_NAMES, DT, Scenario  # noqa: E402
from bench.errors import ConfigError  # noqa: E402
from bench.rig import N_DOF, N_TRANSLATIONS, PLANTS  # noqa: E402

VIDEO_FILE = "video.mp4"
DEFAULT_FPS = 30
DEFAULT_WIDTH = 640
DEFAULT_HEIGHT = 480
#: Plants that can be rendered (the others are monolithic simulations without a PS).
#: The plants a video can be made of: the hybrid ones that have a scene to draw
#: (bench.rig.PLANTS).
RENDERABLE_PLANTS = tuple(name for name, kind in PLANTS.items()
                          if kind.hybrid and kind.scene is not None)
#: Colour of the NS ghost (RGBA; translucent green, a colour found nowhere else in the scene).
GHOST_RGBA = np.array([0.1, 0.95, 0.2, 0.4], dtype=np.float32)
#: The ghost is drawn this much larger than the NS box (m per half extent), so that it wraps a
#: PS body in the same pose instead of fighting it for the same pixels.
GHOST_MARGIN = 0.006
#: Width of the ghost's link lines, m.
GHOST_CORD_WIDTH = 0.008
#: Share of the frame height given to the eps_q panel.
PANEL_SHARE = 0.3
#: Font size of the panel's labels, points at 100 dpi (readable at 640 x 480).
PANEL_FONT = 8
#: Free cameras besides the model's own (lookat, distance m, azimuth deg, elevation deg).
FREE_CAMERAS = {
    "close": ((0.0, 0.0, 1.4), 3.6, 112.0, -20.0),
    "front": ((0.0, 0.0, 1.45), 3.6, 90.0, -8.0),
    "top": ((0.0, 0.0, 1.45), 3.8, 90.0, -89.0),
}
DEFAULT_CAMERA = "close"


def camera_names(model: mujoco.MjModel) -> list[str]:
    """Names accepted by ``--camera``: the built-in free cameras, then the model's cameras."""
    return list(FREE_CAMERAS) + [model.camera(i).name for i in range(model.ncam)]


# -- recording during the run ---------------------------------------------------------------
@dataclass
class Frames:
    """States of the recorded frames: ``t`` (F,) s, ``qpos`` (F, nq) the scene's MuJoCo qpos
    (empty columns for the ideal plant), ``q_ns``, ``q_ps`` (the true table pose) and
    ``q_ps_measured`` (the pose the coordinator and the metrics see) (F, N_DOF) relative to the
    neutral pose [x y z roll pitch yaw] (m, rad); ``count`` frames are filled."""

    t: np.ndarray
    qpos: np.ndarray
    q_ns: np.ndarray
    q_ps: np.ndarray
    q_ps_measured: np.ndarray
    count: int = 0

    @property
    def eps_q(self) -> np.ndarray:
        """Residual on the measured pose, q_PS - q_NS (count, N_DOF), as J1 and J2 use it."""
        return self.q_ps_measured[: self.count] - self.q_ns[: self.count]

    @property
    def eps_q_true(self) -> np.ndarray:
        """Residual on the true table pose (count, N_DOF): the offset a frame shows."""
        return self.q_ps[: self.count] - self.q_ns[: self.count]


class FrameRecorder:
    """``on_step(k, plant, ns)`` hook of :func:`bench.loop.hybrid.run_hybrid` that records frame states.

    Frame i is recorded after the control step that ends at max(1, round(i / (fps DT))) steps,
    for i < round(duration fps): the video is paced by simulation time.
    """

    def __init__(self, scenario: Scenario, fps: float = DEFAULT_FPS) -> None:
        check_fps(fps)
        self.scenario = scenario
        self.fps = float(fps)
        n = round(scenario.run.duration * fps)
        if n < 1:
            raise ConfigError("--duration", f"gives no frame at {fps:g} fps "
                                            f"(run.duration = {scenario.run.duration:g} s)")
        self.frame_steps = np.maximum(1, np.rint(np.arange(n) / (fps * DT)).astype(np.int64))
        self.frame_steps = np.minimum(self.frame_steps, scenario.steps)
        self.frames: Frames | None = None
        self._next_step = int(self.frame_steps[0])

    def __call__(self, k: int, plant, ns) -> None:
        if k + 1 != self._next_step:
            return
        frames = self.frames
        if frames is None:
            data = getattr(plant, "data", None)
            nq = 0 if data is None else data.qpos.shape[0]
            n = self.frame_steps.shape[0]
            frames = self.frames = Frames(t=self.frame_steps * DT, qpos=np.zeros((n, nq)),
                                          q_ns=np.zeros((n, N_DOF)), q_ps=np.zeros((n, N_DOF)),
                                          q_ps_measured=np.zeros((n, N_DOF)))
        i = frames.count
        while i < self.frame_steps.shape[0] and self.frame_steps[i] == k + 1:
            if frames.qpos.shape[1]:
                frames.qpos[i] = plant.data.qpos
            frames.q_ns[i] = ns.q
            frames.q_ps[i] = plant.q_true
            frames.q_ps_measured[i] = plant.q
            i += 1
        frames.count = i
        self._next_step = int(self.frame_steps[i]) if i < self.frame_steps.shape[0] else -1


def check_exaggerate(factor: float) -> None:
    if not (math.isfinite(factor) and 1.0 <= factor <= 1000.0):
        raise ConfigError("--exaggerate", f"must be a number in [1, 1000], got {factor:g}")


def check_fps(fps: float) -> None:
    if not (isinstance(fps, (int, float)) and 1 <= fps <= 240):
        raise ConfigError("--fps", f"must be between 1 and 240 frames per second, got {fps!r}")


def check_size(width: int, height: int) -> None:
    for key, value in (("--width", width), ("--height", height)):
        if not isinstance(value, int) or value < 64 or value > 4096 or value % 2:
            raise ConfigError(key, f"must be an even number of pixels in [64, 4096], got {value!r}")


def check_plant(scenario: Scenario) -> None:
    """Refuse (ConfigError, exit 2) a plant without a physical substructure to draw."""
    if scenario.run.plant not in RENDERABLE_PLANTS:
        raise ConfigError("run.plant", f"{scenario.run.plant!r} is a monolithic simulation, not a "
                                       f"hybrid test; videos are made of the "
                                       f"{' and '.join(RENDERABLE_PLANTS)} plants")


def check_camera(scenario: Scenario, camera: str) -> None:
    """Refuse (ConfigError, exit 2) a camera name the scene of ``scenario`` does not have."""
    check_plant(scenario)
    if camera in FREE_CAMERAS:
        return
    if PLANTS[scenario.run.plant].scene == "rig":
        from models.hexapod import build_model as build
    else:
        from models.twin import build_twin as build
    known = camera_names(build(scenario))
    if camera not in known:
        raise ConfigError("--camera", f"unknown camera {camera!r}; known: {', '.join(known)}")


# -- the scenes -----------------------------------------------------------------------------
def fixed_anchor_sites(model: mujoco.MjModel, scenario: Scenario) -> np.ndarray:
    """Site ids (n,) of the fixed anchors of the specimen's links in ``model`` (the rig's or
    the twin's): ``support_point`` (O) or the link's own ``fixed_anchor_<link>``."""
    from models.scene import fixed_site_names

    names = fixed_site_names(scenario.links, scenario.ns.support_height)
    return np.array([model.site(name).id for name in names], dtype=int)


class _Scene:
    """What both scenes share: the model, its data and the links' fixed anchors."""

    model: mujoco.MjModel
    data: mujoco.MjData
    neutral_top: np.ndarray
    _fixed: np.ndarray

    def fixed_points(self) -> np.ndarray:
        """World positions (n, 3) of the links' fixed anchors, m."""
        return self.data.site_xpos[self._fixed]


class _RigScene(_Scene):
    """The mujoco plant's rig; a frame sets the whole qpos the plant had."""

    def __init__(self, scenario: Scenario) -> None:
        from models.hexapod import build_model, hexapod_geometry

        self.model = build_model(scenario)
        self.data = mujoco.MjData(self.model)
        self.neutral_top = np.array(hexapod_geometry(scenario.hexapod).surface_centre, float)
        self._fixed = fixed_anchor_sites(self.model, scenario)

    def pose(self, frames: Frames, i: int) -> None:
        self.data.qpos[:] = frames.qpos[i]
        mujoco.mj_fwdPosition(self.model, self.data)


class _TwinScene(_Scene):
    """For the ideal plant: the twin's box posed kinematically at the table pose q_PS."""

    def __init__(self, scenario: Scenario) -> None:
        from models.twin import TOP_FACE_HEIGHT, build_twin

        self.model = build_twin(scenario)
        self.data = mujoco.MjData(self.model)
        self.neutral_top = np.array([0.0, 0.0, TOP_FACE_HEIGHT])
        self._adr = int(self.model.jnt_qposadr[self.model.joint("box").id])
        self._fixed = fixed_anchor_sites(self.model, scenario)
        self._quat = np.zeros(4)

    def pose(self, frames: Frames, i: int) -> None:
        from models.hexapod import rotation_xyz

        q = frames.q_ps[i]
        a = self._adr
        self.data.qpos[a:a + 3] = self.neutral_top + q[:3]
        mujoco.mju_mat2Quat(self._quat, rotation_xyz(q[3:]).reshape(9))
        self.data.qpos[a + 3:a + 7] = self._quat
        mujoco.mj_fwdPosition(self.model, self.data)


def _gl_context(width: int, height: int):
    """An offscreen OpenGL context of the backend MUJOCO_GL names (EGL unless told otherwise)."""
    backend = os.environ.get("MUJOCO_GL", "egl").strip().lower()
    if backend == "osmesa":
        from mujoco.osmesa import GLContext
    elif backend in ("glfw", "glx"):
        from mujoco.glfw import GLContext
    else:
        from mujoco.egl import GLContext
    return GLContext(width, height)


# -- the renderer ---------------------------------------------------------------------------
class VideoRenderer:
    """Renders the frames of a recorded run: ``frame(i)`` -> (height, width, 3) uint8.

    ``camera`` is a name of :func:`camera_names`; ``panel`` adds the eps_q strip at the bottom
    (the 3-D view then takes the upper 1 - PANEL_SHARE of the frame).
    """

    def __init__(self, scenario: Scenario, frames: Frames, camera: str = DEFAULT_CAMERA,
                 width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
                 panel: bool = True, exaggerate: float = 1.0) -> None:
        check_plant(scenario)
        check_size(width, height)
        check_exaggerate(exaggerate)
        self.exaggerate = float(exaggerate)
        self.scenario = scenario
        self.frames = frames
        rig = PLANTS[scenario.run.plant].scene == "rig"
        self.scene = _RigScene(scenario) if rig else _TwinScene(scenario)
        model = self.scene.model
        if camera not in camera_names(model):
            raise ConfigError("--camera", f"unknown camera {camera!r}; known: "
                                          f"{', '.join(camera_names(model))}")
        self.width, self.height = width, height
        self.panel_height = 2 * round(height * PANEL_SHARE / 2) if panel else 0
        self.view_height = height - self.panel_height
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        model.vis.quality.offsamples = 0
        self._gl = _gl_context(width, height)
        self._gl.make_current()
        self._scn = mujoco.MjvScene(model, maxgeom=model.ngeom + model.ntendon * 8 + 64)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX):
            self._scn.flags[flag] = 0
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._opt = mujoco.MjvOption()
        self._cam = self._camera(model, camera)
        self._rect = mujoco.MjrRect(0, 0, width, self.view_height)
        self._rgb = np.empty((self.view_height, width, 3), dtype=np.uint8)
        self._out = np.empty((height, width, 3), dtype=np.uint8)
        ns = scenario.ns
        self._half = np.array([ns.width / 2, ns.depth / 2, ns.height / 2]) + GHOST_MARGIN
        #: Bench anchors (n, 3) of the specimen's links in the table (and NS top-face) frame.
        self._anchors = np.array(scenario.links.anchors)
        self._panel = self._panel_image() if panel else None

    @staticmethod
    def _camera(model: mujoco.MjModel, name: str) -> mujoco.MjvCamera:
        cam = mujoco.MjvCamera()
        if name in FREE_CAMERAS:
            lookat, distance, azimuth, elevation = FREE_CAMERAS[name]
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = lookat
            cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        else:
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = model.camera(name).id
        return cam

    def close(self) -> None:
        if self._con is not None:
            self._con.free()
            self._con = None
        if self._gl is not None:
            self._gl.free()
            self._gl = None

    def __enter__(self) -> "VideoRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- pieces of a frame ----------------------------------------------------------------
    def _add_ghost(self, q_ns: np.ndarray) -> None:
        from models.hexapod import rotation_xyz

        scn = self._scn
        if scn.ngeom + 1 + len(self._anchors) > scn.maxgeom:
            return
        rot = rotation_xyz(q_ns[3:])
        top = self.scene.neutral_top + q_ns[:3]
        centre = top + rot @ np.array([0.0, 0.0, GHOST_MARGIN - self._half[2]])
        geom = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_BOX, self._half, centre,
                            rot.reshape(9), GHOST_RGBA)
        scn.ngeom += 1
        for anchor, fixed in zip(self._anchors, self.scene.fixed_points()):
            geom = scn.geoms[scn.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                                np.eye(3).reshape(9), GHOST_RGBA)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, GHOST_CORD_WIDTH,
                                 top + rot @ anchor, fixed)
            scn.ngeom += 1

    def _panel_image(self) -> np.ndarray:
        """The eps_q strip of the whole run (panel_height, width, 3), drawn once; sets the
        pixel columns of the time axis (``_x0``, ``_x1``)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dpi = 100
        fig = Figure(figsize=(self.width / dpi, self.panel_height / dpi), dpi=dpi)
        canvas = FigureCanvasAgg(fig)
        fig.patch.set_facecolor("#1b1e22")
        ax = fig.add_axes((0.1, 0.24, 0.66, 0.62))
        ax2 = ax.twinx()
        frames = self.frames
        t = frames.t[: frames.count]
        eps = frames.eps_q * 1e3
        axis_colours = ("#ff6b6b", "#ffd93d", "#6bcbff")
        nt = N_TRANSLATIONS
        lines = []
        for i, name in enumerate(DOF_NAMES):
            # One colour per axis: x and roll, y and pitch, z and yaw.
            target, style = (ax, "-") if i < nt else (ax2, ":")
            label = f"{name} / {DOF_NAMES[i + nt]}" if i < nt else "_"
            lines += target.plot(t, eps[:, i], style, color=axis_colours[i % nt], lw=1.2,
                                 label=label)
        for a, label, part in ((ax, "mm (solid)", eps[:, :nt]),
                               (ax2, "mrad (dotted)", eps[:, nt:])):
            a.set_facecolor("#1b1e22")
            a.tick_params(colors="#d0d0d0", labelsize=PANEL_FONT, length=2)
            a.yaxis.get_offset_text().set(color="#d0d0d0", fontsize=PANEL_FONT)
            a.set_ylabel(label, color="#d0d0d0", fontsize=PANEL_FONT)
            # Symmetric limits: the two axes share their zero.
            top = float(np.max(np.abs(part))) if part.size else 0.0
            top = 1.05 * top if top > 0 else 1.0
            a.set_ylim(-top, top)
            for spine in a.spines.values():
                spine.set_color("#707070")
        ax.axhline(0.0, color="#707070", lw=0.6)
        end = max(float(self.scenario.run.duration), float(t[-1]) if t.size else 1.0)
        ax.set_xlim(0.0, end)
        ax.set_xlabel("t [s]", color="#d0d0d0", fontsize=PANEL_FONT, labelpad=1)
        ax.set_title("eps_q = q_PS (measured, as J1 and J2) - q_NS", color="#d0d0d0",
                     fontsize=PANEL_FONT, pad=2, loc="left")
        ax.legend(loc="upper left", bbox_to_anchor=(1.13, 1.05), fontsize=PANEL_FONT,
                  frameon=False, labelcolor="#d0d0d0", ncol=1, handlelength=1.2)
        canvas.draw()
        image = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        # The same panel without its traces: columns after a frame's time come from it, so the
        # strip draws each trace up to the current time.
        for line in lines:
            line.set_visible(False)
        canvas.draw()
        self._panel_empty = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
        box = ax.get_window_extent()
        self._x0, self._x1 = float(box.x0), float(box.x1)
        self._y0 = int(round(self.panel_height - box.y1))
        self._y1 = int(round(self.panel_height - box.y0))
        self._t_end = end
        return image

    def frame(self, i: int, ghost: bool = True) -> np.ndarray:
        """Frame ``i`` of the recording (height, width, 3) uint8; a view shared between calls."""
        frames = self.frames
        self._gl.make_current()
        self.scene.pose(frames, i)
        mujoco.mjv_updateScene(self.scene.model, self.scene.data, self._opt, None, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        if ghost:
            q_true = frames.q_ps[i]
            self._add_ghost(q_true + self.exaggerate * (frames.q_ns[i] - q_true))
        mujoco.mjr_render(self._rect, self._scn, self._con)
        true = frames.q_ps[i] - frames.q_ns[i]
        measured = frames.q_ps_measured[i] - frames.q_ns[i]
        nt = N_TRANSLATIONS
        left = "t\n|eps_q| true\n|eps_q| measured"
        right = (f"{frames.t[i]:.2f} s\n"
                 f"{np.linalg.norm(true[:nt]) * 1e3:.3f} mm, "
                 f"{np.linalg.norm(true[nt:]) * 1e3:.3f} mrad\n"
                 f"{np.linalg.norm(measured[:nt]) * 1e3:.3f} mm, "
                 f"{np.linalg.norm(measured[nt:]) * 1e3:.3f} mrad")
        if self.exaggerate != 1.0:
            left += "\nghost offset"
            right += f"\nx {self.exaggerate:g} (exaggerated)"
        mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_TOPLEFT,
                           self._rect, left, right, self._con)
        legend = ("green ghost: numerical substructure (eps_q true: rig to ghost)\n"
                  + ("rig: hexapod plant (PS + TS)" if PLANTS[self.scenario.run.plant].hexapod
                     else "blue box: table pose q_PS (ideal plant)"))
        mujoco.mjr_overlay(mujoco.mjtFont.mjFONT_NORMAL, mujoco.mjtGridPos.mjGRID_BOTTOMRIGHT,
                           self._rect, legend, "", self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        out = self._out
        out[: self.view_height] = self._rgb[::-1]
        if self._panel is not None:
            strip = out[self.view_height:]
            strip[:] = self._panel
            x = self._x0 + (self._x1 - self._x0) * frames.t[i] / self._t_end
            col = min(self.width - 1, max(0, int(round(x))))
            right = int(math.ceil(self._x1)) + 1
            strip[:, col + 1:right] = self._panel_empty[:, col + 1:right]
            strip[self._y0:self._y1, col] = (255, 255, 255)
        return out


#: Seconds of rendering between two progress lines of :func:`write_video` (assumed: under
#: the 10 s a user waits before a command looks hung).
PROGRESS_PERIOD = 5.0


def write_video(path: str | os.PathLike, renderer: VideoRenderer, fps: float,
                quiet: bool = True, log=None) -> dict[str, float]:
    """Render every recorded frame into the mp4 ``path`` (written beside, then moved in);
    ``log(line)`` hears of the frames done every :data:`PROGRESS_PERIOD` s.

    Returns {"frames", "seconds", "frames_per_s"} of the rendering.
    """
    import imageio.v2 as imageio

    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".mp4")
    os.close(fd)
    count = renderer.frames.count
    start = time.perf_counter()
    try:
        with imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=fps, codec="libx264",
                                pixelformat="yuv420p", macro_block_size=2, quality=7,
                                ffmpeg_log_level="error") as writer:
            told = start
            for i in range(count):
                writer.append_data(renderer.frame(i))
                now = time.perf_counter()
                if log is not None and now - told >= PROGRESS_PERIOD and i + 1 < count:
                    told = now
                    log(f"rendered {i + 1} / {count} frames "
                        f"({(i + 1) / (now - start):.1f} frames/s)")
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    seconds = time.perf_counter() - start
    return {"frames": count, "seconds": seconds,
            "frames_per_s": count / seconds if seconds > 0 else math.inf}


def render_recording(scenario: Scenario, recorder: FrameRecorder, out_dir: str | os.PathLike,
                     camera: str = DEFAULT_CAMERA, width: int = DEFAULT_WIDTH,
                     height: int = DEFAULT_HEIGHT, panel: bool = True,
                     exaggerate: float = 1.0, log=None) -> dict[str, float]:
    """Write ``out_dir/video.mp4`` from the frames ``recorder`` collected during a run."""
    frames = recorder.frames
    if frames is None or frames.count == 0:
        raise ConfigError("--video", "the run ended before its first frame; nothing to render")
    if log is not None:
        log(f"rendering and encoding {frames.count} frames of {width} x {height} into "
            f"{VIDEO_FILE} (about 30 frames/s on the CPU)")
    with VideoRenderer(scenario, frames, camera, width, height, panel, exaggerate) as renderer:
        info = write_video(Path(out_dir) / VIDEO_FILE, renderer, recorder.fps, log=log)
    return {**info, "path": str(Path(out_dir) / VIDEO_FILE)}


def render_run(scenario: Scenario, out_dir: str | os.PathLike, camera: str = DEFAULT_CAMERA,
               width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT, fps: float = DEFAULT_FPS,
               panel: bool = True, progress=None, exaggerate: float = 1.0,
               log=None) -> dict[str, float]:
    """Run ``scenario``'s hybrid test (no scoring, no reference) and write ``out_dir/video.mp4``.

    Returns the rendering info of :func:`write_video` plus "status" of the run and "path".
    """
    from bench.loop.hybrid import run_hybrid

    check_plant(scenario)
    check_size(width, height)
    check_exaggerate(exaggerate)
    recorder = FrameRecorder(scenario, fps)
    if log is not None:
        log("building the plant and the coordinator, then running the test and recording "
            "its frames")
    result = run_hybrid(scenario, progress=progress, on_step=recorder)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    info = render_recording(scenario, recorder, out_dir, camera, width, height, panel, exaggerate,
                            log)
    return {**info, "status": result.status}
