"""One atomic file writer for every output of :mod:`gqcar` (MODEL.json, RESULT.json, CSV, PNG).

A file is written to a temporary file in the target's own directory (so the
final :func:`os.replace` is a rename within one file system, atomic on POSIX
and on Windows), flushed and ``fsync``-ed, then renamed over the target.  A
failure at any point leaves the target as it was (absent, or its old
content) and no temporary file behind.  A reader never sees half a file.

Permissions: :func:`tempfile.mkstemp` creates its file with mode 0600, so a
plain rename would leave every output readable by its owner only (colleagues
on a shared drive could not read MODEL.json).  The temporary file is
therefore given the mode a normal ``open(path, "w")`` would give: that of the
file it replaces, or ``0o666`` minus the process umask for a new file
(0644 under the usual umask 022).

Bad targets are user errors (:class:`~gqcar.errors.InputError`, exit 2): a
target that is a directory, a parent directory that does not exist, a
directory we may not write to.  Failures while writing (disk full, I/O
errors) propagate as :class:`OSError`.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Sequence
from pathlib import Path

from gqcar.errors import InputError

__all__ = ["atomic_write_bytes", "atomic_write_files", "atomic_write_text", "check_target"]

PathLike = str | os.PathLike


def check_target(path: PathLike) -> Path:
    """``path`` as a :class:`Path`, after checking that a file can be written there.

    Raises:
        InputError: the target is a directory, or its parent directory does not
            exist or is not a directory.
    """
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{path}: is a directory; give the name of the file to write")
    parent = path.parent
    if not parent.exists():
        raise InputError(f"{path}: directory {parent} does not exist; create it first")
    if not parent.is_dir():
        raise InputError(f"{path}: {parent} is not a directory")
    return path


def _umask() -> int:
    # os.umask can only be read by setting it; restore at once (process-wide, so a
    # thread creating a file in this instant could see 0: the window is two syscalls).
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _target_mode(path: Path) -> int:
    """The mode ``open(path, "w")`` would leave: the existing file's, or 0o666 & ~umask."""
    try:
        st = path.stat()
    except OSError:
        return 0o666 & ~_umask()
    if stat.S_ISREG(st.st_mode):
        return stat.S_IMODE(st.st_mode)
    return 0o666 & ~_umask()


def _write_temp(path: Path, data: bytes) -> Path:
    """Write ``data`` to a new temporary file next to ``path``; return its name."""
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except PermissionError:
        raise InputError(
            f"{path}: cannot write in {path.parent} (permission denied); "
            "choose a directory you can write to"
        ) from None
    except (FileNotFoundError, NotADirectoryError):
        raise InputError(
            f"{path}: directory {path.parent} does not exist; create it first"
        ) from None
    tmp_path = Path(tmp)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            if hasattr(os, "fchmod"):
                os.fchmod(f.fileno(), _target_mode(path))
    except BaseException:
        _unlink_quietly(tmp_path)
        raise
    if not hasattr(os, "fchmod"):  # Windows: only the read-only bit exists
        os.chmod(tmp_path, _target_mode(path))
    return tmp_path


def _sync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (POSIX); best effort, not all systems allow it."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _unlink_quietly(path: Path) -> None:
    try:
        path.unlink()
    except OSError:
        pass


def atomic_write_bytes(path: PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, ``fsync``, rename).

    Raises:
        InputError: ``path`` is a directory or its directory does not exist
            (see :func:`check_target`), or the directory is not writable.
        OSError: writing failed (the target is left as it was).
    """
    path = check_target(path)
    tmp = _write_temp(path, bytes(data))
    try:
        os.replace(tmp, path)
    except BaseException:
        _unlink_quietly(tmp)
        raise
    _sync_dir(path.parent)


def atomic_write_text(path: PathLike, text: str, *, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically, encoded (UTF-8 by default), newlines as given.

    Same guarantees and errors as :func:`atomic_write_bytes`.
    """
    atomic_write_bytes(path, text.encode(encoding))


def atomic_write_files(items: Sequence[tuple[PathLike, bytes | str]]) -> list[Path]:
    """Write several files all-or-nothing (as far as a file system allows).

    Every file is first written as a temporary file; only when all of them are
    on disk are they renamed over their targets.  If a rename fails, the files
    this call created are removed and the ones it replaced are restored from
    hard-link backups (on a file system without hard links a replaced file
    cannot be restored).  Text is written as UTF-8.

    Returns:
        The target paths, in the order given.
    """
    targets = [check_target(p) for p, _ in items]
    if len(set(map(os.path.abspath, targets))) != len(targets):
        raise ValueError("atomic_write_files: the same target is given twice")
    temps: list[Path] = []
    renamed: list[Path] = []
    backups: dict[Path, Path | None] = {}
    try:
        for target, (_, data) in zip(targets, items, strict=True):
            raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
            temps.append(_write_temp(target, raw))
        for target in targets:
            if target.exists():
                backups[target] = _backup(target)
        for tmp, target in zip(temps, targets, strict=True):
            os.replace(tmp, target)
            renamed.append(target)
    except BaseException:
        for tmp in temps[len(renamed) :]:
            _unlink_quietly(tmp)
        for target in renamed:
            bak = backups.pop(target, None)
            if bak is not None:
                os.replace(bak, target)
            else:
                _unlink_quietly(target)
        for bak in backups.values():
            if bak is not None:
                _unlink_quietly(bak)
        raise
    for bak in backups.values():
        if bak is not None:
            _unlink_quietly(bak)
    for directory in dict.fromkeys(t.parent for t in targets):
        _sync_dir(directory)
    return targets


def _backup(path: Path) -> Path | None:
    """A hard link to ``path`` to restore it from, or None where links are not supported."""
    bak = path.with_name(f".{path.name}.{os.getpid()}.bak")
    try:
        _unlink_quietly(bak)
        os.link(path, bak)
    except OSError:
        return None
    return bak
