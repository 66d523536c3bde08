"""Writing only what is ours, whole or not at all: the file-system rules every command shares.

- :func:`write_json` / :func:`write_text_atomic`: a status, config or metrics file is written to a
  temporary file in the same directory, flushed to disk and renamed over the old one, so a kill or
  a full disk mid-write leaves the old file or the new one, never half of one.
- :func:`read_json`: a damaged (empty, truncated, not JSON, or not the JSON type expected) file is
  a one-line :class:`DamagedFileError` naming the file, never a ``JSONDecodeError`` traceback.
- :class:`RunLock`: one process per run directory, an advisory ``flock`` on a lock file inside it,
  held for the run's lifetime and released by the kernel when its holder dies (even by ``kill -9``).
- :func:`check_out_path`: an output path must not name a file where a directory is wanted, nor lie
  below a file.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

from xrobot.errors import XRobotError

__all__ = ["DamagedFileError", "LOCK_FILE", "RunLock", "check_out_path", "disk_error", "read_json",
           "write_json", "write_text_atomic"]

#: The lock file of a run directory (:class:`RunLock`); part of the run, never removed while held.
LOCK_FILE = ".xrobot.lock"


class DamagedFileError(XRobotError):
    """A file of ours that cannot be read back (truncated, empty, not JSON, the wrong JSON type)."""


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(directory: Path) -> None:
    # the rename itself reaches the disk only with its directory
    with contextlib.suppress(OSError):
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_text_atomic(path: str | os.PathLike, text: str) -> Path:
    """Replace ``path`` by ``text`` atomically: a temporary file beside it, fsync, ``os.replace``.
    On any failure (a full disk included) the old file is left as it was and the temporary one
    removed; the OSError propagates (:func:`disk_error` words it)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp's 0600 would make status files private
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(path.parent)
    return path


def write_json(path: str | os.PathLike, value: Any, indent: int | None = 2,
               default: Callable[[Any], Any] | None = None) -> Path:
    """``value`` as JSON into ``path``, atomically (:func:`write_text_atomic`)."""
    return write_text_atomic(path, json.dumps(value, indent=indent, default=default))


#: What to do about a damaged file of a run directory (the usual reader's).
RUN_FILE_HINT = "rerun with --overwrite to replace the run, or remove the file"


def read_json(path: str | os.PathLike, expect: type | None = dict, what: str = "",
              hint: str = RUN_FILE_HINT) -> Any:
    """The JSON in ``path``; a damaged file (empty, truncated, not UTF-8 or JSON, or not of type
    ``expect``) raises :class:`DamagedFileError`, one line naming the file (``what``) and ending
    with ``hint``. A missing file raises FileNotFoundError as ``open`` does (the callers that
    allow one check first)."""
    path = Path(path)
    name = what or path.name
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        why = "it is empty" if path.stat().st_size == 0 else f"not valid JSON: {getattr(e, 'msg', e)}"
        raise DamagedFileError(f"{name} {str(path)!r} is damaged ({why}); {hint}") from None
    except IsADirectoryError:
        raise DamagedFileError(f"{name} {str(path)!r} is a directory, not a JSON file") from None
    if expect is not None and not isinstance(value, expect):
        kind = {list: "a list", str: "a string", int: "a number", float: "a number", bool: "a boolean",
                type(None): "null", dict: "an object"}.get(type(value), type(value).__name__)
        raise DamagedFileError(f"{name} {str(path)!r} is damaged (it holds JSON {kind}, not "
                               f"{'an object' if expect is dict else expect.__name__}); {hint}")
    return value


def disk_error(what: str, e: OSError) -> XRobotError:
    """A one-line error for an OSError while writing ``what`` (a full disk named as such)."""
    if e.errno == errno.ENOSPC:
        return XRobotError(f"no space left on the device while writing {what}; it was left as it was "
                           f"before; free some space and rerun")
    return XRobotError(f"cannot write {what}: {e.strerror or e}")


def check_out_path(flag: str, path: str | os.PathLike, directory: bool = True) -> Path:
    """Refuse (one line) an output ``path`` that lies below a file, or that is a file where a
    directory is wanted (``directory``) or a directory where a file is wanted."""
    path = Path(path)
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise XRobotError(f"{flag} {str(path)!r} lies below {str(parent)!r}, which is a file, not a "
                                  f"directory; choose another {flag}")
            break
    if directory and path.exists() and not path.is_dir():
        raise XRobotError(f"{flag} {str(path)!r} is a file, not a directory; choose another {flag}")
    if not directory and path.is_dir():
        raise XRobotError(f"{flag} {str(path)!r} is a directory, not a file; choose another {flag}")
    return path


class RunLock:
    """One process per directory (or per file): an exclusive ``fcntl.flock`` on a lock file.

    ``RunLock(dir)`` locks ``<dir>/.xrobot.lock``; ``name`` picks another lock file in ``dir`` and
    ``target`` the thing named in the refusal. :meth:`acquire` refuses, in one line naming the
    holder's process id, while another process holds it; the kernel releases it when the holder
    exits, however it ends (``kill -9`` included), so a stale lock file never blocks a rerun. A
    run directory's lock file stays in it; ``remove_on_release`` unlinks it at release (an
    acquirer checks that the file it locked is still the one in place, so this is safe)."""

    def __init__(self, directory: str | os.PathLike, what: str = "run directory", name: str = LOCK_FILE,
                 target: str | os.PathLike | None = None, remove_on_release: bool = False):
        self.directory = Path(directory)
        self.path = self.directory / name
        self.what = what
        self.target = Path(target) if target is not None else self.directory
        self.remove_on_release = remove_on_release
        self._fd: int | None = None

    def acquire(self) -> "RunLock":
        import fcntl

        while self._fd is None:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError as e:
                raise XRobotError(f"cannot lock {self.what} {str(self.target)!r}: cannot create "
                                  f"{str(self.path)!r}: {e.strerror or e}") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as e:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip()
                os.close(fd)
                if e.errno in (errno.EAGAIN, errno.EACCES):
                    raise XRobotError(f"{self.what} {str(self.target)!r} is in use by another process"
                                      f"{' (pid ' + holder + ')' if holder else ''}; wait for it to end or stop it, "
                                      f"then rerun") from None
                if e.errno in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                    # a file system without locks (some NFS mounts): go on, unprotected, and say so
                    import sys

                    print(f"warning: {str(self.path)!r}: this file system takes no locks; nothing stops a "
                          f"second process from writing {str(self.target)!r} at the same time", file=sys.stderr)
                    return self
                raise XRobotError(f"cannot lock {self.what} {str(self.target)!r}: {e.strerror or e}") from None
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:  # its holder removed it as we locked it: lock the one in place now
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
            self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            if self.remove_on_release:
                with contextlib.suppress(OSError):
                    os.unlink(self.path)  # before the unlock: a waiter then sees it gone and retries
            os.close(self._fd)  # closing the last descriptor releases the flock
            self._fd = None

    @property
    def held(self) -> bool:
        return self._fd is not None

    def __enter__(self) -> "RunLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
