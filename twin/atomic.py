"""Outputs are written to a temporary path and moved into place, so nothing is half-written.

The path-safety rule: a command writes only to paths that do not exist yet, or to regular
files and folders that twin itself wrote there before (each folder twin writes into keeps a
list of them, `.twin-written`). Anything else — a user's file or folder, a device, a link —
is refused with one line, never replaced. Overwriting a shipped asset takes `overwrite=True`,
which only the asset tools and explicit flags pass.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

from twin.errors import TwinError

LEDGER = ".twin-written"


def write_text(path: Path, text: str, overwrite: bool = False) -> None:
    write_bytes(path, text.encode(), overwrite)


def write_bytes(path: Path, data: bytes, overwrite: bool = False) -> None:
    path = Path(path)
    check_replaceable(path, "file", overwrite)
    check_writable(path.parent)
    with _os_errors(path):
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(data)
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs are ordinary files
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        _record(path)


@contextlib.contextmanager
def directory(path: Path, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling directory that replaces `path` only if the block succeeds."""
    path = Path(path)
    check_replaceable(path, "folder", overwrite)
    check_writable(path.parent)
    with _os_errors(path):
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    try:
        with _os_errors(path):
            os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        with _os_errors(path):
            if path.exists():
                shutil.rmtree(path)
            os.replace(tmp, path)
            _record(path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def discard_partial(path: Path) -> None:
    """Remove what a writer of `path` left half-written when its process died mid-write (the
    temporary siblings `write_bytes` and `directory` make); a finished `path` stays."""
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.{'?' * 8}.tmp"):  # mkstemp's names
        if tmp.is_dir() and not tmp.is_symlink():
            shutil.rmtree(tmp, ignore_errors=True)
        else:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


def check_replaceable(path: Path, kind: str, overwrite: bool) -> None:
    """Refuse to replace anything but a regular file or folder that twin wrote there."""
    try:
        info = path.lstat()
    except FileNotFoundError:
        return
    except OSError as error:
        raise TwinError(f"cannot write {path}: {error.strerror}") from None
    is_kind = stat.S_ISREG(info.st_mode) if kind == "file" else stat.S_ISDIR(info.st_mode)
    if not is_kind:
        raise TwinError(f"{path} exists and is not a {kind} twin can replace — choose another path")
    if not overwrite and path.name not in _ledger(path.parent):
        raise TwinError(
            f"{path} exists and was not written by twin — choose another path or remove it first"
        )


def check_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise TwinError(f"cannot create output folder {folder}: {error.strerror}") from None
    if not os.access(folder, os.W_OK):
        raise TwinError(f"output folder {folder} is not writable — choose another with --out")


def _ledger(folder: Path) -> set[str]:
    try:
        return set((folder / LEDGER).read_text().split("\n")) - {""}
    except (OSError, UnicodeDecodeError):
        return set()


def _record(path: Path) -> None:
    with _locked(path.parent):  # a sweep's workers record their folders into one at once
        names = _ledger(path.parent)
        if path.name in names:
            return
        ledger = path.parent / LEDGER
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{LEDGER}.", suffix=".tmp")
        with os.fdopen(fd, "w") as handle:
            handle.write("".join(f"{name}\n" for name in sorted(names | {path.name})))
        os.replace(tmp, ledger)


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An exclusive lock on the folder itself (no lock file to leave behind)."""
    fd = os.open(folder, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing releases the lock


@contextlib.contextmanager
def _os_errors(path: Path) -> Iterator[None]:
    """An OS error while writing (disk full, permissions) is one line naming the path."""
    try:
        yield
    except OSError as error:
        raise TwinError(f"cannot write {path}: {error.strerror or error}") from None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
