"""Bad input is refused before anything runs (docs/design.md §3): exit status 2, one line on
stderr naming the key, no traceback, no output directory; and run directories are never
left with a half-written metrics.json.

The CLI is called in-process (``bench.app.cli.main``) so that an uncaught exception fails the
test with its traceback. ``bench.app.runner.execute`` and ``bench.app.sweeps.run_sweep`` are
replaced by stubs that fail the test if a bad input reaches them, and keep a valid random
input (possible in the free-text property tests) from starting a run.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
import typing
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bench import scenarios
from bench.analysis import results
from bench.app import runner, sweeps
from bench.app.cli import main
from bench.config import SECTIONS
from bench.scenarios import parse_value


@pytest.fixture()
def no_runs(monkeypatch):
    """Stubs for the runner and the sweep runner; ``calls`` counts what reached them."""
    calls = []

    def execute(scenario, out_dir=None, **kwargs):
        calls.append(scenario)
        return {"status": "completed"}

    def run_sweep(sweep, out_dir, **kwargs):
        calls.append(sweep)
        return []

    monkeypatch.setattr(runner, "execute", execute)
    monkeypatch.setattr(sweeps, "run_sweep", run_sweep)
    return calls


def _refused(capsys, argv, key: str | None = None, out: Path | None = None) -> str:
    """Run ``main(argv)``; assert exit 2 with one stderr line naming ``key``; return it."""
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("rtht: error: "), err
    assert "Traceback" not in err
    if key is not None:
        assert key in lines[0], lines[0]
    if out is not None:
        assert not out.exists()
    return lines[0]


# -- each kind of bad value, named --------------------------------------------------------------

SHORT = ["--set", "run.duration=0.05"]  # keeps a wrongly accepted input short

BAD_SETS = [  # (scenario, override, the key the message names)
    ("reference", "interlocks.max_displacement=-0.1", "interlocks.max_displacement"),
    ("reference", "interlocks.max_displacement=wide", "interlocks.max_displacement"),
    ("reference", "interlocks.max_diplacement=0.1", "interlocks.max_diplacement"),
    ("reference", "interlocks.min_tension=6000", "interlocks.min_tension"),     # >= max_tension
    ("mujoco", "interlocks.max_leg_stroke=0.2", "interlocks.max_leg_stroke"),   # > hexapod.stroke
    ("reference", "interlocks.stop_mode=brake", "interlocks.stop_mode"),
    ("reference", "interlocks.growth_window=0.0001", "interlocks.growth_window"),  # < DT
    ("reference", "interlocks.ns_max_rotation=1.6", "interlocks.ns_max_rotation"),  # >= pi/2
    ("reference", "interlocks.max_solver_failures=0", "interlocks.max_solver_failures"),
    ("reference", "interlocks.growth_windows=1.5", "interlocks.growth_windows"),
    ("reference", "interlocks.enabled=1", "interlocks.enabled"),
    ("reference", "faults.kind=melt", "faults.kind"),
    ("reference", "faults.channel=load_cell_5", "faults.channel"),
    ("reference", "faults.kind=dropout", "faults.kind"),                  # not a hybrid plant
    ("ideal", "faults.kind=spike", "faults.magnitude"),                   # spike of 0
    ("ideal", "faults.kind=saturation", "faults.magnitude"),              # level 0
    ("ideal", "faults.start=-1", "faults.start"),
    ("mujoco", "controller.prediction_steps=92", "controller.prediction_steps"),  # 92 > 41 steps
    ("ideal", "transfer.delay_steps=[150, 0, 0, 0, 0, 0]", "transfer.delay_steps"),  # > run
    ("mujoco", "sensors.filter_stop=20", "sensors.filter_stop"),           # = filter_pass
    ("mujoco", "sensors.filter_stop=1500", "sensors.filter_stop"),         # above Nyquist
    ("mujoco", "hexapod.timestep=0.0003", "hexapod.timestep"),             # DT / 0.0003 = 1.63
    ("reference", "ns.width=1e308", "ns"),                                 # cord length overflows
    ("reference", "run.duration=1e-5", "run.duration"),                    # not one step
    ("reference", "run.duration=inf", "run.duration"),
    ("reference", "ns.mass=nan", "ns.mass"),
    ("reference", "controller.horizon=1e3", "controller.horizon"),
    ("reference", "transfer.delay_steps=[1, 2, 3]", "transfer.delay_steps"),
    ("reference", "transfer.delay_steps=[1, 2, 3, 4, 5, true]", "transfer.delay_steps[5]"),
]


@pytest.mark.parametrize("scenario, override, key", BAD_SETS)
def test_bad_set_values_are_refused_naming_the_key(no_runs, capsys, tmp_path, scenario,
                                                   override, key):
    out = tmp_path / "out"
    # 0.05 s = 102 steps; 0.02 s = 41 steps, shorter than the prediction step n = 92.
    extra = ["--set", "run.duration=0.02"] if "prediction_steps" in override else SHORT
    _refused(capsys, ["run", scenario, *extra, "--set", override, "--out", str(out)], key, out)
    assert no_runs == []


def test_limits_that_trip_at_rest_are_refused_before_the_run(capsys, tmp_path):
    """A slack limit above the pretension (1742 N) would trip at t = 0: refused (exit 2)
    when the hybrid test starts, before any step; a plant on its own may have slack cords."""
    out = tmp_path / "out"
    _refused(capsys, ["run", "ideal", *SHORT, "--set", "interlocks.min_tension=1800", "--out",
                      str(out), "--quiet"], "interlocks.min_tension")
    assert not (out / "metrics.json").exists()
    scenarios.load("mujoco", ["cords.pretension=200"])      # fine as a scenario
    _refused(capsys, ["run", "ideal", *SHORT, "--set", "cords.pretension=150", "--out",
                      str(tmp_path / "out2"), "--quiet"], "interlocks.min_tension")


def test_fault_timing_inconsistent_with_the_run_is_refused(no_runs, capsys, tmp_path):
    base = ["run", "ideal", "--set", "run.duration=1", "--set", "faults.kind=dropout"]
    _refused(capsys, base + ["--set", "faults.start=1.0"], "faults.start")            # at the end
    _refused(capsys, base + ["--set", "faults.duration=0.0001"], "faults.duration")   # < one step
    _refused(capsys, base + ["--set", "faults.kind=stale", "--set", "faults.magnitude=1"],
             "faults.magnitude")                                                       # no effect
    _refused(capsys, base + ["--set", "faults.kind=delay_step", "--set", "faults.magnitude=2.5"],
             "faults.magnitude")
    assert no_runs == []


def _write(tmp_path: Path, name: str, text: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text(textwrap.dedent(text))
    return path


SCENARIO_FILES = [  # (file text, key)
    ('base = "reference"\ncolour = "red"\n', "colour"),
    ('base = "reference"\n[interlocks]\nmax_velocity = "fast"\n', "interlocks.max_velocity"),
    ('base = "reference"\n[faults]\nkind = "dropout"\nchanel = "x"\n', "faults.chanel"),
    ('base = "reference"\ninterlocks = 3\n', "interlocks"),
    ('base = "reference"\n[run\nduration = 1\n', "scenario"),                   # not TOML
    ('base = "reference"\nname = "../../elsewhere"\n', "name"),                # a path, not a name
    ('base = 7\n', "base"),
    ('base = "ideal"\n[controller]\nhorizon = 0\n', "controller.horizon"),
    ('base = "ideal"\n[sensors]\nfilter_pass = 40.0\n', "sensors.filter_stop"),  # stop <= pass
    ('base = "ideal"\n[run]\nduration = 0.01\n[controller]\nhorizon = 5\nprediction_steps = 5\n',
     "controller.prediction_steps"),                                           # 25 > 20 steps
    (b'base = "reference"\n\xff\xfe = 1\n', "scenario"),                       # not UTF-8
]


@pytest.mark.parametrize("text, key", SCENARIO_FILES)
def test_bad_scenario_files_are_refused_naming_the_key(no_runs, capsys, tmp_path, text, key):
    path = _write(tmp_path, "case.toml", text)
    out = tmp_path / "out"
    _refused(capsys, ["run", str(path), "--out", str(out)], key, out)
    assert no_runs == []


def test_circular_base_is_refused(no_runs, capsys, tmp_path):
    _write(tmp_path, "a.toml", 'base = "b.toml"\n')
    _write(tmp_path, "b.toml", 'base = "a.toml"\n')
    _refused(capsys, ["run", str(tmp_path / "a.toml")], "base")


SWEEP_FILES = [  # (file text, key)
    ('[sweep]\nbase = "reference"\nstride = 2\n[sweep.grid]\n"ns.mass" = [500.0]\n',
     "sweep.stride"),
    ('[sweep]\nbase = "reference"\n[sweep.grid]\n"ns.colour" = [1]\n', "ns.colour"),
    ('[sweep]\nbase = "reference"\n[sweep.grid]\n"ns.mass" = 500.0\n', "ns.mass"),
    ('[sweep]\nbase = "reference"\n[sweep.grid]\n"ns.mass" = [500.0, -1.0]\n', "ns.mass"),
    ('[sweep]\nbase = "mujoco"\n[sweep.grid]\n"interlocks.max_leg_stroke" = [0.1, 0.2]\n',
     "interlocks.max_leg_stroke"),                                   # 0.2 > hexapod.stroke
    ('[sweep]\nbase = "reference"\nkind = "monte_carlo"\n[sweep.uniform]\n'
     '"ns.mass" = [600.0, 500.0]\n',
     "ns.mass"),
    ('[sweep]\nbase = "reference"\n[sweep.grid]\n"faults.kind" = ["dropout"]\n', "faults.kind"),
    ('[grid]\n"ns.mass" = [1.0]\n', "grid"),
]


@pytest.mark.parametrize("text, key", SWEEP_FILES)
def test_bad_sweep_files_are_refused_before_any_case_runs(no_runs, capsys, tmp_path, text, key):
    path = _write(tmp_path, "sweep.toml", text)
    out = tmp_path / "out"
    _refused(capsys, ["sweep", str(path), "--out", str(out)], key, out)
    assert no_runs == []


# -- property-based: random malformed input -----------------------------------------------------

def _fields():
    """(key, annotation, metadata) of every configuration field."""
    out = []
    for section, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            out.append((f"{section}.{f.name}", hints[f.name], f.metadata))
    return out


FIELDS = _fields()
KNOWN = {key for key, _, _ in FIELDS}
NUMERIC = [(k, a, m) for k, a, m in FIELDS if a in (int, float)]
RANGED = [(k, a, m) for k, a, m in NUMERIC if m["gt"] is not None or m["ge"] is not None]
CHOICE = [(k, a, m) for k, a, m in FIELDS if m["choices"]]
BOOLS = [k for k, a, _ in FIELDS if a is bool]

identifier = st.from_regex(r"[a-z][a-z0-9_]{0,15}", fullmatch=True)
junk_text = st.text(min_size=1, max_size=30).filter(lambda s: "=" not in s)


def _toml(value) -> str:
    """A TOML literal for a generated value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        if isinstance(value, float) and not math.isfinite(value):
            return ("nan" if math.isnan(value) else ("inf" if value > 0 else "-inf"))
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_toml(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


@st.composite
def bad_override(draw) -> tuple[str, str, str]:
    """(key, TOML value text, the key the message must name): always invalid."""
    kind = draw(st.sampled_from(["unknown_field", "unknown_section", "wrong_type", "below",
                                 "above", "not_a_choice", "not_a_bool", "junk_number",
                                 "non_finite"]))
    if kind == "unknown_field":
        section = draw(st.sampled_from(sorted(SECTIONS)))
        name = draw(identifier.filter(lambda n: f"{section}.{n}" not in KNOWN))
        return f"{section}.{name}", draw(st.sampled_from(["1", "true", '"x"'])), f"{section}.{name}"
    if kind == "unknown_section":
        section = draw(identifier.filter(lambda n: n not in SECTIONS))
        return f"{section}.mass", "1", section
    if kind in ("wrong_type", "junk_number", "non_finite"):
        key, annotation, _ = draw(st.sampled_from(NUMERIC))
        if kind == "wrong_type":
            value = draw(st.one_of(st.booleans(), st.text(max_size=10),
                                   st.lists(st.integers(), max_size=3),
                                   st.dictionaries(identifier, st.integers(), max_size=2)))
            return key, _toml(value), key
        if kind == "non_finite":
            return key, draw(st.sampled_from(["nan", "inf", "-inf", "+inf"])), key
        text = draw(junk_text.filter(lambda t: _not_a_number(parse_value(t.strip()))))
        return key, text, key
    if kind in ("below", "above"):
        candidates = RANGED if kind == "below" else [
            f for f in NUMERIC if f[2]["lt"] is not None or f[2]["le"] is not None]
        key, annotation, meta = draw(st.sampled_from(candidates))
        if kind == "below":
            low = meta["gt"] if meta["gt"] is not None else meta["ge"]
            strict = meta["gt"] is not None
            value = draw(st.floats(min_value=low - 1e6, max_value=low,
                                   exclude_max=not strict, allow_nan=False))
        else:
            high = meta["lt"] if meta["lt"] is not None else meta["le"]
            strict = meta["lt"] is not None
            value = draw(st.floats(min_value=high, max_value=high + 1e6,
                                   exclude_min=not strict, allow_nan=False))
        if annotation is int:
            value = math.floor(value) if kind == "below" else math.ceil(value)
            if kind == "below" and not strict and value >= low:
                value = int(low) - 1
            if kind == "above" and not strict and value <= high:
                value = int(high) + 1
        return key, _toml(value), key
    if kind == "not_a_choice":
        key, _, meta = draw(st.sampled_from(CHOICE))
        value = draw(st.one_of(st.text(max_size=12).filter(lambda v: v not in meta["choices"]),
                               st.integers()))
        return key, _toml(value), key
    key = draw(st.sampled_from(BOOLS))
    return key, draw(st.sampled_from(["0", "1", '"yes"', "[true]"])), key


def _not_a_number(value) -> bool:
    return isinstance(value, bool) or not isinstance(value, (int, float))


PROPERTY = settings(max_examples=150, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture,
                                           HealthCheck.too_slow])


