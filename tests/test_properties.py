"""Property tests of hostile input through the real pipeline (``bench.app.cli.main``, no stubs):
huge integers, out-of-range and non-finite floats in every numeric field of every section,
as ``--set`` values and in scenario files. Each example asserts exit status 2, one line,
and the exact key (``section.field`` or ``section.field[i]``) in it. The number of examples
comes from the Hypothesis profile (tests/conftest.py: 1000 per run in "ci", new ones on
every run); a few real short runs of valid random scenarios complete and reload.
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import typing
from pathlib import Path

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
