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

The key is the sources only, not where they are: numba's own locator names a kernel's folder
by a hash of the absolute path of its module, so a second checkout (or a second venv) of the
same commit would compile everything again. :class:`SourceTreeLocator`, put first in numba's
locator list, files the kernels of these packages under their path relative to the root
(``<digest>/bench/loop/``) with numba's content-hash source stamp, so any copy of the same
sources loads the kernels another copy compiled. Kernels of other packages keep numba's
locators.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

import numba
from numba.core import caching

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


def package_root() -> Path:
    """The folder that holds :data:`PACKAGES` (the checkout, or site-packages)."""
    return Path(__file__).resolve().parents[1]


def relative_source(py_file: str | os.PathLike, root: Path | None = None) -> Path | None:
    """``py_file`` relative to ``root`` (:func:`package_root`) when it is a module of one of
    :data:`PACKAGES`, else None."""
    root = package_root() if root is None else root
    try:
        rel = Path(py_file).resolve().relative_to(root)
    except ValueError:
        return None
    return rel if rel.parts and rel.parts[0] in PACKAGES else None


def holds_kernels(folder: str | os.PathLike | None = None) -> bool:
    """Whether numba's cache folder (default: the one numba uses now) holds any compiled
    kernel: False on a cold start, when the run compiles them all."""
    path = Path(numba.config.CACHE_DIR if folder is None else folder)
    return path.is_dir() and any(path.rglob("*.nbi"))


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
    _install_locator()
    return folder


class SourceTreeLocator(caching._CacheLocator):
    """numba cache locator: kernels of :data:`PACKAGES` in ``CACHE_DIR/<the module's folder
    relative to the root>``, stamped by the SHA-256 of their module (numba 0.68's own stamp;
    older numbas stamp by modification time, which a fresh checkout changes)."""

    def __init__(self, py_func, py_file, rel: Path):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._cache_path = os.path.join(numba.config.CACHE_DIR, *rel.parent.parts)

    def get_cache_path(self):
        return self._cache_path

    def get_source_stamp(self):
        return hashlib.sha256(Path(self._py_file).read_bytes()).digest()

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        if not numba.config.CACHE_DIR or not os.path.isfile(py_file):
            return None
        rel = relative_source(py_file)
        if rel is None:
            return None            # another package's kernel: numba's own locators
        self = cls(py_func, py_file, rel)
        try:
            self.ensure_cache_path()
        except OSError:
            return None
        return self


def _install_locator() -> None:
    """Put :class:`SourceTreeLocator` first in numba's list of cache locators, once (numba's
    extension point; ``$NUMBA_CACHE_LOCATOR_CLASSES``, if set, still replaces the list)."""
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")
    if SourceTreeLocator not in impl._locator_classes:
        impl._locator_classes = [SourceTreeLocator, *impl._locator_classes]
