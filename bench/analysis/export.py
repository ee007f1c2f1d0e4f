"""A run's time series in other formats, beside ``timeseries.npz``: CSV and MATLAB ``.mat``.

``rtht run --export csv,mat`` (or :func:`export_series` from Python) writes, from the same
arrays as ``timeseries.npz`` (SI units, radians; docs/design.md §3):

- ``timeseries.csv``: one row per control step, a header row naming every column: ``t`` (s),
  then each series of T rows, one column per component: ``q_ns_x`` ... ``q_ns_yaw`` for the
  (T, 6) poses, ``lam_ps_1`` ... for the (T, n) cord forces, the name alone for a (T,) series;
  series that are not one row per step (a coordinator's summary arrays) are left out;
- ``timeseries.mat``: every array of the npz under its own name (``scipy.io.savemat``, MATLAB
  5 format, compressed), so ``load('timeseries.mat')`` in MATLAB or Octave gives ``t``,
  ``q_ns`` (T x 6), ...
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from bench.config import DOF_NAMES
from bench.errors import ConfigError

#: Formats and the file each writes.
FORMATS = {"csv": "timeseries.csv", "mat": "timeseries.mat"}


def parse_formats(text: str) -> tuple[str, ...]:
    """``"mat,csv"`` -> ("mat", "csv"); ConfigError ("--export") naming an unknown format."""
    formats = tuple(dict.fromkeys(f.strip().lower() for f in text.split(",") if f.strip()))
    unknown = [f for f in formats if f not in FORMATS]
    if unknown or not formats:
        raise ConfigError("--export", f"unknown format {', '.join(unknown) or repr(text)}; "
                                      f"known: {', '.join(FORMATS)} (comma-separated)")
    return formats


def columns(arrays: Mapping[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    """(header, (T, C) table) of every series with one row per entry of ``arrays["t"]``."""
    t = np.asarray(arrays["t"])
    names, parts = ["t"], [t.reshape(-1, 1).astype(np.float64)]
    for key, value in arrays.items():
        value = np.asarray(value)
        if key == "t" or value.ndim == 0 or value.shape[0] != t.shape[0] or value.ndim > 2:
            continue
        if value.dtype.kind not in "fiub":
            continue
        if value.ndim == 1:
            names.append(key)
            parts.append(value.reshape(-1, 1).astype(np.float64))
            continue
        width = value.shape[1]
        labels = DOF_NAMES if width == len(DOF_NAMES) else [str(i + 1) for i in range(width)]
        names += [f"{key}_{label}" for label in labels]
        parts.append(value.astype(np.float64))
    return names, np.hstack(parts)


def write_csv(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> Path:
    names, table = columns(arrays)
    path = Path(path)
    np.savetxt(path, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return path


def write_mat(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> Path:
    from scipy.io import savemat

    path = Path(path)
    savemat(path, {key: np.asarray(value) for key, value in arrays.items()},
            do_compression=True, oned_as="column")
    return path


def export_series(run_dir: str | os.PathLike, formats: Iterable[str]) -> list[Path]:
    """Write ``run_dir/timeseries.npz`` again in each of ``formats`` (:data:`FORMATS`);
    return the paths written."""
    run_dir = Path(run_dir)
    with np.load(run_dir / "timeseries.npz", allow_pickle=False) as data:
        arrays = {key: data[key] for key in data.files}
    writers = {"csv": write_csv, "mat": write_mat}
    return [writers[f](run_dir / FORMATS[f], arrays) for f in formats]
