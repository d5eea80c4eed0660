"""Killing a student process and everything it started, wherever it went.

Used by the judge after each exercise (and by the grader, if it had to kill the judge)."""

from __future__ import annotations

import os
import signal
import subprocess
import time

# As root, the student process runs as UID_BASE + its judge's pid: unique and unprivileged, and in a
# range no account uses: above SSSD's default ID-mapping range (200000-2000200000) and systemd's
# container range (524288-1879048191), below its foreign range (from 2147352576) and 2^31 (pid_max is
# at most 2^22). The student process refuses a uid that names an account all the same.
UID_BASE = 2_001_000_000
_CLK_TCK = os.sysconf("SC_CLK_TCK")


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


def cpu_seconds(pid: int) -> float:
    """CPU time of ``pid``: its threads, and the children it waited for (0 if it is gone)."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            fields = f.read().rsplit(b")", 1)[1].split()
        return sum(int(x) for x in fields[11:15]) / _CLK_TCK
    except (OSError, IndexError, ValueError):
        return 0.0


def cpu_of_the_rest(pid: int, uid: int | None, pidns: str | None = None) -> float:
    """CPU time of every other process ``pid`` started that no one has waited for yet (a waited one is
    in its waiter's count), zombies included: those in PID namespace ``pidns`` if given (no process can
    leave it; see grader.judging.world); else, as root, those of user ``uid`` (no process can leave it);
    otherwise those of ``pid``'s session (``pid`` leads one)."""
    total = 0.0
    for other in _pids():
        if other == pid:
            continue
        try:
            if pidns is not None:
                if os.readlink(f"/proc/{other}/ns/pid") != pidns:
                    continue
                with open(f"/proc/{other}/stat", "rb") as f:
                    fields = f.read().rsplit(b")", 1)[1].split()
                total += sum(int(x) for x in fields[11:15]) / _CLK_TCK
                continue
            if uid is not None:
                with open(f"/proc/{other}/status", "rb") as f:
                    mine = any(line.startswith(b"Uid:") and int(line.split()[1]) == uid for line in f)
                if not mine:
                    continue
            with open(f"/proc/{other}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
            if uid is None and int(fields[3]) != pid:
                continue
            total += sum(int(x) for x in fields[11:15]) / _CLK_TCK
        except (OSError, IndexError, ValueError):
            continue
    return total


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
