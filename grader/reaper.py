"""Killing a student process and everything it started, wherever it went.

Used by the judge after each exercise (and by the grader, if it had to kill the judge)."""

from __future__ import annotations

import os
import signal
import subprocess
import time

UID_BASE = 200_000  # as root, the student process runs as UID_BASE + its judge's pid: unique, unprivileged


def uid_for_judge(judge_pid: int) -> int:
    return UID_BASE + judge_pid


def kill_tree(proc: subprocess.Popen, uid: int | None) -> None:
    """Kill ``proc``, its process group, and every process it started, wherever they went.

    With a user id of its own (root), every process of that user id is killed (``kill(-1)`` as
    that user), which catches children that left the process group. Otherwise the judge is a
    child subreaper, so orphaned descendants become its children, and they are killed too."""
    for target in (lambda: os.killpg(proc.pid, signal.SIGKILL), lambda: proc.kill()):
        try:
            target()
        except (ProcessLookupError, PermissionError, OSError):
            pass
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass
    if uid is not None:
        kill_uid(uid)
    kill_children()


def kill_uid(uid: int) -> None:
    """Kill every process of user ``uid`` (found in /proc; the caller is root), until none is left:
    a child that left the process group or forks on is caught on the next pass."""
    for _ in range(50):
        found = [pid for pid in _pids() if _live_uid(pid) == uid]
        if not found:
            return
        for pid in found:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        time.sleep(0.01)


def _pids() -> list[int]:
    return [int(e) for e in os.listdir("/proc") if e.isdigit()]


def _live_uid(pid: int) -> int | None:
    """The real user id of a running process (None for a zombie: it is dead, its parent reaps it)."""
    try:
        with open(f"/proc/{pid}/status", "rb") as f:
            for line in f:
                if line.startswith(b"State:") and line.split()[1] in (b"Z", b"X"):
                    return None
                if line.startswith(b"Uid:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def kill_children() -> None:
    me = os.getpid()
    for _ in range(20):
        found = False
        for entry in os.listdir("/proc"):
            if not entry.isdigit():
                continue
            try:
                with open(f"/proc/{entry}/stat", "rb") as f:
                    ppid = int(f.read().rsplit(b")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            if ppid == me and int(entry) != me:
                found = True
                try:
                    os.kill(int(entry), signal.SIGKILL)
                except OSError:
                    pass
        _reap()
        if not found:
            return
        time.sleep(0.01)


def _reap() -> None:
    while True:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
