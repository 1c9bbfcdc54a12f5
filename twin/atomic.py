"""Outputs are written to a temporary path and moved into place, so nothing is half-written.

The path-safety rule: a command writes only to paths that do not exist yet, or to regular
files and folders that twin itself wrote there before and nobody has touched since. Each
folder twin writes into keeps a list of them, `.twin-written`, with each file's size and
modification time; a folder twin writes whole lists its own files the same way. Anything
else — a user's file or folder, a file of twin's the user changed or put in its place, a
file the user added to a folder of twin's, a device, a link — is refused with one line,
never replaced. Overwriting a shipped asset takes `overwrite=True`, which only the asset
tools and explicit flags pass.
"""

from __future__ import annotations

import contextlib
import fcntl
import glob
import itertools
import os
import re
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
        _discard_abandoned(path)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=_prefix(path), suffix=".tmp")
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
        _discard_abandoned(path)
        tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=_prefix(path), suffix=".tmp"))
    try:
        with _os_errors(path):
            os.chmod(tmp, 0o777 & ~_umask())
        yield tmp
        with _os_errors(path):
            _write_contents(tmp)
            # again: a user may have put a file into the old folder while the block ran
            changed = "" if overwrite else _changed_since_checked(path)
            if changed:
                kept = _free_sibling(path)
                os.replace(tmp, kept)
                _record(kept)
                raise TwinError(
                    f"{path} was left as it is: {changed} while this ran — its outputs are in "
                    f"{kept} instead"
                )
            if path.exists():
                shutil.rmtree(path)
            os.replace(tmp, path)
            _record(path)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _changed_since_checked(path: Path) -> str:
    """Why the folder `path`, found replaceable when a write began, no longer is ("" if it
    still is)."""
    try:
        check_replaceable(path, "folder", overwrite=False)
    except TwinError:
        foreign = _foreign_contents(path) if path.is_dir() else ""
        return f"it gained {foreign}" if foreign else "it is no longer a folder of twin's"
    return ""


def _free_sibling(path: Path) -> Path:
    """`path` with the first free suffix -2, -3, ...: where outputs go that may not replace it."""
    siblings = (path.with_name(f"{path.name}-{k}") for k in itertools.count(2))
    return next(sibling for sibling in siblings if not sibling.exists())


def remove(path: Path) -> None:
    """Remove a folder twin wrote (refused, as replacing it would be, if it holds anything
    else) and its entry in the parent's list."""
    if not path.exists():
        return
    check_replaceable(path, "folder", overwrite=False)
    with _os_errors(path):
        shutil.rmtree(path)
        with _locked(path.parent):
            entries = _ledger(path.parent)
            entries.pop(path.name, None)
            _write_ledger(path.parent, entries)


def discard_partial(path: Path) -> None:
    """Remove what a writer of `path` left half-written when its process died mid-write (the
    temporary siblings `write_bytes` and `directory` make); a finished `path` stays."""
    for tmp, _ in _temporaries(path):
        _discard(tmp)


def _prefix(path: Path) -> str:
    """A temporary sibling's name begins with its writer's process id (`_discard_abandoned`)."""
    return f".{path.name}.{os.getpid()}."


def _temporaries(path: Path) -> Iterator[tuple[Path, int]]:
    """`path`'s temporary siblings and the process ids of their writers."""
    pattern = re.compile(rf"\.{re.escape(path.name)}\.(\d+)\.\w{{8}}\.tmp")  # mkstemp's names
    for tmp in path.parent.glob(f".{glob.escape(path.name)}.*.tmp"):
        if match := pattern.fullmatch(tmp.name):
            yield tmp, int(match[1])


