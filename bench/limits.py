"""Limits on what the bench accepts as input, each with its reason; checked before anything runs.

Every limit here turns an input that would crash, hang or exhaust memory later into a
ConfigError (exit 2, one line naming the field or file) up front:

=======================  ==========================================================  ========
limit                    reason                                                       value
=======================  ==========================================================  ========
MAX_INT_DIGITS           an integer field is used as a numpy int64 / float64 (array   15
                         sizes, step counts); 15 digits are exact in both, and Python
                         refuses to even parse integers of more than 4300 digits
MAX_FLOAT                the magnitude of any float field: beyond it products and     1e15
                         squares of SI quantities (k x^2, m g l) overflow or lose
                         every digit of the default-sized terms they are added to
MAX_BASE_DEPTH           ``base =`` chains of scenario files (each level one more     16
                         file read; a longer chain is a mistake, a loop or an attack)
MAX_FILE_BYTES           scenario and sweep files are small TOML texts; only regular  1 MiB
                         files are read (never /dev/zero, a FIFO or a socket)
MAX_SWEEP_CASES          cases of one sweep before ``--allow-large`` is needed (each  1000
                         case is a whole run; a 1e9-case grid is never enumerated)
MAX_LOG_BYTES            estimated size of a run's logs in memory and in              512 MiB
                         timeseries.npz before ``--allow-large`` is needed (a 3600 s
                         run logs about 4 GB)
MAX_STEP_COST_S          estimated controller cost per control step before            10 ms
                         ``--allow-large`` is needed (a 10 s run would then take at
                         least 3.4 min; the period is 0.49 ms)
MAX_FILTER_ORDER         order of the conditioning filter (cheb2ord); beyond it the   16
                         filter's group delay is many control periods and the
                         second-order sections lose precision
MAX_LOAD_BYTES           a load history file (``ns.load_kind = "file"``): a CSV on    64 MiB
                         disk, each array of an npz once inflated (checked from the
                         zip and .npy headers before reading: no zip bomb or header
                         claiming 1e12 samples is allocated); 64 MiB is 2.8 M
                         samples, 23 min at the DT/2 the load is tabulated at
MAX_PULSE_EVALUATIONS    pulse evaluations of a ``pulse_train`` load table (pulses    1e9
                         that reach the run x table points; about 10 s): only the
                         pulses within PULSE_REACH widths of the run are evaluated,
                         so a huge ``ns.load_count`` costs nothing, a tiny
                         ``ns.load_period`` with many pulses in the run is refused
PLUGIN_STEP_BUDGET       ``controller.plugin_step_budget`` (its default): wall-clock  1 s
                         seconds one step() of a plug-in coordinator may take before
                         the run aborts (2048 control periods; a plug-in that hangs
                         must not hang the bench or a sweep)
=======================  ==========================================================  ========
"""

from __future__ import annotations

import math
import os
import resource
import stat
from pathlib import Path

from bench.errors import ConfigError

MAX_INT_DIGITS = 15
MAX_INT = 10 ** MAX_INT_DIGITS - 1
MAX_FLOAT = 1.0e15
MAX_BASE_DEPTH = 16
MAX_FILE_BYTES = 1 << 20
MAX_SWEEP_CASES = 1000
MAX_LOG_BYTES = 512 << 20
MAX_STEP_COST_S = 0.010
MAX_FILTER_ORDER = 16
MAX_LOAD_BYTES = 64 << 20
PLUGIN_STEP_BUDGET = 1.0
MAX_PULSE_EVALUATIONS = 1e9
#: Pulse widths beyond which exp(-x^2 / 2) is exactly 0.0 in float64 (x^2 / 2 > 745.2, below
#: the smallest subnormal): a pulse farther than this from the run adds nothing to its load.
PULSE_REACH = 39.0
#: Dense floating-point rate the horizon cost estimate assumes, flop/s (assumed: one core).
FLOPS = 1.0e9
#: Logged float64 columns per control step of a hybrid run (RunLog, q_ref, elongation, the
#: energy monitor, coordinator series; counted from bench/loop/hybrid.py and bench/app/runner.py).
LOG_COLUMNS_PER_STEP = 80
#: Plots, metrics.json and zip overhead on top of the series, bytes (assumed, measured ~1 MB).
FIXED_OUTPUT_BYTES = 4 << 20


