"""Regenerate tests/data/mujoco_plant_golden.npz: open-loop runs of the mujoco plant.

Each case drives a fresh :class:`bench.plants.mujoco_plant.MujocoPlant` for ``--duration``
seconds with the multi-sine command of :func:`command` and records, after every step, the
measurement ``q``, ``qd``, ``lam`` and the truth ``q_true``, ``lam_true``. The file keeps,
per case and array, the SHA-256 of the whole (steps, width) float64 array (bit-for-bit
identity) and every ``DECIMATE``-th row (to see where a mismatch starts), plus the MuJoCo
and numpy versions it was made with (another MuJoCo may differ in the last bits).

tests/test_mujoco_plant.py compares the current plant against it. Regenerate only when a
change of the plant's numbers is intended, and say why in the commit.
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path

import numpy as np

#: Cases: name -> scenario overrides of the builtin ``mujoco`` scenario.
CASES = {
    "default": [],
    "hysteretic_plate_unfiltered": ["cords.law=hysteretic", "cords.damping=20.0",
                                    "hexapod.pose_from=plate", "sensors.filter=false"],
}
#: Recorded arrays, attributes of the plant after each step.
ARRAYS = ("q", "qd", "lam", "q_true", "lam_true")
#: Rows kept in full (every DECIMATE-th step).
DECIMATE = 64
DEFAULT_DURATION = 1.0
OUT = Path(__file__).resolve().parents[1] / "tests" / "data" / "mujoco_plant_golden.npz"


def command(steps: int, seed: int = 0) -> np.ndarray:
    """(steps, 6) multi-sine command: 2 cm / 1 deg peaks per DOF, faded in over 0.25 s."""
    from bench.config import DT

    t = np.arange(steps) * DT
    rng = np.random.default_rng(seed)
    amplitude = np.array([0.02, 0.02, 0.02, np.radians(1), np.radians(1), np.radians(1)])
    u = np.zeros((steps, 6))
    for i in range(6):
        phases = rng.uniform(0.0, 2.0 * np.pi, 3)
        s = sum(np.sin(2.0 * np.pi * f * t + p) for f, p in zip((0.7, 2.3, 5.1), phases))
        u[:, i] = amplitude[i] * s / np.max(np.abs(s))
    return u * np.minimum(t / 0.25, 1.0)[:, None]


def record(overrides: list[str], duration: float) -> dict[str, np.ndarray]:
    """Run one case; (steps, width) arrays by name."""
    from bench.plants.mujoco_plant import MujocoPlant
    from bench.scenarios import load

    scenario = load("mujoco", overrides)
    plant = MujocoPlant(scenario)
    steps = round(duration * 2048)
    u = command(steps)
    out = {name: np.empty((steps, np.size(getattr(plant, name)))) for name in ARRAYS}
    for k in range(steps):
        plant.step(u[k])
        for name in ARRAYS:
            out[name][k] = getattr(plant, name)
    return out


def digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a, dtype=np.float64).tobytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION, help="s per case")
    parser.add_argument("--smoke", action="store_true", help="0.05 s per case, write nothing")
    args = parser.parse_args(argv)
    import mujoco

    duration = 0.05 if args.smoke else args.duration
    data = {"mujoco_version": np.array(mujoco.__version__),
            "numpy_version": np.array(np.__version__), "duration": np.array(duration)}
    for case, overrides in CASES.items():
        for name, a in record(overrides, duration).items():
            data[f"{case}/{name}/sha256"] = np.array(digest(a))
            data[f"{case}/{name}/rows"] = a[::DECIMATE]
    if args.smoke:
        print(f"recorded {len(CASES)} cases of {duration:g} s (not written)")
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out, **data)
    print(f"wrote {args.out} ({len(CASES)} cases of {duration:g} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
