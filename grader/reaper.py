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
    """Kill every process of user ``uid``: ``kill(-1, SIGKILL)`` from a process of that user
    (which spares only itself), until none is left."""
    for _ in range(20):
        done = subprocess.run(["/bin/kill", "-s", "KILL", "--", "-1"], user=uid, group=uid, extra_groups=[],
                              env={}, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, cwd="/")
        if done.returncode != 0:  # no process of that user was left to signal
            return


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
