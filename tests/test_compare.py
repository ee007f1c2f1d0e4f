"""Comparing coordinators: the indices against the truth, the load cases, the league sweep.

Oracles: the indices' formulas written out in numpy; the load shapes' closed forms (Schroeder
multisine, Gaussian pulses, linear interpolation of a table); numpy's FFT for the random
load's band; the naive (uncompensated) coupling for the plug-in sweep.

Floating-point identities are bounded by a few ulps (EPS) of the size of what is rounded;
sums computed once by BLAS (np.linalg.norm) and once by numpy's own reduction by 1e-12
(measured: under one ulp). pytest.approx is given abs=0: its default absolute 1e-12 would
otherwise dominate values of 1e-4 m.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bench import scenarios
from bench.analysis import metrics
from bench.app import runner, sweeps, truth
from bench.app.cli import main
from bench.config import DOF_NAMES, DT
from bench.ns import loads

ROOT = Path(__file__).resolve().parents[1]
T = 4096
EPS = np.finfo(float).eps
#: Rounding of a pairwise numpy sum of T squares computed in another order: log2(T) = 12 ulps.
SUM_ULPS = 16 * EPS


def _signals(seed: int = 0):
    rng = np.random.default_rng(seed)
    t = np.arange(T) * DT
    q_ref = 0.01 * np.sin(2 * np.pi * np.outer(t, [0.4, 0.5, 0.6, 0.7, 0.8, 0.9]))
    q_ns = q_ref + 1e-4 * rng.standard_normal((T, 6))
    q_ps_true = q_ns + 2e-4 * rng.standard_normal((T, 6))
    q_ps = q_ps_true + 1e-3 * rng.standard_normal((T, 6))
    lam_ps = 1742.0 + 10 * rng.standard_normal((T, 4))
    return t, q_ns, q_ps, -lam_ps, lam_ps, q_ref, q_ps_true


def test_indices_against_the_truth_match_numpy_by_hand():
    t, q_ns, q_ps, lam_ns, lam_ps, q_ref, q_true = _signals()
    m = metrics.compute_metrics(t, q_ns, q_ps, lam_ns, lam_ps, q_ref=q_ref, q_ps_true=q_true,
                                load_onset=0.5)
    e = q_ns - q_ref
    # RMS and peaks: measured identical to these formulas (0 ulp). Through np.linalg.norm's
    # BLAS dot: measured at most 0.73 ulp (J2_true, overall)
    for c, name in enumerate(DOF_NAMES):
        assert m["reference_error_rms"][name] == pytest.approx(np.sqrt(np.mean(e[:, c] ** 2)),
                                                               rel=SUM_ULPS, abs=0)
        assert m["reference_error_peak"][name] == pytest.approx(np.abs(e[:, c]).max(),
                                                                rel=EPS, abs=0)
        j2t = 100 * np.linalg.norm(q_ns[:, c] - q_true[:, c]) / np.linalg.norm(q_ns[:, c])
        assert m["J2_true"][name] == pytest.approx(j2t, rel=1e-12, abs=0)
    for key, part in (("translation", e[:, :3]), ("rotation", e[:, 3:])):
        norms = np.linalg.norm(part, axis=1)
        assert m["reference_error_rms"][key] == pytest.approx(np.sqrt(np.mean(norms ** 2)),
                                                              rel=SUM_ULPS, abs=0)
        assert m["reference_error_peak"][key] == pytest.approx(norms.max(), rel=4 * EPS, abs=0)
    overall = 100 * np.linalg.norm(e) / np.linalg.norm(q_ref)
    assert m["reference_error"]["overall"] == pytest.approx(overall, rel=1e-12, abs=0)
    # J2 on the true pose sees the coupling, not the 1e-3 sensor noise of the measured one:
    # measured J2_true 2.83 % = 0.198 of J2 14.3 %
    assert m["J2_true"]["overall"] < m["J2"]["overall"] / 3
    assert m["null_reasons"] == {}
    assert "q_ps_true" in m["signals"]["J2_true"] and "q_ref" in m["signals"]["reference_error"]


def test_percentages_are_null_before_the_load_acts_and_below_the_floor():
    t, q_ns, q_ps, lam_ns, lam_ps, q_ref, q_true = _signals()
    early = metrics.compute_metrics(t, q_ns, q_ps, lam_ns, lam_ps, q_ref=q_ref,
                                    q_ps_true=q_true, load_onset=t[-1] + DT)
    assert all(v is None for v in early["reference_error"].values())
    assert all(v is None for v in early["J2_true"].values())
    assert "before the load acts" in early["null_reasons"]["reference_error"]["overall"]
    assert early["reference_error_rms"]["x"] is not None  # absolute errors stay meaningful
    # a truth channel at rest (1e-9 m, as z before the pulse) is left out of "overall"
    q_ref[:, 2] = 1e-9
    q_ns[:, 2] = 1e-9 + 1e-7
    m = metrics.compute_metrics(t, q_ns, q_ps, lam_ns, lam_ps, q_ref=q_ref, q_ps_true=q_true)
    assert m["reference_error"]["z"] is None
    assert "below the floor" in m["null_reasons"]["reference_error"]["z"]
    kept = [c for c in range(6) if c != 2]
    e = (q_ns - q_ref)[:, kept]
    # BLAS dot against numpy's sum: measured 0.72 ulp
    assert m["reference_error"]["overall"] == pytest.approx(
        100 * np.linalg.norm(e) / np.linalg.norm(q_ref[:, kept]), rel=1e-12, abs=0)


def test_a_run_that_stops_before_the_pulse_reports_null_with_the_reason(tmp_path):
    scenario = scenarios.load("ideal", ["run.duration=0.5"])
    out = runner.execute(scenario, tmp_path / "run", plots=False)
    saved = json.loads((tmp_path / "run" / "metrics.json").read_text())
    for m in (out, saved):
        assert m["reference_error"]["overall"] is None and m["J2_true"]["overall"] is None
        assert "before the load acts (t = 2 s)" in m["null_reasons"]["reference_error"]["x"]
        assert m["reference_error_rms"]["translation"] is not None
    from bench.analysis.results import format_metrics_table

    table = format_metrics_table(saved)
    assert "reference_error null" in table and "ref. RMS [mm|mrad]" in table


# -- load cases ------------------------------------------------------------------------------
def _load(kind: str, *extra: str, duration: float = 6.0):
    return scenarios.load("ideal", [f"ns.load_kind={kind}", f"run.duration={duration}", *extra])


def test_multisine_and_pulse_train_match_their_formulas():
    s = _load("multisine", "ns.load_ramp=0")
    t = np.arange(s.steps + 1) * DT
    f = loads.history(s, t)
    freqs = s.ns.load_frequencies
    n = len(freqs)
    gamma = sum(np.sin(2 * np.pi * fi * t - np.pi * i * (i - 1) / n)
                for i, fi in enumerate(freqs, start=1)) / n
    # to the rounding of the sines' phases (up to 2 pi 2.2 Hz 6 s = 83 rad); measured: identical
    phase = 2 * np.pi * max(freqs) * t[-1]
    np.testing.assert_allclose(f[:, 0], 300.0 * gamma, rtol=0, atol=2 * EPS * phase * 300.0)
    np.testing.assert_allclose(f[:, 1], 150.0 * gamma, rtol=0, atol=2 * EPS * phase * 150.0)
    s = _load("pulse_train", "ns.load_count=3", "ns.load_period=1.5")
    centres = np.array([2.0, 3.5, 5.0])
    f = loads.history(s, centres)
    own = np.exp(-0.5 * ((centres[:, None] - centres[None, :]) / 0.25) ** 2).sum(axis=1)
    np.testing.assert_allclose(f[:, 0], 300.0 * own, rtol=4 * EPS)  # measured: identical
    assert f.shape == (3, 2)


def test_table_lookup_is_exact_on_the_grid_and_linear_between():
    force = np.column_stack([np.arange(10.0) ** 2, -np.arange(10.0)])
    lp = loads.table_vector(force)
    for j in range(10):
        assert loads.external_load(lp, j * loads.TABLE_STEP) == (force[j, 0], force[j, 1])
    fx, fy = loads.external_load(lp, 2.25 * loads.TABLE_STEP)
    # one rounding of the interpolation at most; measured: exact (dyadic values)
    assert fx == pytest.approx(4 + 0.25 * 5, rel=EPS, abs=0)
    assert fy == pytest.approx(-2.25, rel=EPS, abs=0)
    assert loads.external_load(lp, 100.0) == (81.0, -9.0)  # held after the end


def test_pulse_stays_analytic_and_equals_its_table_on_the_grid():
    s = scenarios.load("mujoco")
    lp = loads.load_vector(s)
    assert lp[0] == loads.PULSE and len(lp) == 5
    t = loads.table_times(s.steps)
    tabulated = loads.table_vector(np.column_stack([300.0 * loads.shape(s, t),
                                                    150.0 * loads.shape(s, t)]))
    k = np.arange(0, s.steps, 97)
    analytic = np.array([loads.external_load(lp, kk * DT) for kk in k])
    table = np.array([loads.external_load(tabulated, kk * DT) for kk in k])
    # numpy's exp against math.exp: measured at most 1.35 ulp (3.0e-16)
    np.testing.assert_allclose(table, analytic, rtol=8 * EPS, atol=1e-300)


def test_random_load_is_seeded_and_band_limited():
    s = _load("random", "ns.load_band=[0.5, 2.0]", duration=20.0)
    t = np.arange(s.steps) * DT
    f = loads.history(s, t)[:, 0]
    again = loads.history(_load("random", "ns.load_band=[0.5, 2.0]", duration=20.0), t)[:, 0]
    other = loads.history(_load("random", "ns.load_band=[0.5, 2.0]", "run.seed=1",
                                duration=20.0), t)[:, 0]
    own_seed = loads.history(_load("random", "ns.load_band=[0.5, 2.0]", "ns.load_seed=1",
                                   duration=20.0), t)[:, 0]
    np.testing.assert_array_equal(f, again)
    assert not np.allclose(f, other)
    np.testing.assert_array_equal(own_seed, other)  # ns.load_seed = 1 is run.seed = 1's stream
    steady = f[t >= s.ns.load_ramp]
    # unit RMS x load_x; measured 301.07 N (0.36 % off, the draw's RMS after the fade-in)
    assert np.sqrt(np.mean(steady ** 2)) == pytest.approx(300.0, rel=0.01)
    # the run's record, Hann-windowed (it is not periodic over the run): power above 3 Hz
    power = np.abs(np.fft.rfft(f * np.hanning(len(f)))) ** 2
    freq = np.fft.rfftfreq(len(f), DT)
    assert power[freq > 3.0].sum() / power.sum() < 3e-9  # measured 1.45e-9
    # the table itself (no fade-in) holds nothing above the band but the rounding of its three
    # FFTs: measured power 1.6e-31, an amplitude of 1.8 ulp of the RMS
    table = loads.load_vector(_load("random", "ns.load_band=[0.5, 2.0]", "ns.load_ramp=0",
                                    duration=20.0))
    g = table[loads.TABLE_HEADER:loads.TABLE_HEADER + int(table[2])]
    power = np.abs(np.fft.rfft(g)) ** 2
    freq = np.fft.rfftfreq(len(g), loads.TABLE_STEP)
    assert np.sqrt(power[freq > 2.0 + 1e-6].sum() / power.sum()) < 6 * EPS


@pytest.mark.parametrize("content, message", [
    ("t,fx\n0,1\n1,2\n", "3 columns"),
    ("0,1,2\n0.5,1,2\n0.4,1,2\n", "strictly increasing"),
    ("0,1,2\n1,nan,2\n", "NaN"),
    (None, "does not exist"),
])
def test_load_file_errors_exit_2_naming_the_field(tmp_path, capsys, content, message):
    path = tmp_path / "load.csv"
    if content is not None:
        path.write_text(content)
    code = main(["run", "ideal", "--set", "ns.load_kind=file", "--set", f"ns.load_file={path}",
                 "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "ns.load_file" in err and message in err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_load_file_npz_shape_error_through_the_cli(tmp_path):
    path = tmp_path / "load.npz"
    np.savez(path, t=np.arange(5.0), force=np.zeros((5, 3)))
    proc = subprocess.run([sys.executable, "-m", "bench", "run", "ideal", "--set",
                           "ns.load_kind=file", "--set", f"ns.load_file={path}", "--out",
                           str(tmp_path / "out")], cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "ns.load_file" in lines[0] and "(T, 2)" in lines[0]


def test_load_file_is_interpolated(tmp_path):
    path = tmp_path / "load.csv"
    path.write_text("# t [s], f_x [N], f_y [N]\nt,fx,fy\n0,0,0\n1,100,-50\n3,100,50\n")
    s = _load("file", f"ns.load_file={path}", duration=4.0)
    times = np.array([0.0, 0.5, 1.0, 2.0, 3.5])
    # two roundings of 100 N at most; measured: exact
    np.testing.assert_allclose(loads.history(s, times),
                               [[0, 0], [50, -25], [100, -50], [100, 0], [100, 50]],
                               rtol=0, atol=4 * EPS * 100.0)
    # |f| reaches half its peak (hypot(100, 50) / 2) at t = 0.5 s, to one step of the table;
    # measured: exactly 0.5 s
    assert loads.onset(s) == pytest.approx(0.5, rel=0, abs=loads.TABLE_STEP)


# -- the league sweep ------------------------------------------------------------------------
def test_coordinators_sweep_takes_its_kinds_from_the_registry(monkeypatch):
    from bench import config, coordinators

    sweep = sweeps.load("coordinators")
    variants = sweeps.coordinator_variants(scenarios.load("mujoco"))
    entries = sweeps.coordinator_entries()
    assert len(sweep.cases) == len(variants) * len(entries) and sweep.league
    assert {s.controller.kind for s in sweep.scenarios} == set(coordinators.BUILDERS)
    by_id = dict(zip((c.id for c in sweep.cases), sweep.scenarios))
    assert by_id["delay_plus15-regulation"].transfer.delay_steps == (38, 32, 30, 22, 27, 28)
    assert by_id["delay_minus15-regulation"].transfer.delay_steps == (8, 2, 0, 0, 0, 0)
    assert by_id["cords_hysteretic-regulation"].cords.hysteresis == 1.0
    assert by_id["noise_off-regulation_daqp"].sensors.enabled is False
    # 2 x the default 2e-5; measured: exactly 4e-5
    assert by_id["noise_double-regulation"].sensors.pose_noise == pytest.approx(4e-5, rel=EPS,
                                                                                abs=0)
    assert by_id["load_random-regulation"].ns.load_kind == "random"
    assert by_id["default-regulation_daqp"].controller.backend == "daqp"
    # a kind registered later (another branch's baseline) joins without touching the sweep
    monkeypatch.setitem(coordinators.BUILDERS, "naive_test", ("a test kind", None))
    monkeypatch.setattr(config, "COORDINATOR_KINDS", (*config.COORDINATOR_KINDS, "naive_test"))
    grown = sweeps.load("coordinators")
    assert len(grown.cases) == len(variants) * (len(entries) + 1)
    assert "default-naive_test" in {c.id for c in grown.cases}


def test_league_markdown_ranks_by_reference_error():
    sweep = sweeps.coordinators_sweep(1.0, variants=["default", "noise_off"])
    rows = []
    for case, value in zip(sweep.cases, (3.0, None, 1.0, 2.0)):
        row = sweeps.failed_row("x") if value is None else {
            "status": "completed", "stable": True, "error": "", "reference_error_null": "",
            **{c: 0.5 for _, _, c, _, _ in sweeps.METRIC_COLUMNS}, "reference_error": value}
        rows.append({"id": case.id, "label": case.label, "controller.kind": "regulation",
                     "controller.backend": "daqp" if "daqp" in case.id else "closed_form", **row})
    text = sweeps.format_markdown(sweep, rows)
    table = [ln for ln in text.splitlines() if ln.startswith("| ") and "sensors off" in ln
             or "mujoco scenario |" in ln]
    ranks = [ln.split(" | ")[0] for ln in table]
    assert ranks == ["| 1", "| 2", "| 3", "| -"]
    assert "ref. RMS transl. [mm]" in text and "J2 true pose overall [%]" in text
    assert "| regulation/closed_form | 2.000 |" in text  # median of 3.0 and 1.0


NAIVE = '''
import numpy as np


class Naive:
    """u_ps = q_ns (no delay compensation), u_ns = -lam_ps (eq. (18))."""

    def __init__(self, scenario):
        self.u_ps, self.u_ns = np.zeros(6), np.zeros(4)

    def reset(self):
        self.u_ps[:] = 0.0
        self.u_ns[:] = 0.0

    def step(self, q_ps, qd_ps, lam_ps, q_ns, qd_ns, lam_ns, ns_terms, G):
        self.u_ps[:] = q_ns
        self.u_ns[:] = -lam_ps
        return self.u_ps, self.u_ns
'''


def test_a_sweep_file_grids_over_controller_kind_with_a_plugin(tmp_path):
    plugin = tmp_path / "naive.py"
    plugin.write_text(NAIVE)
    sweep_file = tmp_path / "mine.toml"
    sweep_file.write_text(
        '[sweep]\nbase = "ideal"\n[sweep.set]\n"run.duration" = 0.6\n"ns.pulse_center" = 0.3\n'
        '"ns.pulse_width" = 0.05\n[sweep.grid]\n'
        f'"controller.kind" = ["regulation", "{plugin}:Naive"]\n')
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "bench", "sweep", str(sweep_file), "--out",
                           str(out), "--workers", "1", "--quiet"], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with open(out / "summary.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [r["controller.kind"] for r in rows] == ["regulation", f"{plugin}:Naive"]
    for r in rows:
        assert r["status"] == "completed" and float(r["reference_error"]) > 0
        assert float(r["reference_error_rms_translation_m"]) > 0 and r["J2_true"]
    # the naive coupling, without delay compensation, is further from the truth: measured
    # J2_true 27.3 % against 6.3e-4 % (4.3e4 times)
    assert float(rows[1]["J2_true"]) > 2e4 * float(rows[0]["J2_true"])
    assert (out / "summary.png").stat().st_size > 0


def test_league_sweep_end_to_end(tmp_path):
    sweep = sweeps.coordinators_sweep(0.6, variants=["default"],
                                      kinds=["regulation", "regulation_daqp"],
                                      fixed={"ns.pulse_center": 0.3, "ns.pulse_width": 0.05})
    rows = sweeps.run_sweep(sweep, tmp_path, workers=2)
    assert [r["status"] for r in rows] == ["completed", "completed"]
    text = (tmp_path / "summary.md").read_text()
    # N = 1, no bound active: DAQP returns the closed form's minimiser (a tie shares rank 1)
    assert text.count("| 1 | regulation/") + text.count("| 2 | regulation/") == 2
    assert text.count("| 1 | regulation/") >= 1
    with open(tmp_path / "summary.csv") as handle:
        csv_rows = list(csv.DictReader(handle))
    values = [float(r["reference_error"]) for r in csv_rows]
    assert values == sorted(values) and {"variant", "controller.kind"} <= set(csv_rows[0])
    again, reread = sweeps.read_sweep(tmp_path)
    assert again.league and [r["reference_error"] for r in reread] == \
        [r["reference_error"] for r in rows]
    assert (tmp_path / "summary.png").stat().st_size > 0


def test_the_truth_is_computed_once_per_distinct_plant(tmp_path, monkeypatch):
    calls = []
    truth_of = runner.truth_of
    monkeypatch.setattr(truth, "truth_of", lambda s, *a: calls.append(s) or truth_of(s, *a))
    base = ["run.duration=0.6", "ns.pulse_center=0.3", "ns.pulse_width=0.05"]
    # In this process (the truth beside the loop runs in a child, tests/test_runner_parallel.py).
    plain = runner.execute(scenarios.load("ideal", base), plots=False, parallel_truth=False)
    cached = [runner.execute(scenarios.load("ideal", [*base, *extra]), plots=False,
                             truth_cache=tmp_path, parallel_truth=False)
              for extra in ([], ["controller.horizon=3"], ["cords.stiffness=12000"])]
    assert len(calls) == 1 + 2  # uncached; then one per distinct plant (the cords differ)
    assert cached[0]["reference_error"] == plain["reference_error"]
    assert cached[1]["reference_error"] != plain["reference_error"]  # another coordinator
    assert len(list(tmp_path.glob("*.npz"))) == 2


def _perturbed(section: str, name: str, value):
    """A valid different value of a field, or None when the test cannot make one."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return value * 1.1 + 1 if isinstance(value, float) else value + 1
    return None


