"""Property tests of hostile input through the real pipeline (``bench.app.cli.main``, no stubs):
huge integers, out-of-range and non-finite floats in every numeric field of every section,
as ``--set`` values and in scenario files. Each example asserts exit status 2, one line,
and the exact key (``section.field`` or ``section.field[i]``) in it. The number of examples
comes from the Hypothesis profile (tests/conftest.py: 1000 per run in "ci", new ones on
every run); a few real short runs of valid random scenarios complete and reload.

Issue 26's families, through the same CLI: any return value or exception of a plug-in's
step (exit 0 or 1, results loadable), any sweep name (refused naming ``sweep.name``, or one
folder inside runs/), any damaged npz as a load file (exit 2 naming ``ns.load_file``), any
text as metrics.json (loaded, or named corrupt in one line). These run a stated number of
examples (a run each, or a file each), not the profile's.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import typing
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from bench.analysis import results
from bench.app.cli import main
from bench.config import SECTIONS

SHORT = ["--set", "run.duration=0.05"]


def _numeric_fields() -> list[tuple[str, typing.Any, int | None]]:
    """(key, item type, tuple length or None) of every numeric field."""
    out = []
    for section, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            kind = hints[f.name]
            args = [a for a in typing.get_args(kind) if a is not type(None)]
            if kind in (int, float) or (args and args[0] in (int, float)
                                        and typing.get_origin(kind) is not tuple):
                out.append((f"{section}.{f.name}", args[0] if args else kind, None))
            elif typing.get_origin(kind) is tuple and typing.get_args(kind)[0] in (int, float):
                out.append((f"{section}.{f.name}", typing.get_args(kind)[0], f.metadata["length"]))
    return out


FIELDS = _numeric_fields()


def huge_integer(max_digits: int = 6000) -> st.SearchStrategy[str]:
    """Integers of 16 to ``max_digits`` digits (beyond int64 and float64's exact range,
    beyond Python's 4300-digit parse limit), either sign, as TOML text."""
    return st.builds(lambda sign, lead, n, tail: sign + lead + tail * (n - 1),
                     st.sampled_from(["", "-"]), st.sampled_from("123456789"),
                     st.integers(16, max_digits), st.sampled_from("0123456789"))


def out_of_range_float() -> st.SearchStrategy[str]:
    """Floats beyond the 1e15 magnitude limit (bench/limits.py), and inf / nan, as TOML."""
    big = st.floats(min_value=1.0000001e15, max_value=1.7e308).map(repr)
    return st.one_of(big, big.map(lambda v: "-" + v), st.sampled_from(["inf", "-inf", "nan"]))


@st.composite
def bad_numeric(draw, values) -> tuple[str, str, str]:
    """(key, TOML value, the key the message must name)."""
    key, _, length = draw(st.sampled_from(FIELDS))
    value = draw(values)
    if length is None:
        return key, value, key
    i = draw(st.integers(0, length - 1))
    items = ["1"] * length
    items[i] = value
    return key, "[" + ", ".join(items) + "]", f"{key}[{i}]"


def _assert_refused(capsys, argv, key: str) -> None:
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err[-400:]
    assert len(lines) == 1 and lines[0].startswith("rtht: error: "), err[-400:]
    assert lines[0].startswith(f"rtht: error: {key}: "), lines[0]
    assert "Traceback" not in err and len(lines[0]) < 500


@settings()
@given(bad=bad_numeric(st.one_of(huge_integer(), out_of_range_float())),
       plant=st.sampled_from(["reference", "ideal", "mujoco"]))
def test_huge_and_out_of_range_numbers_exit_2_naming_the_key(capsys, bad, plant):
    key, value, named = bad
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        _assert_refused(capsys, ["run", plant, *SHORT, "--set", f"{key}={value}",
                                 "--out", str(out)], named)
        assert not out.exists()


@settings()
@given(bad=bad_numeric(st.one_of(huge_integer(4000), out_of_range_float())))
def test_huge_numbers_in_scenario_files_exit_2_naming_the_key(capsys, bad):
    key, value, named = bad
    section, _, name = key.partition(".")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.toml"
        path.write_text(f'base = "reference"\n[run]\nduration = 0.05\n[{section}]\n'
                        f'{name} = {value}\n'.replace("[run]\nduration = 0.05\n[run]\n",
                                                      "[run]\nduration = 0.05\n"))
        if section == "run" and name == "duration":
            path.write_text(f'base = "reference"\n[run]\nduration = {value}\n')
        _assert_refused(capsys, ["run", str(path), "--out", str(Path(tmp) / "out")], named)


def test_an_integer_python_cannot_parse_names_the_key_or_the_file(capsys, tmp_path):
    digits = "1" + "0" * 5000  # over Python's 4300-digit limit: tomllib itself refuses it
    _assert_refused(capsys, ["run", "reference", "--set", f"ns.mass={digits}"], "ns.mass")
    path = tmp_path / "s.toml"
    path.write_text(f"[ns]\nmass = {digits}\n")
    code = main(["run", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and str(path) in err, err


@settings(max_examples=4)
@given(plant=st.sampled_from(["ideal", "reference"]), seed=st.integers(0, 10 ** 15 - 1),
       mass=st.floats(400.0, 700.0), duration=st.floats(0.02, 0.06))
def test_valid_random_short_runs_complete_and_reload(capsys, plant, seed, mass, duration):
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        code = main(["run", plant, "--quiet", "--set", f"run.seed={seed}", "--set",
                     f"ns.mass={mass!r}", "--set", f"run.duration={duration!r}", "--out",
                     str(out)])
        err = capsys.readouterr().err
        assert code == 0, err
        run = results.load(out)
        assert run.status == "completed"
        assert run.scenario["run"]["seed"] == seed
        assert len(run["t"]) == round(duration * 2048)
        assert math.isclose(run.scenario["ns"]["mass"], mass)


# -- issue 26: hostile plug-ins, sweep names, load files and metrics files ------------------------

#: Return values of a plug-in's step, as source text: valid ones and hostile ones.
_GOOD_RETURNS = ["q_ns.copy(), -lam_ps", "list(q_ns), tuple(-lam_ps)",
                 "np.zeros(6, dtype=np.float32), np.zeros(len(lam_ps), dtype=int)"]
_BAD_RETURNS = ["None", "q_ns", "(q_ns,)", "(q_ns, -lam_ps, 0)", "{'u_ps': q_ns}",
                "np.zeros(7), -lam_ps", "q_ns, np.zeros(len(lam_ps) + 1)", "q_ns[:, None], -lam_ps",
                "'abcdef', -lam_ps", "q_ns, [None] * len(lam_ps)", "q_ns.astype(complex), -lam_ps",
                "np.array([q_ns, q_ns], dtype=object), -lam_ps", "BadArray(), -lam_ps",
                "BadList([q_ns, -lam_ps])", "(x for x in (q_ns, -lam_ps))", "q_ns, {'a': 1}",
                "Raise(RuntimeError('bug'))", "Raise(SystemExit(4))", "Raise(BadStr())",
                "Raise(MemoryError())", "Raise(RecursionError())"]

_PLUGIN = '''
import numpy as np

class BadArray:
    def __array__(self, *a, **k):
        raise RuntimeError("no array")

class BadList(list):
    def __getitem__(self, i):
        raise RuntimeError("no item")

class BadStr(Exception):
    def __str__(self):
        raise RuntimeError("no str")

def Raise(exc):
    raise exc

class Drawn:
    def __init__(self, scenario):
        pass
    def reset(self):
        self.k = 0
    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        self.k += 1
        if self.k > AFTER:
            return RETURN
        return q_ns.copy(), -lam_ps
'''


@settings(max_examples=12)  # each example is a whole (short) run
@given(ret=st.sampled_from(_GOOD_RETURNS + _BAD_RETURNS), after=st.integers(0, 60))
def test_any_plugin_return_ends_in_0_or_1_with_loadable_results(capsys, ret, after):
    """Whatever a plug-in's step returns or raises, after any number of good steps: exit 0
    (valid commands) or 1 (aborted, naming the plug-in), results written and loadable, one
    final line on stdout, no traceback."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "drawn.py"
        path.write_text(_PLUGIN.replace("AFTER", str(after)).replace("RETURN", ret))
        out = Path(tmp) / "out"
        code = main(["run", "ideal", "--quiet", *SHORT, "--set",
                     f"controller.kind={path}:Drawn", "--out", str(out)])
        captured = capsys.readouterr()
        assert "Traceback" not in captured.err
        run = results.load(out)
        if ret in _GOOD_RETURNS:
            assert code in (0, 1), captured.err          # naive coupling may trip
            assert "controller error" not in run.status, run.status
        else:
            assert code == 1, captured.err
            assert run.status.startswith("aborted: divergence controller error"), run.status
            assert "Drawn." in run.status, run.status
            assert len(run["t"]) == after   # the steps before the first bad one
        assert len(captured.out.strip().splitlines()) == 1


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string, every character outside printable ASCII escaped."""
    return '"' + "".join(c if " " <= c <= "~" and c not in '"\\' else f"\\U{ord(c):08X}"
                         for c in text) + '"'


@settings(max_examples=200)  # each example reads a sweep file through the CLI
@given(name=st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), max_size=40)
       | st.sampled_from(["..", ".", "a/../../b", "/etc", "x\\\\..", "~", "-", "a" * 101]))
def test_a_sweep_name_is_refused_or_names_one_folder_inside_runs(capsys, name):
    """Through the CLI, a bad name is refused first (sweep.name); an accepted one is one
    path component: runs/sweep-<name> never resolves outside runs/."""
    from bench.app import sweeps
    from bench.errors import ConfigError

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.toml"
        path.write_text('[sweep]\nname = ' + _toml_string(name) + '\nbase = "reference"\n'
                        '[sweep.set]\n"run.duration" = 3600.0\n[sweep.grid]\n"run.seed" = [1]\n')
        try:
            sweeps.load(str(path))
            good = True
        except ConfigError as exc:
            assert exc.key == "sweep.name", exc
            good = False
        # with a 3600 s case, an accepted name is refused next on the case's log size
        _assert_refused(capsys, ["sweep", str(path), "--force", "--quiet"],
                        "case 000" if good else "sweep.name")
        if good:
            runs = Path(tmp, "runs").resolve()
            assert (runs / f"sweep-{name}").resolve().parent == runs


def _valid_npz() -> bytes:
    import io

    buffer = io.BytesIO()
    t = np.linspace(0.0, 0.05, 20)
    np.savez(buffer, t=t, force=np.column_stack([t, t]))
    return buffer.getvalue()


@st.composite
def damaged_npz(draw) -> bytes:
    """A valid npz cut short, with bytes overwritten, or random bytes."""
    data = bytearray(_valid_npz())
    kind = draw(st.sampled_from(["cut", "flip", "random"]))
    if kind == "cut":
        return bytes(data[:draw(st.integers(0, len(data) - 1))])
    if kind == "flip":
        for _ in range(draw(st.integers(1, 8))):
            data[draw(st.integers(0, len(data) - 1))] = draw(st.integers(0, 255))
        return bytes(data)
    return draw(st.binary(max_size=600))


@settings(max_examples=200)
@given(blob=damaged_npz())
def test_a_damaged_load_file_exits_2_naming_ns_load_file_or_runs(capsys, blob):
    """Any bytes as an npz load file: refused in one line naming ns.load_file (or, if the
    damage left a valid history, accepted by the check); never a traceback."""
    from bench import scenarios
    from bench.errors import ConfigError

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "load.npz"
        path.write_bytes(blob)
        sets = ["ns.load_kind=file", f"ns.load_file={path}", "run.duration=0.05"]
        try:
            scenarios.load("ideal", sets)
        except ConfigError as exc:
            assert exc.key == "ns.load_file", exc
            _assert_refused(capsys, ["run", "ideal", *[a for s in sets for a in ("--set", s)],
                                     "--out", str(Path(tmp) / "out")], "ns.load_file")


@settings(max_examples=200)
@given(text=st.text(max_size=300) | st.builds(lambda d, o: o * d + '{"status": "x"}' + "]" * d,
                                              st.integers(0, 3000), st.sampled_from(["[", "{\"a\":"])))
def test_any_metrics_file_loads_or_is_named_corrupt(text):
    from bench.analysis import results as res

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / "metrics.json").write_text(text)
        try:
            run = res.load(tmp)
        except res.ResultsCorrupt as exc:
            assert "metrics.json" in str(exc) and "\n" not in str(exc)
        else:
            assert isinstance(run.status, str)
