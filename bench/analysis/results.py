"""A run directory on disk: writing it atomically, reloading it, and the end-of-run table.

Layout (docs/design.md §3): ``DIR/metrics.json`` (strict JSON: non-finite numbers become null)
and ``DIR/timeseries.npz`` (``t`` (T,), ``q_ns``, ``q_ps``, ``u_ps``, ``qd_ns``, ``qd_ps``
(T, 6), ``lam_ns``, ``lam_ps``, ``u_ns`` (T, 4), ``q_ref`` (T, 6) where present, plus any
extra series the loop logs, e.g. ``controller_time_us`` (T,)). SI units, radians.

Each file is written to a temporary file in the same directory, flushed to disk and moved
into place with :func:`os.replace`, so a reader sees the previous complete file or the new
complete file, never a half-written one; a run that is interrupted can write what it has.

>>> run = load("out/mujoco")            # doctest: +SKIP
>>> run.metrics["J2"]["overall"], run.arrays["q_ns"].shape
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from bench.config import CELL_NAMES, DOF_NAMES
from bench.errors import BenchError, ConfigError

METRICS_FILE = "metrics.json"
TIMESERIES_FILE = "timeseries.npz"
#: The series of docs/design.md §3, in the order they are written.
SERIES_KEYS = ("t", "q_ns", "q_ps", "u_ps", "qd_ns", "qd_ps", "lam_ns", "lam_ps", "u_ns", "q_ref")


class OutputExistsError(ConfigError):
    """The output directory of a run already holds files and ``--force`` was not given."""

    def __init__(self, path: Path) -> None:
        super().__init__("--out", f"output directory {str(path)!r} exists and is not empty; "
                                  "choose another --out or use --force to overwrite it")
        self.path = path


class ResultsNotFound(BenchError):
    """A directory holds no run results (no metrics.json)."""


class ResultsCorrupt(BenchError):
    """A run directory's files are unreadable, malformed, or from two different runs."""


@dataclass(frozen=True)
class RunResult:
    """A reloaded run: its directory, metrics.json, the series and the scenario.

    ``arrays`` maps series names to arrays (``t`` (T,), ``q_ns`` (T, 6), ...); it is empty
    when the run left no ``timeseries.npz``. ``scenario`` is ``metrics["scenario"]``.
    """

    path: Path
    metrics: dict[str, Any]
    arrays: dict[str, np.ndarray] = field(default_factory=dict)
    scenario: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str | None:
        """"completed" or "aborted: <reason>" (None if the run recorded none)."""
        return self.metrics.get("status")

    def __getitem__(self, key: str) -> np.ndarray:
        return self.arrays[key]