@PROPERTY
@given(bad=bad_override())
def test_random_bad_set_values_exit_2_with_one_line_naming_the_key(no_runs, capsys, bad):
    key, value, named = bad
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        _refused(capsys, ["run", "reference", *SHORT, "--set", f"{key}={value}", "--out",
                          str(out)], named, out)
    assert no_runs == []


@PROPERTY
@given(bad=bad_override(), good=st.lists(st.sampled_from(
    [("run", "seed", "3"), ("ns", "mass", "600.0"), ("cords", "stiffness", "9000.0"),
     ("controller", "horizon", "2"), ("interlocks", "max_displacement", "0.1")]),
    max_size=3, unique=True), where=st.integers(0, 3))
def test_random_bad_scenario_files_exit_2_with_one_line_naming_the_key(no_runs, capsys, bad,
                                                                       good, where):
    """A TOML scenario file with valid fields and one invalid one, in some order."""
    key, value, named = bad
    section, _, name = key.partition(".")
    entries = [(s, n, v) for s, n, v in good if f"{s}.{n}" != key]
    entries.insert(min(where, len(entries)), (section, name, value))
    lines = ['base = "reference"', "[run]", "duration = 0.05"]
    for s, n, v in entries:
        lines += [f"[{json.dumps(s)}]", f"{json.dumps(n)} = {v}"]
    text = "\n".join(lines) + "\n"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "case.toml"
        path.write_text(text)
        line = _refused(capsys, ["run", str(path), "--out", str(Path(tmp) / "out")])
    # A repeated table header (same section twice) is a TOML error, which names the file.
    assert named in line or "scenario:" in line, (text, line)
    assert no_runs == []


