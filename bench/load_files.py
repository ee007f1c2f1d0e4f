"""A user's load history file (``ns.load_kind = "file"``): read and validated.

A leaf module so that :mod:`bench.config` can check the file before anything runs, and
:mod:`bench.ns.loads` tabulate it, without the configuration importing the NS layer. The
format is that of bench/ns/loads.py's docstring: a CSV (columns t [s], f_x [N], f_y [N], an
optional header line, ``#`` comments) or an npz (arrays ``t`` (T,) and ``force`` (T, 2)).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from bench.errors import ConfigError

#: The configuration key every error names.
KEY_FILE = "ns.load_file"


def read_history(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(t (T,), force (T, 2)) of a load file; ConfigError naming ``ns.load_file`` if invalid."""
    file = Path(path).expanduser()
    if not str(path):
        raise ConfigError(KEY_FILE, "is required when ns.load_kind = \"file\"")
    if not file.is_file():
        raise ConfigError(KEY_FILE, f"load file {str(path)!r} does not exist")
    suffix = file.suffix.lower()
    try:
        if suffix == ".npz":
            with np.load(file, allow_pickle=False) as data:
                missing = [k for k in ("t", "force") if k not in data.files]
                if missing:
                    raise ConfigError(KEY_FILE, f"{str(path)!r} has no array {missing[0]!r} "
                                                "(an npz needs t (T,) and force (T, 2))")
                t = np.asarray(data["t"], dtype=float)
                force = np.asarray(data["force"], dtype=float)
        elif suffix == ".csv":
            lines = [ln for ln in file.read_text(encoding="utf-8").splitlines()
                     if ln.strip() and not ln.lstrip().startswith("#")]
            if lines and not _numeric_line(lines[0]):
                lines = lines[1:]  # a header
            rows = [[float(v) for v in ln.split(",")] for ln in lines]
            widths = {len(r) for r in rows}
            if widths != {3}:
                raise ConfigError(KEY_FILE, f"{str(path)!r} must have 3 columns (t, f_x, f_y) "
                                            f"on every line, got {sorted(widths)}")
            table = np.array(rows, dtype=float)
            t, force = table[:, 0], table[:, 1:]
        else:
            raise ConfigError(KEY_FILE, f"{str(path)!r} must be a .csv or .npz file")
    except ConfigError:
        raise
    except (OSError, ValueError, UnicodeDecodeError, zipfile.BadZipFile) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(KEY_FILE, f"cannot read {str(path)!r}: {detail}") from None
    if t.ndim != 1 or force.ndim != 2 or force.shape != (len(t), 2):
        raise ConfigError(KEY_FILE, f"{str(path)!r}: t must have shape (T,) and force (T, 2), "
                                    f"got {t.shape} and {force.shape}")
    if len(t) < 2:
        raise ConfigError(KEY_FILE, f"{str(path)!r} needs at least 2 samples, got {len(t)}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(force))):
        raise ConfigError(KEY_FILE, f"{str(path)!r} holds NaN or infinite values")
    if not np.all(np.diff(t) > 0):
        raise ConfigError(KEY_FILE, f"{str(path)!r}: time must be strictly increasing")
    return t, force


def _numeric_line(line: str) -> bool:
    try:
        [float(v) for v in line.split(",")]
    except ValueError:
        return False
    return True
