"""numba's on-disk cache, keyed by the source of every compiled module.

numba invalidates a cached kernel only when the file that defines it changes, not when a
kernel it calls from another module changes: after an edit of ``bench/ns/model.py``, the cached
loop kernels of ``bench/loop/kernels.py`` would go on running the old NS code, silently.
This module points numba's cache at a folder named by a hash of the sources of the packages
that compile kernels (``bench``, ``controllers`` and ``models``, with their subpackages), so that any change
of any of them starts a fresh cache and a stale kernel can never be loaded:

    <base>/<16 hex digits of the sources' SHA-256>/

``<base>`` is ``$NUMBA_CACHE_DIR`` if set (e.g. an empty folder for a cold start), else
``$XDG_CACHE_HOME/rtht-bench/numba`` (``~/.cache/rtht-bench/numba``). Folders of other
versions unused for :data:`KEEP_DAYS` days are removed. Hashing the ~1 MB of sources takes a
few milliseconds at import. Both ``controllers`` and ``bench`` call :func:`use_versioned_cache`
before they define any kernel.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

#: The packages whose modules (subpackages included) define or inline compiled kernels,
#: relative to the repository (or site-packages) root that holds this package.
PACKAGES = ("bench", "controllers", "models")
#: Days a cache folder of another source version is kept after its last use.
KEEP_DAYS = 30


def source_digest(root: Path | None = None) -> str:
    """16 hex digits of the SHA-256 of every ``*.py`` of :data:`PACKAGES` and their
    subpackages, names included."""
    root = Path(__file__).resolve().parents[1] if root is None else root
    digest = hashlib.sha256()
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            digest.update(f"{path.relative_to(root).as_posix()}\0".encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_base() -> Path:
    """Where the versioned cache folders live."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    home = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(home) / "rtht-bench" / "numba"


def _prune(base: Path, keep: str) -> None:
    cutoff = time.time() - KEEP_DAYS * 86400
    for folder in base.iterdir():
        if folder.name != keep and folder.is_dir() and len(folder.name) == 16:
            try:
                if folder.stat().st_mtime < cutoff:
                    shutil.rmtree(folder, ignore_errors=True)
            except OSError:
                pass


def use_versioned_cache() -> Path | None:
    """Point numba's cache at the folder of this source version; return it (None if the
    folder cannot be created: numba then caches beside the sources, as it does by default)."""
    import numba

    folder = cache_base() / source_digest()
    if str(numba.config.CACHE_DIR) == str(folder):
        return folder
    try:
        folder.mkdir(parents=True, exist_ok=True)
        os.utime(folder)                  # marks it used, for the pruning of old versions
        _prune(folder.parent, folder.name)
    except OSError:
        return None
    numba.config.CACHE_DIR = str(folder)
    return folder