def test_the_truth_key_follows_exactly_what_the_truth_depends_on():
    """Every field of the NS (with its load) and the cords, the duration, the seed and the
    plant change the key; no field of the coordinator, transfer system, sensors, hexapod,
    interlocks or faults does (the truth is the box hanging from the cords)."""
    import dataclasses

    from bench.errors import ConfigError

    base = scenarios.load("mujoco")
    key = runner.truth_key(base)
    checked = {"in": 0, "out": 0}
    for section in ("ns", "cords", "controller", "transfer", "sensors", "hexapod",
                    "interlocks", "faults"):
        for f in dataclasses.fields(getattr(base, section)):
            value = _perturbed(section, f.name, getattr(getattr(base, section), f.name))
            if value is None:
                continue
            try:
                other = scenarios.replace(base, {section: {f.name: value}})
            except ConfigError:
                continue                    # out of range or inconsistent: not a scenario
            changed = runner.truth_key(other) != key
            depends = section in ("ns", "cords")
            assert changed == depends, f"{section}.{f.name}"
            checked["in" if depends else "out"] += 1
    for table in ({"run": {"duration": 5.0}}, {"run": {"seed": 3}}, {"run": {"plant": "ideal"}}):
        assert runner.truth_key(scenarios.replace(base, table)) != key, table
    # measured: 20 fields in, 73 out (21 that _perturbed cannot change, 10 rejected as invalid)
    assert checked["in"] >= 18 and checked["out"] >= 65, checked
