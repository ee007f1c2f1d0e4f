"""The scripts' smoke modes (docs/design.md §7, convention 9): each runs end to end in
seconds."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_reproduce_paper_smoke(tmp_path):
    script = _load("reproduce_paper")
    assert script.main(["--out", str(tmp_path), "--smoke", "--workers", "1"]) == 0
    report = (tmp_path / "paper_comparison.md").read_text()
    for heading in ("Tables 1-2", "Table 3", "Table 4", "Tables 5-6"):
        assert heading in report
    # Table 4 is identified on the plant itself, whatever the run length: 103 ... 90 steps.
    assert "| lag (bench) | 103 | 97 | 92 | 84 | 89 | 90 | 92.5 |" in report
    assert (tmp_path / "mujoco" / "metrics.json").is_file()


@pytest.mark.slow  # the cse of the linearization takes about a minute
def test_generate_ns_smoke(capsys):
    """The NS code generator still derives and generates (writes nothing in smoke mode)."""
    script = _load("generate_ns")
    assert script.main(["--smoke"]) == 0
    assert "generated" in capsys.readouterr().out


def test_mujoco_plant_golden_smoke(capsys, tmp_path):
    """The golden-run recorder still runs (writes nothing in smoke mode)."""
    script = _load("mujoco_plant_golden")
    assert script.main(["--smoke", "--out", str(tmp_path / "golden.npz")]) == 0
    assert "not written" in capsys.readouterr().out
    assert not (tmp_path / "golden.npz").exists()


def test_write_scene_smoke(capsys):
    """The scene writer still builds and compiles the default rig (writes nothing)."""
    script = _load("write_scene")
    assert script.main(["--smoke"]) == 0
    assert "compile" in capsys.readouterr().out


def test_make_figures_smoke(capsys):
    """The README's figures are made by one script; its smoke mode makes all four."""
    script = _load("make_figures")
    assert script.main(["--smoke"]) == 0
    out = capsys.readouterr().out
    for name in ("ideal-coordinates.png", "mujoco-coordinates.png", "mujoco-hysteresis.png",
                 "video-frame.png"):
        assert name in out


def test_adaptation_plot_smoke(tmp_path, capsys, monkeypatch):
    """The adaptation figure's pipeline: a 1 s mujoco-adaptive run drawn into a PNG. Without
    --out it goes to runs/ of the working folder, never over the tracked docs/adaptation.png;
    --out FOLDER (docs, for maintainers) writes FOLDER/adaptation.png."""
    script = _load("adaptation_plot")
    tracked = SCRIPTS.parent / "docs" / "adaptation.png"
    before = tracked.read_bytes()
    monkeypatch.chdir(tmp_path)
    assert script.main(["--smoke"]) == 0
    assert (tmp_path / "runs" / "adaptation.png").stat().st_size > 10_000
    assert tracked.read_bytes() == before
    assert "smoke mode" in capsys.readouterr().out
    (tmp_path / "docs").mkdir()
    assert script.main(["--smoke", "--out", "docs"]) == 0
    assert (tmp_path / "docs" / "adaptation.png").stat().st_size > 10_000


def test_make_figures_writes_into_runs_by_default():
    """Without --out the figures go to runs/figures of the working folder; only
    ``--out docs`` rewrites the README's figures."""
    script = _load("make_figures")
    assert script.DEFAULT_OUT == Path("runs") / "figures"
    assert not script.DEFAULT_OUT.is_absolute()


def test_league_table_smoke(capsys, tmp_path):
    """The league table script runs its 2-case sweep and prints the ranked table; --from
    reads the finished folder back to the same table."""
    script = _load("league_table")
    assert script.main(["--smoke", "--out", str(tmp_path), "--workers", "1"]) == 0
    printed = capsys.readouterr().out
    assert "| rank | coordinator | plant variant |" in printed
    assert printed.count("| regulation/closed_form |") == 3  # 2 cases + its summary row
    assert script.main(["--from", str(tmp_path)]) == 0
    assert capsys.readouterr().out == printed
    assert script.main(["--from", str(tmp_path / "none")]) == 2
