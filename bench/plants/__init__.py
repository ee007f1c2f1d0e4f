"""The plants: what stands in for the physical substructure and transfer system of a hybrid
test (``ideal``, ``mujoco``), and the monolithic simulations that are its truth (``twin``,
``reference``, ``reference-linear``). Which kinds exist, and what builds each, is one table,
:data:`bench.rig.PLANTS`; :func:`make` and :func:`simulate` build from it.
"""

from __future__ import annotations

import importlib
from typing import Any

from bench.rig import PLANTS


def _target(path: str) -> Any:
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def make(scenario) -> Any:
    """The hybrid plant (bench.plants.base.Plant) of ``scenario.run.plant``."""
    kind = PLANTS[scenario.run.plant]
    if not kind.hybrid:
        raise ValueError(f"run.plant {kind.name!r} is a monolithic simulation, not a "
                         "hybrid-test plant")
    return _target(kind.builder)(scenario)


def simulate(scenario, plant: str | None = None, steps: int | None = None) -> dict:
    """The monolithic simulation of plant kind ``plant`` (default ``scenario.run.plant``) for
    ``scenario``: ``t`` (T,), ``q``, ``qd`` (T, 6), ``lam`` (T, n_links) as its builder returns
    them (the twin's lam is the tension, the reference's the NS interface force)."""
    kind = PLANTS[plant or scenario.run.plant]
    if kind.hybrid:
        raise ValueError(f"run.plant {kind.name!r} is a hybrid-test plant, not a simulation")
    options = dict(kind.options)
    if steps is not None:
        options["steps"] = steps
    return _target(kind.builder)(scenario, **options)
