"""A user's load history file (``ns.load_kind = "file"``): read and validated.

A leaf module so that :mod:`bench.config` can check the file before anything runs, and
:mod:`bench.ns.loads` tabulate it, without the configuration importing the NS layer. The
format is that of bench/ns/loads.py's docstring: a CSV (columns t [s], f_x [N], f_y [N], an
optional header line, ``#`` comments) or an npz (arrays ``t`` (T,) and ``force`` (T, 2)).
"""

from __future__ import annotations

import math
import zipfile
from pathlib import Path

import numpy as np

from bench import limits
from bench.errors import ConfigError

#: The configuration key every error names.
KEY_FILE = "ns.load_file"


def read_history(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(t (T,), force (T, 2)) of a load file; ConfigError naming ``ns.load_file`` if invalid.

    Sizes are checked before anything is allocated: a CSV file, and each array of an npz
    (from the zip header's uncompressed size and the .npy header's shape), of at most
    :data:`bench.limits.MAX_LOAD_BYTES`; a .npy file named .npz, an empty file or a zip that
    is not an npz are named as such.
    """
    file = Path(path).expanduser()
    if not str(path):
        raise ConfigError(KEY_FILE, "is required when ns.load_kind = \"file\"")
    if not file.is_file():
        raise ConfigError(KEY_FILE, f"load file {str(path)!r} does not exist")
    suffix = file.suffix.lower()
    try:
        if suffix == ".npz":
            t, force = _read_npz(file, str(path))
        elif suffix == ".csv":
            size = file.stat().st_size
            if size > limits.MAX_LOAD_BYTES:
                raise ConfigError(KEY_FILE, f"{str(path)!r} is {size} bytes; at most "
                                            f"{limits.MAX_LOAD_BYTES} are read")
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
    except Exception as exc:  # noqa: BLE001 - zipfile, numpy format, OS and memory errors alike
        text = str(exc).splitlines()[0] if str(exc).strip() else ""
        detail = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
        raise ConfigError(KEY_FILE, f"cannot read {str(path)!r}: {detail[:200]}") from None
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


#: The first bytes of a .npy file, and of a zip archive (an npz is one).
NPY_MAGIC = b"\x93NUMPY"
ZIP_MAGIC = b"PK\x03\x04"


def _read_npz(file: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``t`` and ``force`` of an npz, each checked from its headers before it is read."""
    with open(file, "rb") as handle:
        head = handle.read(len(NPY_MAGIC))
    if not head:
        raise ConfigError(KEY_FILE, f"{name!r} is empty (an npz needs t (T,) and force (T, 2))")
    if head.startswith(NPY_MAGIC):
        raise ConfigError(KEY_FILE, f"{name!r} is a single .npy array, not an npz archive "
                                    "(np.savez(file, t=t, force=force) writes one)")
    if not head.startswith(ZIP_MAGIC[:len(head)]) or not zipfile.is_zipfile(file):
        raise ConfigError(KEY_FILE, f"{name!r} is not an npz archive (not a zip file)")
    members = []
    with zipfile.ZipFile(file) as archive:
        for key in ("t", "force"):  # every header checked before any data is read
            try:
                info = archive.getinfo(f"{key}.npy")
            except KeyError:
                raise ConfigError(KEY_FILE, f"{name!r} has no array {key!r} (an npz needs t (T,) "
                                            "and force (T, 2))") from None
            if info.file_size > limits.MAX_LOAD_BYTES:  # the zip header's uncompressed size
                raise ConfigError(KEY_FILE, f"{name!r}: array {key!r} inflates to "
                                            f"{info.file_size} bytes; at most "
                                            f"{limits.MAX_LOAD_BYTES} are read")
            with archive.open(info) as member:
                version = np.lib.format.read_magic(member)
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                               else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(member)
            if dtype.hasobject or dtype.kind not in "biuf":
                raise ConfigError(KEY_FILE, f"{name!r}: array {key!r} holds {dtype}, not numbers")
            count = math.prod(shape)
            if count * dtype.itemsize > info.file_size:  # the header claims more than is there
                raise ConfigError(KEY_FILE, f"{name!r}: array {key!r} claims shape {shape} but "
                                            f"holds at most {info.file_size} bytes")
            members.append(info)
        out = []
        for info in members:
            with archive.open(info) as member:
                out.append(np.asarray(np.lib.format.read_array(member, allow_pickle=False),
                                      dtype=float))
    return out[0], out[1]


def _numeric_line(line: str) -> bool:
    try:
        [float(v) for v in line.split(",")]
    except ValueError:
        return False
    return True
