"""numba's cache folder is keyed by the sources of every kernel module (controllers/numba_cache.py):
an edit of one module (whose kernels others inline) moves every kernel to a fresh cache."""

from __future__ import annotations

import shutil
from pathlib import Path

import numba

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