def _discard_abandoned(path: Path) -> None:
    """Remove the temporary siblings of `path` whose writer is no longer running on this
    machine (killed mid-write: SIGKILL, or the machine went down): nothing else removes
    them, and a user looking in the folder would find a half-written run."""
    for tmp, pid in _temporaries(path):
        if pid != os.getpid() and not _running(pid):
            _discard(tmp)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # another user's process raises PermissionError: it runs
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def _discard(tmp: Path) -> None:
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
    if overwrite:
        return
    ledger = _ledger(path.parent)
    if path.name not in ledger:
        raise TwinError(
            f"{path} exists and was not written by twin — choose another path or remove it first"
        )
    if kind == "file":
        if ledger[path.name] not in ("", _signature(info)):
            raise TwinError(
                f"{path} was changed since twin wrote it — move it away or choose another path"
            )
        return
    if not (path / LEDGER).is_file():
        raise TwinError(
            f"{path} was written by an older twin that kept no list of its files — remove it "
            "first or choose another path"
        )
    foreign = _foreign_contents(path)
    if foreign:
        raise TwinError(
            f"{path} holds {foreign} — move it out or choose another path (twin replaces only "
            "what it wrote)"
        )


@contextlib.contextmanager
def output_folder(folder: Path) -> Iterator[None]:
    """`check_writable(folder)` for a block that writes into it: the folders it had to
    create are removed again, if still empty, when the block fails or is interrupted."""
    created = [p for p in (folder, *folder.parents) if not p.exists()]  # deepest first
    check_writable(folder)
    try:
        yield
    except BaseException:
        for path in created:
            with contextlib.suppress(OSError):  # not empty: something was written after all
                path.rmdir()
        raise


def check_writable(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise TwinError(
            f"cannot create output folder {folder}: {error.strerror} — choose another path"
        ) from None
    if not os.access(folder, os.W_OK):
        raise TwinError(f"output folder {folder} is not writable — choose another with --out")


def _signature(info: os.stat_result) -> str:
    return f"{info.st_size}:{info.st_mtime_ns}"


def _ledger(folder: Path) -> dict[str, str]:
    """What twin wrote in `folder`: name -> signature (a file's; "" for a folder, or a
    file recorded before signatures were)."""
    try:
        lines = (folder / LEDGER).read_text().split("\n")
    except (OSError, UnicodeDecodeError):
        return {}
    entries = {}
    for line in filter(None, lines):
        name, _, sig = line.partition("\t")
        entries[name] = sig
    return entries


def _write_ledger(folder: Path, entries: dict[str, str]) -> None:
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=f"{LEDGER}.", suffix=".tmp")
    with os.fdopen(fd, "w") as handle:
        handle.write("".join(f"{name}\t{sig}\n" for name, sig in sorted(entries.items())))
    os.chmod(tmp, 0o666 & ~_umask())  # as the outputs it lists: others sharing --out read it
    os.replace(tmp, folder / LEDGER)


def _files_in(folder: Path) -> dict[str, str]:
    """Every file under `folder` but its list, by path relative to it, with its signature."""
    found = {}
    for root, _, files in os.walk(folder):
        for name in files:
            file = Path(root) / name
            relative = file.relative_to(folder).as_posix()
            if relative != LEDGER:
                found[relative] = _signature(file.lstat())
    return found


def _write_contents(folder: Path) -> None:
    """List a folder twin wrote whole, so that replacing it can tell what else is in it."""
    _write_ledger(folder, _files_in(folder))


def is_intact(folder: Path) -> bool:
    """A folder twin wrote whole, every file of it there as twin wrote it and nothing else."""
    return (folder / LEDGER).is_file() and _files_in(folder) == _ledger(folder)


def _foreign_contents(folder: Path) -> str:
    """The first file in a folder of twin's that twin did not write, or that was changed
    since it did, said so ("" if none)."""
    ours = _ledger(folder)
    for relative, sig in sorted(_files_in(folder).items()):
        if relative not in ours:
            return f"{relative}, which twin did not write"
        if ours[relative] != sig:
            return f"{relative}, changed since twin wrote it"
    return ""


def _record(path: Path) -> None:
    with _locked(path.parent):  # a sweep's workers record their folders into one at once
        entries = _ledger(path.parent)
        info = path.lstat()
        sig = _signature(info) if stat.S_ISREG(info.st_mode) else ""
        if entries.get(path.name) == sig:
            return
        _write_ledger(path.parent, entries | {path.name: sig})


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
