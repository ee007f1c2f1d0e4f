"""An output folder for one run or sweep: checked up front, locked while written, swapped in whole.

:class:`OutputFolder` does, in order, before anything is simulated:

1. checks the path: its parent can be created and written, the name fits the filesystem
   (NAME_MAX), an existing target is a directory, and empty unless ``force``;
2. takes an exclusive lock, ``flock`` on ``<parent>/.rtht-lock-<name digest>`` (the lock file
   holds the holder's pid and command line); a second writer of the same folder, ``--force``
   included, is refused with exit 2 naming the holder. The kernel drops the lock when its
   holder dies, SIGKILL included, so a stale lock file never blocks;
3. creates a staging folder ``<parent>/.rtht-stage-<random>`` beside the target, and checks
   that the estimated output fits (file-size limit, free space; bench/limits.py) by writing
   and removing a probe file in it.

The run writes into :attr:`OutputFolder.stage`; :meth:`OutputFolder.commit` then swaps it
in: ``renameat2(RENAME_EXCHANGE)`` exchanges the staging folder and an existing target in
one atomic step (falling back to two renames where the call is missing), and the old run
is removed. A reader therefore sees the whole old run or the whole new one, and a run that
fails or is killed before the commit leaves the old one intact (its staging folder is left
beside it and named on stderr, or removed on a clean failure).
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import hashlib
import os
import shutil
import stat
import sys
import tempfile
from pathlib import Path

from bench.errors import ConfigError

LOCK_PREFIX = ".rtht-lock-"
STAGE_PREFIX = ".rtht-stage-"
OLD_PREFIX = ".rtht-old-"
#: Bytes of the probe file written into the staging folder up front (assumed: enough to
#: find a read-only or full filesystem, small enough to be instant).
PROBE_BYTES = 64 << 10
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


class OutputLocked(ConfigError):
    """Another process is writing the same output folder."""

    def __init__(self, path: Path, holder: str) -> None:
        super().__init__("--out", f"{str(path)!r} is being written by another rtht process "
                                  f"({holder}); wait for it or choose another --out")


def _lock_path(target: Path) -> Path:
    digest = hashlib.sha1(target.name.encode("utf-8", "surrogateescape")).hexdigest()[:16]
    return target.parent / f"{LOCK_PREFIX}{digest}"


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux renameat2); False where it is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _where(given: Path) -> Path:
    """The folder a run really writes for ``--out given``; ConfigError (``--out``) for a
    folder that cannot be swapped in whole.

    - a symbolic link to a folder: the folder it points to (the link is kept and then
      shows the new run); a link to anything else, or to nothing, is refused;
    - ``.``, ``..`` and names ending in them: the folder they name (absolute);
    - refused: a mount point (a container volume, a tmpfs: it cannot be renamed, so a
      staging folder cannot be swapped onto it; give a folder inside it), a folder on a
      read-only filesystem, and the working directory or a folder holding it (swapping it
      would take the working directory from under the command and its shell).
    """
    try:
        return _resolved(given)
    except OSError as exc:  # a name too long, a part of the path that cannot be read
        raise ConfigError("--out", f"{str(given)!r:.200}: {exc.strerror or exc}") from None


def _resolved(given: Path) -> Path:
    target = given
    if given.is_symlink():
        real = Path(os.path.realpath(given))
        if not real.is_dir():
            raise ConfigError("--out", f"{str(given)!r} is a symbolic link to {str(real)!r}, "
                                       "which is not a directory")
        target = real
    elif given.name in ("", ".", ".."):
        target = Path(os.path.abspath(given))
    if target.is_dir():
        try:
            read_only = bool(os.statvfs(target).f_flag & os.ST_RDONLY)
        except OSError:
            read_only = False
        if read_only:
            raise ConfigError("--out", f"{str(given)!r} is on a read-only filesystem")
        if os.path.ismount(target):
            raise ConfigError("--out", f"{str(given)!r} is a mount point, which a finished run "
                                       "cannot be swapped onto; give a folder inside it, e.g. "
                                       f"{str(given / 'run')!r}")
        here, there = os.path.realpath(os.getcwd()), os.path.realpath(target)
        if os.path.commonpath([here, there]) == there:
            raise ConfigError("--out", f"{str(given)!r} is the working directory or holds it; "
                                       "a run is swapped in whole and would take it from under "
                                       "you; give a folder inside it")
    return target


class OutputFolder:
    """The output folder ``path`` of one writer; see the module docstring.

    ``need`` is the estimated number of bytes the run writes (checked against the file-size
    limit and the free space).
    """

    def __init__(self, path: str | os.PathLike, force: bool = False, need: int = 0) -> None:
        self.target = _where(Path(path))
        self.force = force
        self._lock_fd: int | None = None
        self.stage: Path | None = None
        try:
            self._open(need)
        except BaseException:
            self.discard()
            self.release()
            raise

    # -- up front ------------------------------------------------------------------------
    def _open(self, need: int) -> None:
        from bench import limits

        target = self.target
        name = os.fsencode(target.name or str(target))
        if len(name) > 255 - len(STAGE_PREFIX):
            raise ConfigError("--out", f"the folder name is {len(name)} bytes long; at most "
                                       f"{255 - len(STAGE_PREFIX)} are supported")
        if target.exists() and not target.is_dir():
            raise ConfigError("--out", f"{str(target)!r} exists and is not a directory")
        parent = target.parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError):
            raise ConfigError("--out", f"cannot create {str(parent)!r}: a part of the path is "
                                       "not a directory") from None
        except OSError as exc:
            raise ConfigError("--out", f"cannot create {str(parent)!r}: {exc.strerror}") from None
        self._lock()
        if target.is_dir() and not self.force and any(target.iterdir()):
            from bench.analysis.results import OutputExistsError

            raise OutputExistsError(target)
        try:
            self.stage = Path(tempfile.mkdtemp(prefix=STAGE_PREFIX, dir=parent))
            os.chmod(self.stage, 0o755)
        except OSError as exc:
            raise ConfigError("--out", f"cannot write in {str(parent)!r}: {exc.strerror}") from None
        limits.check_output_space(self.stage, need)
        probe = self.stage / ".probe"
        try:
            with open(probe, "wb") as handle:
                handle.write(b"\0" * min(PROBE_BYTES, max(need, 1)))
                handle.flush()
                os.fsync(handle.fileno())
            probe.unlink()
        except OSError as exc:
            raise ConfigError("--out", f"cannot write in {str(parent)!r}: {exc.strerror}") from None

    def _lock(self) -> None:
        path = _lock_path(self.target)
        # Never through a link, never a FIFO or device, never a file with other names: a lock
        # file planted in a shared folder (/tmp) must not make this run write someone's file.
        flags = (os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_NOCTTY
                 | os.O_CLOEXEC)
        try:
            fd = os.open(path, flags, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise ConfigError("--out", f"the lock file {str(path)!r} is a symbolic link; "
                                           "refusing to follow it (remove it if it is yours)"
                                  ) from None
            raise ConfigError("--out", f"cannot write in {str(self.target.parent)!r}: "
                                       f"{exc.strerror}") from None
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
            os.close(fd)
            raise ConfigError("--out", f"the lock file {str(path)!r} is not a plain file of its "
                                       "own (a special file or a hard link); refusing to write "
                                       "it (remove it if it is yours)")
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 400, 0).decode("utf-8", "replace").strip() or "unknown pid"
            os.close(fd)
            raise OutputLocked(self.target, holder.splitlines()[0]) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"pid {os.getpid()}: {' '.join(sys.argv)[:300]}\n".encode(), 0)
        self._lock_fd = fd

    # -- at the end ----------------------------------------------------------------------
    def commit(self) -> Path:
        """Swap the staging folder in as the target; remove the old one. Returns the target."""
        stage, target = self.stage, self.target
        if stage is None:
            raise RuntimeError("nothing staged")
        if target.is_dir():
            if _exchange(stage, target):
                shutil.rmtree(stage, ignore_errors=True)  # now the old run
            else:
                old = Path(tempfile.mkdtemp(prefix=OLD_PREFIX, dir=target.parent))
                os.replace(target, old / "run")
                os.replace(stage, target)
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(stage, target)
        self.stage = None
        return target

    def discard(self) -> None:
        """Remove the staging folder (the target is left as it was)."""
        if self.stage is not None:
            shutil.rmtree(self.stage, ignore_errors=True)
            self.stage = None

    def release(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> "OutputFolder":
        return self

    def __exit__(self, *exc) -> None:
        if self.stage is not None and exc[0] is not None:
            self.discard()
        self.release()
