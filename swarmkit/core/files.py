"""Files that are whole or absent, and folders that one process owns.

Every file swarmkit writes goes to a temporary name beside its target and is renamed
over it when complete, so a process killed at any moment leaves the old file or the new
one, never half of one. A lock file with the owner's pid keeps a second writer out.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def temporary_name(path: Path) -> Path:
    """A fresh name beside ``path``: hidden, so globs such as ``model_*_steps.zip`` skip
    it, and with the same suffix, for writers that pick a format by it (matplotlib) or
    append one when it is missing (Stable-Baselines3)."""
    return path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp{path.suffix}")


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write ``path``'s new content to; when the block ends
    without an exception the file is flushed to disk and renamed to ``path``.

    For writers that take a path (``model.save``, ``fig.savefig``, ``rec.save``). On
    an exception the temporary file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temporary_name(path)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def new_folder(parent: str | os.PathLike, name: str) -> Path:
    """Make and return a new, empty folder ``parent/name``, or ``name-2``, ``name-3``, ...
    when that one exists: each made by one ``mkdir``, which only one process can win, so
    two jobs started in the same second never share a folder named by the time."""
    parent = Path(parent)
    parent.mkdir(parents=True, exist_ok=True)
    n = 1
    while True:
        path = parent / (name if n == 1 else f"{name}-{n}")
        try:
            path.mkdir()
            return path
        except FileExistsError:
            n += 1


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    return write_bytes(path, text.encode())


def write_json(path: str | os.PathLike, data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically; returns the path."""
    return write_text(path, json.dumps(data, indent=2))


def append_line(path: str | os.PathLike, line: str) -> None:
    """Append ``line`` and a newline to ``path`` in one ``write`` call.

    A log such as ``eval_history.jsonl`` grows by appending; one write of an
    ``O_APPEND`` file is not interleaved with another and is not cut short by a kill,
    so the file holds whole lines only (short of a full disk).
    """
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
    try:
        os.write(fd, (line.rstrip("\n") + "\n").encode())
    finally:
        os.close(fd)


def _fsync(path: Path) -> None:
    # The data reaches the disk before the rename does, so that even a crash of the
    # machine leaves the old content or the new.
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


class LockHeld(Exception):
    """The lock file is held by another live process, ``pid`` (None when unreadable)."""

    def __init__(self, path: Path, pid: int | None) -> None:
        self.path, self.pid = path, pid
        super().__init__(f"{path} is held by pid {pid}")


@contextmanager
def pid_lock(path: str | os.PathLike) -> Iterator[None]:
    """Hold the lock file ``path`` while the block runs, or raise :class:`LockHeld`.

    The file holds the owner's pid, for the message a second process gets. The lock is
    the kernel's (``flock``), released when its owner ends however it ends, so the file
    a killed process leaves behind is simply taken over. The file is removed on exit.
    Without ``fcntl`` (Windows) the block runs unlocked.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    path = Path(path)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = _read_pid(fd)
            os.close(fd)
            raise LockHeld(path, pid) from None
        # The owner before may have removed the file between our open and our lock;
        # a lock on that orphaned file guards nothing, so open the path again.
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        yield
    finally:
        path.unlink(missing_ok=True)
        os.close(fd)


def check_unlocked(path: str | os.PathLike) -> None:
    """Raise :class:`LockHeld` when a live process holds the lock file ``path``.

    A look without taking the lock, for a check before anything is written.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise LockHeld(Path(path), _read_pid(fd)) from None
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _read_pid(fd: int) -> int | None:
    os.lseek(fd, 0, os.SEEK_SET)
    text = os.read(fd, 32).decode(errors="replace").strip()
    return int(text) if text.isdigit() else None
