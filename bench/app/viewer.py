"""``rtht view``: MuJoCo's passive viewer on a running hybrid test of the mujoco plant.

The loop runs in this process; its ``on_step`` hook paces it to ``speed`` simulated seconds
per wall-clock second (an explicit real-time mode, never used by batch runs), redraws the
viewer at about 60 frames per simulated second, and draws the NS ghost (as in
:mod:`bench.app.render`: the box and a line per link of the specimen to its fixed anchor)
into the viewer's user scene. Closing the window ends the test like a
Ctrl-C: the loop returns "aborted: interrupted ...".

The window opens on the whole rig (the ``close`` free camera of :mod:`bench.app.render`); the
command prints how to move the camera and how to leave before the window opens, and a status
line (simulated time, real-time pace, residual) once per simulated second while it runs.

Without a display (neither DISPLAY nor WAYLAND_DISPLAY set) it refuses with one line, exit 2.
"""

from __future__ import annotations

import os
import time

import numpy as np

from bench.config import DT, Scenario
from bench.errors import ConfigError
from bench.rig import N_TRANSLATIONS, PLANTS

#: Viewer redraws per simulated second.
VIEW_FPS = 60
#: Simulated seconds between two status lines.
STATUS_EVERY = 1.0
#: What the user can do in the window (MuJoCo's passive viewer).
CONTROLS = ("viewer: left-drag rotates, right-drag moves, scroll zooms, double-click selects; "
            "close the window or press Ctrl-C here to stop the test (results are not written; "
            "`rtht run` writes them)")


class NoDisplay(ConfigError):
    """There is no display to open a window on."""

    def __init__(self) -> None:
        super().__init__("display", "no display (DISPLAY and WAYLAND_DISPLAY are unset); "
                                    "`rtht view` needs one - use `rtht render` for an offscreen video")


def has_display() -> bool:
    """True when an X11 or Wayland display is named in the environment."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def require_display() -> None:
    """Raise :class:`NoDisplay` (exit 2 in the CLI) when there is no display."""
    if not has_display():
        raise NoDisplay()


class _ViewerHook:
    """``on_step`` hook: pace to ``speed`` x real time, sync the viewer, draw the NS ghost."""

    def __init__(self, handle, scenario: Scenario, speed: float, printer=None) -> None:
        import mujoco

        from models.hexapod import hexapod_geometry

        self.handle = handle
        self.speed = speed
        self.every = max(1, round(1.0 / (VIEW_FPS * DT)))
        self.start = time.perf_counter()
        self.top = np.array(hexapod_geometry(scenario.hexapod).surface_centre, float)
        ns = scenario.ns
        self.half = np.array([ns.width / 2, ns.depth / 2, ns.height / 2])
        #: Bench anchors (n, 3) of the specimen's links in the table frame; their fixed anchors'
        #: sites in the rig are resolved on the first ghost (``fixed_sites``).
        self.anchors = np.array(scenario.links.anchors)
        self.scenario = scenario
        self.fixed_sites: np.ndarray | None = None
        self.mujoco = mujoco
        self.printer = printer
        self.status_every = max(1, round(STATUS_EVERY / DT))
        self.duration = scenario.run.duration

    def _ghost(self, plant, ns) -> None:
        from bench.app.render import GHOST_CORD_WIDTH, GHOST_RGBA
        from models.hexapod import rotation_xyz

        mj = self.mujoco
        scn = self.handle.user_scn
        rot = rotation_xyz(ns.q[3:])
        top = self.top + ns.q[:3]
        if self.fixed_sites is None:
            from bench.app.render import fixed_anchor_sites

            self.fixed_sites = fixed_anchor_sites(plant.model, self.scenario)
        fixed = plant.data.site_xpos[self.fixed_sites]
        scn.ngeom = 0
        mj.mjv_initGeom(scn.geoms[0], mj.mjtGeom.mjGEOM_BOX, self.half,
                        top + rot @ np.array([0.0, 0.0, -self.half[2]]), rot.reshape(9), GHOST_RGBA)
        for i, anchor in enumerate(self.anchors, start=1):
            geom = scn.geoms[i]
            mj.mjv_initGeom(geom, mj.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3),
                            np.eye(3).reshape(9), GHOST_RGBA)
            mj.mjv_connector(geom, mj.mjtGeom.mjGEOM_CAPSULE, GHOST_CORD_WIDTH, top + rot @ anchor,
                             fixed[i - 1])
        scn.ngeom = 1 + len(self.anchors)

    def __call__(self, k: int, plant, ns) -> None:
        if self.printer is not None and (k + 1) % self.status_every == 0:
            eps = plant.q - ns.q
            nt = N_TRANSLATIONS
            wall = time.perf_counter() - self.start
            self.printer(f"  t = {(k + 1) * DT:6.2f} / {self.duration:g} s, "
                         f"{(k + 1) * DT / wall if wall > 0 else 0.0:4.2f}x real time, "
                         f"|eps_q| {np.linalg.norm(eps[:nt]) * 1e3:.3f} mm, "
                         f"{np.linalg.norm(eps[nt:]) * 1e3:.3f} mrad (measured pose)")
        if (k + 1) % self.every:
            return
        if not self.handle.is_running():
            raise KeyboardInterrupt
        with self.handle.lock():
            self._ghost(plant, ns)
        self.handle.sync()
        ahead = (k + 1) * DT / self.speed - (time.perf_counter() - self.start)
        if ahead > 0:
            time.sleep(ahead)


def overview_camera(cam) -> None:
    """Point a viewer camera at the whole rig (the ``close`` free camera of bench.app.render)."""
    import mujoco

    from bench.app.render import FREE_CAMERAS

    lookat, distance, azimuth, elevation = FREE_CAMERAS["close"]
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation


def view(scenario: Scenario, speed: float = 1.0, printer=None) -> str:
    """Run ``scenario`` on the mujoco plant inside the passive viewer; return the run status.

    ``printer(line)`` (e.g. ``print``) receives the controls and a status line per simulated
    second."""
    require_display()
    if not PLANTS[scenario.run.plant].hexapod:
        raise ConfigError("run.plant", f"the viewer shows the mujoco plant; got {scenario.run.plant!r}"
                                       " (use `rtht render` for the ideal plant)")
    if not speed > 0:
        raise ConfigError("--speed", f"must be > 0, got {speed!r}")
    import mujoco.viewer

    from bench.loop.hybrid import make_plant, run_hybrid

    plant = make_plant(scenario)
    if printer is not None:
        printer(CONTROLS)
    with mujoco.viewer.launch_passive(plant.model, plant.data) as handle:
        with handle.lock():
            overview_camera(handle.cam)
        hook = _ViewerHook(handle, scenario, speed, printer)
        result = run_hybrid(scenario, plant=plant, on_step=hook)
        if printer is not None:
            printer(f"{result.status}; close the window to leave")
        while handle.is_running() and result.status == "completed":
            time.sleep(0.05)  # leave the last pose on screen until the window is closed
    return result.status
