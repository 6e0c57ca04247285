"""Atomic writes and the pid lock file: whole files or none, one owner per folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from swarmkit.core.files import (
    LockHeld,
    append_line,
    atomic_path,
    check_unlocked,
    new_folder,
    pid_lock,
    write_json,
    write_text,
)


def test_a_file_is_replaced_only_when_its_writer_finishes(tmp_path):
    target = tmp_path / "eval.json"
    write_json(target, {"success_rate": 0.5})
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        # The writer works beside the target, under a hidden name with its suffix.
        assert tmp.parent == tmp_path and tmp.name.startswith(".eval.json.")
        assert tmp.suffix == ".json"
        tmp.write_text('{"success_rate": 1.0, "trunc')
        raise RuntimeError("killed mid-write")
    assert json.loads(target.read_text()) == {"success_rate": 0.5}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eval.json"]
    write_text(target, "{}")
    assert target.read_text() == "{}"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["eval.json"]


def test_a_killed_writer_leaves_the_old_file(tmp_path):
    """SIGKILL in the middle of a large write: the target keeps its old bytes."""
    target = tmp_path / "model.zip"
    target.write_bytes(b"old")
    script = (
        "import sys, time\n"
        "from swarmkit.core.files import atomic_path\n"
        "with atomic_path(sys.argv[1]) as tmp:\n"
        "    f = open(tmp, 'wb'); f.write(b'x' * 1000); f.flush()\n"
        "    print('writing', flush=True); time.sleep(60)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script, str(target)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline() == "writing\n"
    proc.kill()
    proc.wait()
    assert target.read_bytes() == b"old"
    # What the killed writer left is a hidden file that no glob of swarmkit's matches.
    assert [p.name for p in tmp_path.glob("model*.zip")] == ["model.zip"]


def test_appended_lines_are_whole(tmp_path):
    log = tmp_path / "eval_history.jsonl"
    append_line(log, json.dumps({"timesteps": 1024}))
    append_line(log, json.dumps({"timesteps": 2048}) + "\n")
    assert log.read_text() == '{"timesteps": 1024}\n{"timesteps": 2048}\n'


def _holder(lock: Path) -> subprocess.Popen:
    """Another process that holds ``lock`` until killed."""
    script = (
        "import sys, time\n"
        "from swarmkit.core.files import pid_lock\n"
        "with pid_lock(sys.argv[1]):\n"
        "    print('held', flush=True); time.sleep(120)\n"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script, str(lock)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline() == "held\n"
    return proc


def test_a_held_lock_names_its_pid_and_a_dead_owners_is_taken_over(tmp_path):
    lock = tmp_path / "train.lock"
    other = _holder(lock)
    try:
        assert lock.read_text() == f"{other.pid}\n"
        with pytest.raises(LockHeld) as exc, pid_lock(lock):
            pass
        assert exc.value.pid == other.pid
        with pytest.raises(LockHeld) as exc:
            check_unlocked(lock)
        assert exc.value.pid == other.pid
    finally:
        other.kill()
        other.wait()
    # kill -9 leaves the file with the dead pid; the kernel's lock went with the process.
    assert lock.read_text() == f"{other.pid}\n"
    check_unlocked(lock)
    with pid_lock(lock):
        assert lock.read_text() == f"{os.getpid()}\n"
    assert not lock.exists()


def test_a_second_owner_in_the_same_process_is_refused_too(tmp_path):
    lock = tmp_path / "train.lock"
    with pid_lock(lock):
        with pytest.raises(LockHeld) as exc, pid_lock(lock):
            pass
        assert exc.value.pid == os.getpid()
    assert not lock.exists()


def test_looking_at_a_missing_lock_creates_none(tmp_path):
    check_unlocked(tmp_path / "train.lock")
    assert list(tmp_path.iterdir()) == []


def test_a_new_folder_is_never_one_that_exists(tmp_path):
    first = new_folder(tmp_path / "runs", "2026-01-01_00-00-00")
    (first / "kept.txt").write_text("first")
    second = new_folder(tmp_path / "runs", "2026-01-01_00-00-00")
    third = new_folder(tmp_path / "runs", "2026-01-01_00-00-00")
    assert [first.name, second.name, third.name] == [
        "2026-01-01_00-00-00",
        "2026-01-01_00-00-00-2",
        "2026-01-01_00-00-00-3",
    ]
    assert (first / "kept.txt").read_text() == "first"
    assert list(second.iterdir()) == [] and list(third.iterdir()) == []