def _assert_refused_or_ran(code: int, err: str, no_runs: list) -> None:
    """Invalid input: exit 2 and one line; the rare valid one reached the stubbed runner."""
    assert "Traceback" not in err
    if code == 2:
        assert len(err.strip().splitlines()) == 1 and err.startswith("rtht: error: "), err
    else:
        assert code == 0 and len(no_runs) == 1, err
        no_runs.clear()


@PROPERTY
@given(data=st.one_of(st.text(max_size=200).map(str.encode),
                      st.binary(max_size=200),
                      st.lists(st.sampled_from(['base = "reference"', "[run]", "[ns]",
                                                "[interlocks]", "[faults]", "duration = 1e-9",
                                                "mass = -3", 'kind = "x"', "= 1", "[[run]]",
                                                'name = ""', "seed = 1.5", "stop_time = 0",
                                                '"a\\nb" = 1', "[sweep]", "x = {", "\x00"]),
                               max_size=8).map(lambda lines: "\n".join(lines).encode())))
def test_random_text_as_a_scenario_never_gives_a_traceback(no_runs, capsys, data):
    """Random text, random bytes and random line salads: an invalid file exits 2 with one
    line; the rare valid one reaches the (stubbed) runner and exits 0."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "case.toml"
        path.write_bytes(data)
        code = main(["run", str(path), "--out", str(Path(tmp) / "out"), "--quiet"])
        err = capsys.readouterr().err
    _assert_refused_or_ran(code, err, no_runs)


def test_keys_with_line_breaks_are_shown_on_one_line(no_runs, capsys, tmp_path):
    path = _write(tmp_path, "case.toml", 'base = "reference"\n[ns]\n"ma\\nss" = 1\n')
    assert "'ns.ma\\nss'" in _refused(capsys, ["run", str(path)])
    assert "'ns.ma\\nss'" in _refused(capsys, ["run", "reference", "--set", "ns.ma\nss=1"])
    assert "'no\\nsuch'" in _refused(capsys, ["run", "reference", "--set", "no\nsuch.x=1"])


@PROPERTY
@given(text=st.one_of(st.text(max_size=200),
                      st.lists(st.sampled_from(["[sweep]", 'base = "reference"', "[sweep.grid]",
                                                '"ns.mass" = [500.0]', '"ns.mass" = [-1.0]',
                                                '"ns.nope" = [1]', 'kind = "monte_carlo"',
                                                "[sweep.uniform]", '"ns.mass" = [1.0]',
                                                "samples = 0", "seed = -1", "duration = true",
                                                '"x" = [1]', "name = 3"]),
                               max_size=8).map("\n".join)))
def test_random_sweep_files_never_give_a_traceback(no_runs, capsys, text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sweep.toml"
        path.write_text(text)
        code = main(["sweep", str(path), "--out", str(Path(tmp) / "out"), "--quiet"])
        err = capsys.readouterr().err
    _assert_refused_or_ran(code, err, no_runs)


# -- atomic output -----------------------------------------------------------------------------

_WRITER = """
import sys
from pathlib import Path
from bench.analysis import results
out = Path(sys.argv[1])
big = {"status": "completed", "rows": [[float(i) + 0.5] * 50 for i in range(4000)]}
big["i"] = -1
results.write_metrics(out, big)  # one whole write before the kills begin
print("ready", flush=True)
i = 0
while True:
    big["i"] = i
    results.write_metrics(out, big)
    i += 1
