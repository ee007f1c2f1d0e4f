"""Regenerate the README's run figures from the current code, in one go.

    python scripts/make_figures.py                 # into runs/figures/ (the checkout stays clean)
    python scripts/make_figures.py --out docs      # maintainers: rewrite the README's figures
    python scripts/make_figures.py --smoke         # 3 s runs into a temporary folder

- ``mujoco-coordinates.png``, ``mujoco-hysteresis.png``: ``coordinates.png`` and
  ``hysteresis.png`` of the default run (``rtht run``);
- ``ideal-coordinates.png``: ``coordinates.png`` of ``rtht run ideal``;
- ``video-frame.png``: the frame at t = 2.67 s of ``rtht render`` (the default scenario,
  640 x 480, the ghost exaggerated 20 times).

``--smoke`` runs every step on a 3 s run into a temporary folder (what the tests run). The
page's two other figures: ``docs/adaptation.png`` is ``python scripts/adaptation_plot.py --out
docs``, and ``docs/league.png`` is the ``summary.png`` of ``rtht sweep coordinators``.
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path

from bench import scenarios
from bench.app import render, runner
from bench.config import DT

DOCS = Path(__file__).resolve().parents[1] / "docs"
#: Where the figures go without ``--out``: a run folder, never the tracked docs/.
DEFAULT_OUT = Path("runs") / "figures"
#: Simulated time of the video frame, s (just after the pulse's peak at 2 s, eq. (5)).
FRAME_TIME = 2.67
#: Ghost exaggeration of the video frame (the residual is a few mm; see bench/app/render.py).
FRAME_EXAGGERATE = 20.0


def run_figures(name: str, out: Path, work: Path, overrides: list[str]) -> dict:
    """Run ``name`` into ``work/name`` and copy its coordinate (and hysteresis) figures."""
    metrics = runner.execute(scenarios.load(name, overrides), work / name)
    shutil.copy(work / name / "coordinates.png", out / f"{name}-coordinates.png")
    if (work / name / "hysteresis.png").is_file() and name == "mujoco":
        shutil.copy(work / name / "hysteresis.png", out / f"{name}-hysteresis.png")
    return metrics


def video_frame(out: Path, overrides: list[str], frame_time: float) -> Path:
    """The frame of ``rtht render`` nearest ``frame_time`` as ``out/video-frame.png``."""
    import imageio.v2 as imageio

    from bench.loop.hybrid import run_hybrid

    scenario = scenarios.load("mujoco", overrides)
    recorder = render.FrameRecorder(scenario, render.DEFAULT_FPS)
    run_hybrid(scenario, on_step=recorder)
    index = min(int(round(frame_time * render.DEFAULT_FPS)), recorder.frames.count - 1)
    with render.VideoRenderer(scenario, recorder.frames, exaggerate=FRAME_EXAGGERATE) as view:
        image = view.frame(index).copy()
    path = out / "video-frame.png"
    imageio.imwrite(path, image)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT,
                        help=f"where the figures go (default: {DEFAULT_OUT}; 'docs' rewrites "
                             "the README's figures)")
    parser.add_argument("--smoke", action="store_true",
                        help="3 s runs into a temporary folder; docs/ is not touched")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="rtht-figures-") as tmp:
        work = Path(tmp)
        out = work / "figures" if args.smoke else args.out
        out.mkdir(parents=True, exist_ok=True)
        short = ["run.duration=3"] if args.smoke else []
        for name in ("mujoco", "ideal"):
            metrics = run_figures(name, out, work, short)
            print(f"{name}: {metrics['status']}, J2 {metrics['J2']['overall']:.3g} %")
        frame_time = min(FRAME_TIME, 3.0 - DT) if args.smoke else FRAME_TIME
        print(f"wrote {video_frame(out, short, frame_time)}")
        written = sorted(p.name for p in out.glob("*.png"))
        print(f"figures in {out}: {', '.join(written)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
