"""The monolithic truth of a hybrid run: which simulation it is (bench.rig.PLANTS), its cache
shared between the runs of a sweep, and its simulation in a forked child beside the loop."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from bench import plants
from bench.app.processes import ForkedCall
from bench.config import Scenario
from bench.rig import MONOLITHIC_PLANTS, PLANTS

#: Plants that are monolithic simulations, not hybrid tests (bench.rig.PLANTS).
MONOLITHIC = MONOLITHIC_PLANTS


def truth_of(scenario: Scenario, steps: int | None = None) -> dict[str, np.ndarray] | None:
    """The monolithic truth of a hybrid plant (its ``truth`` kind in bench.rig.PLANTS: the
    reference for the ideal plant, the twin for the mujoco plant), or None."""
    kind = PLANTS[scenario.run.plant]
    if not kind.hybrid or kind.truth is None:
        return None
    return plants.simulate(scenario, kind.truth, steps)


def truth_key(scenario: Scenario) -> str:
    """A name for the monolithic truth of ``scenario``: a hash of what the truth depends on
    (the plant, the NS and its load, the specimen's links and the cords, the duration and
    the seed), not of the coordinator, transfer system or sensors."""
    data = scenario.to_dict()
    inputs = {"plant": scenario.run.plant, "ns": data["ns"], "cords": data["cords"],
              "specimen": data["specimen"], "steps": scenario.steps, "seed": scenario.run.seed}
    text = json.dumps(inputs, sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:24]


def truth_file(scenario: Scenario, cache_dir: str | os.PathLike) -> Path:
    """Where :func:`cached_truth` keeps the truth of ``scenario`` in ``cache_dir``."""
    return Path(cache_dir) / f"{truth_key(scenario)}.npz"


def cached_truth(scenario: Scenario,
                 cache_dir: str | os.PathLike | None) -> dict[str, np.ndarray] | None:
    """:func:`truth_of`, read from ``cache_dir/<truth_key>.npz`` when an earlier case of the
    same plant wrote it (written atomically otherwise); no cache when ``cache_dir`` is None.

    The cache is only valid for one version of the code: a sweep makes a fresh one per run.
    """
    if cache_dir is None:
        return truth_of(scenario)
    path = truth_file(scenario, cache_dir)
    if path.is_file():
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    truth = truth_of(scenario)
    if truth is not None:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            np.savez(handle, **{k: np.asarray(v) for k, v in truth.items()})
        os.replace(tmp, path)
    return truth


def truth_name(scenario: Scenario) -> str:
    return str(PLANTS[scenario.run.plant].truth)


class TruthJob(ForkedCall):
    """The monolithic truth (:func:`cached_truth`) simulated in a forked child process
    (:class:`bench.app.processes.ForkedCall`) while the parent runs the loop."""

    @classmethod
    def start(cls, scenario: Scenario,
              truth_cache: str | os.PathLike | None) -> "TruthJob | None":
        """Fork the child; None when there is nothing to simulate (no truth for this plant,
        or a cached one: :func:`cached_truth` reads it after the loop)."""
        if not PLANTS[scenario.run.plant].hybrid:
            return None
        if truth_cache is not None and truth_file(scenario, truth_cache).is_file():
            return None
        return super().start(cached_truth, (scenario, truth_cache), "truth")
