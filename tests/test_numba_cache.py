"""numba's cache folder is keyed by the sources of every kernel module (controllers/numba_cache.py):
an edit of one module (whose kernels others inline) moves every kernel to a fresh cache."""

from __future__ import annotations

import shutil
from pathlib import Path

import numba
import pytest

from controllers import numba_cache

ROOT = Path(__file__).resolve().parents[1]


def _copy_sources(dest: Path) -> None:
    for package in numba_cache.PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            target = dest / path.relative_to(ROOT)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(path, target)


def test_an_edit_of_any_kernel_module_changes_the_cache_folder(tmp_path):
    _copy_sources(tmp_path)
    before = numba_cache.source_digest(tmp_path)
    assert before == numba_cache.source_digest(ROOT)        # the same sources, the same key
    ns = tmp_path / "bench" / "ns" / "model.py"
    ns.write_text(ns.read_text() + "\n# an edit\n")
    assert numba_cache.source_digest(tmp_path) != before
    ns.write_text(ns.read_text().removesuffix("\n# an edit\n"))
    assert numba_cache.source_digest(tmp_path) == before


def test_the_package_points_numba_at_the_versioned_folder(tmp_path, monkeypatch):
    assert numba.config.CACHE_DIR.endswith(numba_cache.source_digest())
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(numba.config, "CACHE_DIR", numba.config.CACHE_DIR)
    folder = numba_cache.use_versioned_cache()
    assert folder == tmp_path / numba_cache.source_digest() and folder.is_dir()
    assert numba.config.CACHE_DIR == str(folder)


def test_compile_ahead_forks_only_into_a_cold_cache(tmp_path, monkeypatch):
    """bench/app/workers.py compile_ahead: no child for a monolithic plant, nor when the cache
    folder already holds a kernel (a warm or partly warm cache loads, it does not compile)."""
    from bench import scenarios
    from bench.app import workers

    monkeypatch.setattr(numba.config, "CACHE_DIR", str(tmp_path))
    assert workers._cache_is_empty()
    (tmp_path / "bench_0123").mkdir()
    (tmp_path / "bench_0123" / "ns.prediction_terms-132.py311.nbi").write_bytes(b"")
    assert not workers._cache_is_empty()
    assert workers.compile_ahead(scenarios.load("ideal")) is None
    assert workers.compile_ahead(scenarios.load("reference")) is None


@pytest.mark.slow
def test_a_cold_run_equals_a_warm_run_to_the_bit(tmp_path):
    """A first run in an empty cache (its coordinator's kernels compiled by a forked child,
    bench/app/workers.py compile_ahead) and a second run that loads everything from that cache:
    every series of timeseries.npz but the controller's wall-clock time is identical."""
    import os
    import subprocess
    import sys

    import numpy as np

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(ROOT)}
    for name in ("cold", "warm"):
        proc = subprocess.run([sys.executable, "-m", "bench", "run", "mujoco", "--quiet",
                               "--set", "run.duration=1", "--out", str(tmp_path / name)],
                              cwd=ROOT, env=env, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, proc.stderr
    assert any((tmp_path / "cache").rglob("closed_form.closed_form_step-*.nbi"))
    with np.load(tmp_path / "cold" / "timeseries.npz") as cold, \
            np.load(tmp_path / "warm" / "timeseries.npz") as warm:
        assert sorted(cold.files) == sorted(warm.files)
        for key in cold.files:
            if key != "controller_time_us":
                assert np.array_equal(cold[key], warm[key], equal_nan=True), key


_KERNEL = '''
from controllers import numba_cache

numba_cache.use_versioned_cache()

import numba  # noqa: E402


@numba.njit(cache=True)
def twice(x):
    return 2.0 * x
'''
_CALL = ("import bench.kernel as k; k.twice(1.0); s = k.twice.stats; "
         "print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))")


def _package_copy(root: Path) -> Path:
    """A package root of this module and one kernel, as a checkout lays them out."""
    for package in ("bench", "controllers", "models"):
        (root / package).mkdir(parents=True)
        (root / package / "__init__.py").write_text("")
    shutil.copy(ROOT / "controllers" / "numba_cache.py", root / "controllers")
    (root / "bench" / "kernel.py").write_text(_KERNEL)
    return root


def _hits_and_misses(root: Path, cache: Path) -> tuple[int, int]:
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(root)}
    proc = subprocess.run([sys.executable, "-c", _CALL], cwd=root, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    hits, misses = proc.stdout.split()
    return int(hits), int(misses)


def test_a_second_checkout_of_the_same_sources_loads_the_kernels_the_first_compiled(tmp_path):
    """Two copies of the same sources in two folders share one cache folder: the second
    compiles nothing (numba's own locator would key it by the first copy's path); an edit
    of the copy's kernel module compiles again."""
    cache = tmp_path / "cache"
    first = _package_copy(tmp_path / "checkout-a")
    second = _package_copy(tmp_path / "elsewhere" / "checkout-b")
    assert _hits_and_misses(first, cache) == (0, 1)        # cold: compiled
    assert _hits_and_misses(second, cache) == (1, 0)       # the other checkout: loaded
    kernel = second / "bench" / "kernel.py"
    kernel.write_text(kernel.read_text().replace("2.0 * x", "3.0 * x"))
    assert _hits_and_misses(second, cache) == (0, 1)       # other sources: compiled again


def test_the_cache_of_a_module_is_filed_by_its_path_in_the_package():
    assert numba_cache.relative_source(ROOT / "bench" / "loop" / "kernels.py") == \
        Path("bench/loop/kernels.py")
    assert numba_cache.relative_source(numba.__file__) is None     # numba's own: its locators