"""


def test_a_process_killed_while_writing_never_leaves_a_half_metrics_json(tmp_path):
    """SIGKILL a process that rewrites a 2 MB metrics.json in a loop, at 10 random moments:
    the metrics.json on disk is always whole, strict JSON."""
    import random

    rng = random.Random(7)
    written: list[int] = []
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    for trial in range(10):
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path)], env=env,
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.02, 0.3))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        path = tmp_path / "metrics.json"
        if path.exists():
            data = json.loads(path.read_text())
            assert data["status"] == "completed" and len(data["rows"]) == 4000
            written.append(data["i"])
        # A kill leaves at most the one temporary file it interrupted, hidden beside the
        # results (never a metrics.json.* a reader would take), and load() still reads them.
        leftovers = [p.name for p in tmp_path.iterdir() if p.name != "metrics.json"]
        assert len(leftovers) <= trial + 1
        assert all(n.startswith(".metrics.json.") and n.endswith(".tmp") for n in leftovers)
    assert written, "no write finished before any kill: the test saw nothing"
    assert results.load(tmp_path).status == "completed"


def test_an_aborted_run_whose_metrics_write_crashes_leaves_no_metrics_json(tmp_path, monkeypatch):
    """The series are written first, then the metrics; a crash in the middle of writing the
    metrics leaves the series, the previous metrics (none here) and no partial file."""
    from bench.analysis import results

    real = results._replace_atomically

    def crash_in_metrics(path, write):
        if path.name == "metrics.json":
            def half(handle):
                handle.write(b'{"status": "abor')
                raise OSError("disk full")
            return real(path, half)
        return real(path, write)

    monkeypatch.setattr(results, "_replace_atomically", crash_in_metrics)
    scenario = scenarios.load("ideal", ["run.duration=0.2", "run.compare_reference=false",
                                        "interlocks.max_velocity=1e-4"])
    with pytest.raises(OSError):
        runner.execute(scenario, tmp_path, plots=False)
    assert sorted(os.listdir(tmp_path)) == ["timeseries.npz"]


def test_sweep_file_that_is_not_utf8_exits_2_in_one_line(tmp_path, capsys):
    from bench.app.cli import main

    path = tmp_path / "bad.toml"
    path.write_bytes(b"\xff\xfe[sweep]\n")
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "UTF-8" in err


def test_sweep_key_with_a_line_break_is_named_on_one_line(tmp_path, capsys):
    from bench.app.cli import main

    path = tmp_path / "bad.toml"
    path.write_text('[sweep]\nbase = "ideal"\n[sweep.grid]\n"run.dur\\nation" = [1.0]\n')
    assert main(["sweep", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "run.dur\\nation" in err
    assert not (tmp_path / "out").exists()


def test_an_integer_too_long_to_parse_in_a_list_names_its_item(capsys):
    """Python refuses integers of more than 4300 digits before any field sees them; the
    message still names the list item (found by tests/test_properties.py)."""
    huge = "1" + "0" * 5000
    code = main(["run", "reference", "--set", f"ns.load_band=[{huge}, 1]"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1
    assert err[0].startswith("rtht: error: ns.load_band[0]: integer too large"), err[0][:200]