def check_int(key: str, value: int) -> int:
    """An integer of at most MAX_INT_DIGITS digits."""
    if abs(value) > MAX_INT:
        raise ConfigError(key, f"integer too large: at most {MAX_INT_DIGITS} digits "
                               f"(got {_digits(value)} digits)")
    return value


def check_float(key: str, value: float) -> float:
    """A finite float of magnitude at most MAX_FLOAT."""
    if abs(value) > MAX_FLOAT:
        raise ConfigError(key, f"magnitude must be at most {MAX_FLOAT:g}, got {value:g}")
    return value


def _digits(value: int) -> str:
    # str() of an int over 4300 digits raises ValueError; bit_length never does.
    digits = int(abs(value).bit_length() * math.log10(2)) + 1
    return f"about {digits}"


def read_text_file(path: Path, key: str) -> str:
    """The UTF-8 text of a regular file of at most MAX_FILE_BYTES; ConfigError naming ``key``."""
    try:
        info = os.stat(path)
    except OSError as exc:
        raise ConfigError(key, f"cannot read {path}: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise ConfigError(key, f"{path} is not a regular file")
    if info.st_size > MAX_FILE_BYTES:
        raise ConfigError(key, f"{path} is {info.st_size} bytes; at most {MAX_FILE_BYTES} are read")
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ConfigError(key, f"cannot read {path}: {exc.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(key, f"{path} holds more than {MAX_FILE_BYTES} bytes")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(key, f"{path} is not UTF-8 text (byte {exc.start})") from None


def chebyshev_order(f_pass: float, f_stop: float, ripple_db: float, atten_db: float,
                    fs: float) -> float:
    """Order of the digital Chebyshev filter meeting the specification (as cheb2ord, before
    rounding up): acosh(sqrt((10^(As/10) - 1) / (10^(Ap/10) - 1))) / acosh(ws / wp), with the
    edges prewarped, ws/wp = tan(pi fs_stop / fs) / tan(pi f_pass / fs) (Oppenheim & Schafer,
    Discrete-Time Signal Processing, 3rd ed., Sec. 7.3)."""
    ratio = math.tan(math.pi * f_stop / fs) / math.tan(math.pi * f_pass / fs)
    try:
        num = math.expm1(atten_db / 10 * math.log(10))
        den = math.expm1(ripple_db / 10 * math.log(10))
        return math.acosh(math.sqrt(num / den)) / math.acosh(ratio)
    except (OverflowError, ValueError, ZeroDivisionError):
        return math.inf


def log_bytes(steps: int) -> int:
    """Estimated bytes of a hybrid run's logs (memory and timeseries.npz)."""
    return steps * LOG_COLUMNS_PER_STEP * 8


def step_cost_s(horizon: int) -> float:
    """Estimated controller seconds per control step: a dense solve of the condensed problem,
    (10 N)^3 / 3 flop at FLOPS (6 table + 4 force inputs per prediction step)."""
    n = 10 * horizon
    return n ** 3 / 3 / FLOPS


def check_cost(scenario, allow_large: bool = False) -> None:
    """Refuse (exit 2, with the estimate) a run whose logs or controller cost exceed the
    stated limits, unless ``allow_large``."""
    if allow_large:
        return
    size = log_bytes(scenario.steps)
    if size > MAX_LOG_BYTES:
        raise ConfigError("run.duration", f"{scenario.run.duration:g} s logs about "
                          f"{size / 2**20:.0f} MiB (limit {MAX_LOG_BYTES / 2**20:.0f} MiB); "
                          "give --allow-large to run it anyway")
    from bench.rig import PLANTS

    if PLANTS[scenario.run.plant].hybrid:
        c = scenario.controller
        # the horizon the coordinator solves: regulation_adaptive has its own
        key, horizon = (("controller.adaptive_horizon", c.adaptive_horizon)
                        if c.kind == "regulation_adaptive" else ("controller.horizon", c.horizon))
        cost = step_cost_s(horizon)
        if cost > MAX_STEP_COST_S:
            total = cost * scenario.steps
            raise ConfigError(key, f"N = {horizon} costs "
                              f"about {cost * 1e3:.0f} ms per control step (period "
                              f"{1e3 / 2048:.2f} ms; the run about {total / 60:.0f} min; limit "
                              f"{MAX_STEP_COST_S * 1e3:.0f} ms); give --allow-large to run it anyway")


def check_output_space(folder: Path, need: int) -> None:
    """Refuse an output whose estimated largest file exceeds the file-size limit (ulimit -f)
    or whose total exceeds the free space of ``folder``'s filesystem."""
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    if soft != resource.RLIM_INFINITY and need > soft:
        raise ConfigError("--out", f"the run writes about {need / 2**20:.1f} MiB but the file-size "
                                   f"limit (ulimit -f) is {soft / 2**20:.2f} MiB")
    try:
        fs = os.statvfs(folder)
    except OSError as exc:
        raise ConfigError("--out", f"cannot inspect {str(folder)!r}: {exc.strerror}") from None
    free = fs.f_bavail * fs.f_frsize
    if need > free:
        raise ConfigError("--out", f"the run writes about {need / 2**20:.1f} MiB but "
                                   f"{str(folder)!r} has {free / 2**20:.1f} MiB free")


def output_bytes(scenario) -> int:
    """Estimated bytes a run writes (series plus plots and metrics)."""
    return log_bytes(scenario.steps) + FIXED_OUTPUT_BYTES


def check_pulse_train(ns, duration: float, table_points: int) -> None:
    """Refuse (``ns.load_count``) a pulse train whose pulses reaching the run, times the
    load table's points, exceed MAX_PULSE_EVALUATIONS."""
    reach = PULSE_REACH * ns.pulse_width
    reaching = min(float(ns.load_count), (duration + 2 * reach) / ns.load_period + 1)
    if reaching * table_points > MAX_PULSE_EVALUATIONS:
        raise ConfigError("ns.load_count", f"about {reaching:.3g} pulses reach the "
                          f"{duration:g} s run (ns.load_period = {ns.load_period:g} s): "
                          f"{reaching * table_points:.3g} evaluations of the load table, limit "
                          f"{MAX_PULSE_EVALUATIONS:.0e}; lengthen ns.load_period")


def check_scheduler(address: str | None) -> None:
    """``--scheduler``: "local" or a URL tcp://host:port (or tls://, ws://, inproc://...)."""
    if address is None or address == "local":
        return
    from urllib.parse import urlsplit

    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError:
        parts, port = None, None
    if parts is None or not parts.scheme or not parts.hostname or port is None:
        raise ConfigError("--scheduler", f"must be 'local' or an address scheme://host:port "
                                         f"(e.g. tcp://127.0.0.1:8786), got {address!r}")


def check_case_count(count: int, allow_large: bool, key: str = "sweep.grid") -> None:
    """A sweep of more than MAX_SWEEP_CASES cases needs ``--allow-large`` (computed from the
    list lengths, before any case is built)."""
    check_int(key, count)
    if count > MAX_SWEEP_CASES and not allow_large:
        raise ConfigError(key, f"{float(count):.4g} cases (limit {MAX_SWEEP_CASES}); give --allow-large "
                               "to run it anyway")


def check_uniform_range(key: str, low: float, high: float) -> None:
    """A finite [low, high] whose width is finite too (numpy's uniform draws low + (high -
    low) u)."""
    for value in (low, high):
        if isinstance(value, int):
            check_int(key, value)
    if not (math.isfinite(low) and math.isfinite(high) and math.isfinite(float(high) - float(low))):
        raise ConfigError(key, f"a uniform range must be finite with a finite width, got "
                               f"[{low:g}, {high:g}]")
    check_float(key, float(low))
    check_float(key, float(high))