def to_json_data(value: Any) -> Any:
    """Plain JSON data for ``value``: numpy scalars/arrays unwrapped, tuples as lists,
    non-finite floats as None, paths as strings, dict keys as strings."""
    if isinstance(value, Mapping):
        return {str(k): to_json_data(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json_data(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_json_data(value.tolist())
    if isinstance(value, np.generic):
        return to_json_data(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def _replace_atomically(path: Path, write) -> None:
    """Write through ``write(binary_file)`` into a temp file beside ``path``, then rename."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp makes 0600; results are meant to be shared
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def write_metrics(out_dir: str | os.PathLike, metrics: Mapping[str, Any]) -> Path:
    """Write ``DIR/metrics.json`` atomically as strict JSON; return its path."""
    path = Path(out_dir) / METRICS_FILE
    text = json.dumps(to_json_data(metrics), indent=2, allow_nan=False) + "\n"
    _replace_atomically(path, lambda handle: handle.write(text.encode("utf-8")))
    return path


def write_series(out_dir: str | os.PathLike, series: Mapping[str, np.ndarray]) -> Path:
    """Write ``DIR/timeseries.npz`` atomically (None entries skipped); return its path."""
    path = Path(out_dir) / TIMESERIES_FILE
    ordered = [k for k in SERIES_KEYS if k in series] + sorted(k for k in series
                                                               if k not in SERIES_KEYS)
    arrays = {k: np.asarray(series[k]) for k in ordered if series[k] is not None}
    _replace_atomically(path, lambda handle: np.savez(handle, **arrays))
    return path


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_run(out_dir: str | os.PathLike, metrics: Mapping[str, Any],
              series: Mapping[str, np.ndarray]) -> Path:
    """Write the series, then the metrics, of a run into ``out_dir`` (created if needed).

    The metrics go last so that a metrics.json on disk always has its series beside it, and
    they name the series file by its SHA-256 (``"files"``), so that :func:`load` can tell a
    metrics.json from the series of another run.
    """
    path = Path(out_dir)
    path.mkdir(parents=True, exist_ok=True)
    series_path = write_series(path, series)
    files = {TIMESERIES_FILE: {"sha256": _sha256(series_path),
                               "bytes": series_path.stat().st_size}}
    write_metrics(path, {**metrics, "files": files})
    return path


def load(out_dir: str | os.PathLike) -> RunResult:
    """Reload a run directory written by :func:`write_run`.

    Raises :class:`ResultsNotFound` without a metrics.json and :class:`ResultsCorrupt` (one
    line naming the file) for an unreadable or malformed file, or a timeseries.npz that is
    not the one the metrics were written with (parts of two runs are never returned).
    """
    path = Path(out_dir)
    metrics_path = path / METRICS_FILE
    if not metrics_path.is_file():
        raise ResultsNotFound(f"{str(path)!r} holds no run results (no {METRICS_FILE})")
    try:
        # Strict JSON, as write_metrics writes it: NaN and Infinity literals are corruption.
        metrics = json.loads(metrics_path.read_text(encoding="utf-8"),
                             parse_constant=_no_constant)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ResultsCorrupt(f"{metrics_path}: not a readable JSON file "
                             f"({type(exc).__name__}: {exc})".splitlines()[0][:300]) from None
    except RecursionError:
        raise ResultsCorrupt(f"{metrics_path}: not a readable JSON file (nested too deep)"
                             ) from None
    if not isinstance(metrics, dict) or not isinstance(metrics.get("status"), str):
        raise ResultsCorrupt(f"{metrics_path}: not the metrics of a run (no status)")
    scenario = metrics.get("scenario") or {}
    if not isinstance(scenario, dict):
        raise ResultsCorrupt(f"{metrics_path}: 'scenario' is not a table")
    arrays: dict[str, np.ndarray] = {}
    series_path = path / TIMESERIES_FILE
    files = metrics.pop("files", None)  # bookkeeping of write_run, not a metric
    expected = files.get(TIMESERIES_FILE) if isinstance(files, dict) else None
    if expected is not None and not series_path.is_file():
        raise ResultsCorrupt(f"{path}: {METRICS_FILE} names a {TIMESERIES_FILE} that is missing")
    if series_path.is_file():
        if isinstance(expected, dict) and expected.get("sha256") != _sha256(series_path):
            raise ResultsCorrupt(f"{path}: {TIMESERIES_FILE} is not the one {METRICS_FILE} was "
                                 "written with (a mixed or damaged run folder)")
        try:
            with np.load(series_path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except Exception as exc:  # zipfile, numpy format and OS errors alike
            raise ResultsCorrupt(f"{series_path}: not a readable series file "
                                 f"({type(exc).__name__}: {exc})".splitlines()[0]) from None
        if "t" in arrays:
            rows = len(arrays["t"])
            for key in SERIES_KEYS:
                if key in arrays and (arrays[key].ndim == 0 or len(arrays[key]) != rows):
                    raise ResultsCorrupt(f"{series_path}: series {key!r} has "
                                         f"{arrays[key].shape} rows, 't' has {rows}")
    return RunResult(path=path, metrics=metrics, arrays=arrays, scenario=scenario)


def _no_constant(name: str) -> None:
    raise ValueError(f"{name} is not strict JSON (metrics.json is written with null for it)")


def prepare_out_dir(path: str | os.PathLike, force: bool = False) -> Path:
    """Create the run directory ``path``; refuse an existing non-empty one unless ``force``.

    With ``force`` nothing is deleted: the run's files are replaced as they are written.
    Raises :class:`OutputExistsError` (a ConfigError, key "--out") on refusal.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ConfigError("--out", f"{str(out)!r} exists and is not a directory")
    if out.is_dir() and not force and any(out.iterdir()):
        raise OutputExistsError(out)
    out.mkdir(parents=True, exist_ok=True)
    return out


def _cell(value: Any, digits: int) -> str:
    if value is None:
        return "-"
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        return str(int(value))
    value = float(value)
    if abs(value) >= 1e5:  # keep the 9-character columns apart (e.g. J2 of a run before the pulse)
        return f"{value:.2e}"
    if value != 0 and abs(value) < 10.0 ** (1 - digits):
        # Significant digits, not zeros: J2 of the ideal run is 1.63e-04 %, not 0.000.
        return f"{value:.{max(digits - 1, 1)}e}"
    return f"{value:.{digits}f}"


def _rows(metrics: Mapping[str, Any], names: tuple[str, ...],
          rows: tuple[tuple[str, str, int], ...]) -> list[str]:
    columns = (*names, "overall")
    label_width = max(len(label) for _, label, _ in rows)
    lines = [" " * label_width + "".join(f"{c:>9}" for c in columns)]
    for key, label, digits in rows:
        values = metrics.get(key) or {}
        lines.append(f"{label:<{label_width}}" + "".join(
            f"{_cell(values.get(c), digits):>9}" for c in columns))
    return lines


#: Display scale of the SI reference errors: m -> mm for x, y, z; rad -> mrad for rotations.
MILLI = 1e3


def _milli(values: Mapping[str, Any] | None) -> dict[str, Any]:
    return {k: (None if v is None else MILLI * float(v)) for k, v in (values or {}).items()}


def format_metrics_table(metrics: Mapping[str, Any]) -> str:
    """A text table of J1, J2 (measured and true pose) and the reference error per DOF, J3
    per load cell, timing; the signals each index uses are named below it."""
    lines = []
    if "status" in metrics:
        lines.append(f"status: {metrics['status']}")
    scaled = {**metrics, "_rms": _milli(metrics.get("reference_error_rms")),
              "_peak": _milli(metrics.get("reference_error_peak"))}
    lines += _rows(scaled, DOF_NAMES, (("J1", "J1 [steps]", 0), ("J2", "J2 [%]", 3),
                                       ("J2_true", "J2 true pose [%]", 3),
                                       ("reference_error", "ref. error [%]", 3),
                                       ("_rms", "ref. RMS [mm|mrad]", 3),
                                       ("_peak", "ref. peak [mm|mrad]", 3)))
    # One row per load cell of the run's specimen (the keys of J3), the paper's four by default.
    cells = tuple(k for k in (metrics.get("J3") or {}) if k != "overall") or CELL_NAMES
    lines += _rows(metrics, cells, (("J3", "J3 [%]", 3), ("J3_dynamic", "J3 dynamic [%]", 3)))
    rms, peak = scaled["_rms"], scaled["_peak"]
    if rms:
        lines.append("ref. error RMS / peak: translation "
                     f"{_cell(rms.get('translation'), 3)} / {_cell(peak.get('translation'), 3)} mm,"
                     f" rotation {_cell(rms.get('rotation'), 3)} / "
                     f"{_cell(peak.get('rotation'), 3)} mrad (x, y, z in mm; roll, pitch, yaw "
                     "in mrad)")
    if "signals" in metrics:
        lines.append("signals: J1, J2, J3 on the measured q_ps, lam_ps (noisy, filtered); "
                     "J2 true pose on q_ps_true; ref. on the monolithic truth q_ref")
    for index, reasons in (metrics.get("null_reasons") or {}).items():
        if index in ("reference_error", "J2_true") and reasons:
            channels = ", ".join(reasons)
            lines.append(f"{index} null ({channels}): {next(iter(reasons.values()))}")
    timing = metrics.get("controller_time_us")
    if timing:
        text = ", ".join(f"{k} {_cell(timing.get(k), 1)}" for k in ("median", "p99", "max"))
        misses = metrics.get("deadline_misses")
        lines.append(f"controller time [us]: {text}"
                     + (f"; deadline misses {misses}" if misses is not None else ""))
    if metrics.get("wall_s") is not None:
        factor = metrics.get("realtime_factor")
        lines.append(f"loop wall time {float(metrics['wall_s']):.1f} s"
                     + (f", {float(factor):.1f}x real time" if factor is not None else ""))
    return "\n".join(lines)
