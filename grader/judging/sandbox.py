"""The student process's sandbox: how it locks itself in before it runs a line of the submission.

Called by the student process (:mod:`grader.judging.student`) with its job, first thing:

* as root: a private mount namespace in which ``solutions/``, ``grader/suites/``, ``tests/``,
  ``build/`` and ``.git`` of the repository (and any other path the job names) are empty,
  read-only directories; then it drops to a user id of its own, unique to this process and
  unprivileged (:func:`grader.judging.reaper.uid_for_judge`), so it can signal, trace or read
  nothing of the grader's, and every process it forks can be killed afterwards by that user id;
* always: no new privileges, the parent-death signal (it dies with the judge), and resource
  limits on memory (address space), total CPU time, file size, open files (sockets: their buffers), core dumps and (with its own user
  id) the number of processes; then, last, the seccomp filter that refuses the memory those limits
  do not see (:func:`grader.judging.world.refuse_unbounded_memory`: required in the world; with
  ``--unsafe``, installed where libseccomp can be loaded).

A step that must work and does not raises: the student process then reports ``sandbox_error``,
the grader's failure, before any submitted code has run.
"""

from __future__ import annotations

import ctypes
import os
import resource
import sys

from grader.judging.spawn import PR_SET_NO_NEW_PRIVS, PR_SET_PDEATHSIG, prctl

CLONE_NEWNS = 0x00020000
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC, MS_BIND, MS_MOVE, MS_REC, MS_PRIVATE = 1, 2, 4, 8, 4096, 8192, 1 << 14, 1 << 18


MAX_OPEN_FILES = 1024  # the common default soft limit: what any Python program already lives with

def lock_in(job: dict) -> None:
    """Namespace, user id and limits (see the module docstring). Raises if a step that must
    work does not."""
    libc = ctypes.CDLL(None, use_errno=True)
    uid = job.get("uid")
    if job.get("world"):  # the whitelisted world (grader.judging.world); this process ends there, its pid 1 goes on
        if os.getppid() != job.get("judge_pid", os.getppid()):
            os._exit(1)  # the judge is already gone
        prctl(PR_SET_PDEATHSIG, 9)
        if os.geteuid() == 0 and uid:
            resource.setrlimit(resource.RLIMIT_NPROC, (job.get("max_procs", 64),) * 2)
            _refuse_an_account(uid)
        from grader import REPO_ROOT
        from grader.judging import world

        world.enter(REPO_ROOT, uid if os.geteuid() == 0 else None, job.get("course_files"))
        job = {**job, "judge_pid": os.getppid()}  # pid 1's parent: the waiting process, outside (seen as 0)
    elif os.geteuid() == 0 and uid:
        if libc.unshare(CLONE_NEWNS) != 0:
            raise OSError(ctypes.get_errno(), "unshare(CLONE_NEWNS) failed")
        if libc.mount(b"none", b"/", None, MS_REC | MS_PRIVATE, None) != 0:
            raise OSError(ctypes.get_errno(), "making / private failed")
        _make_reachable(libc, [sys.base_prefix, sys.prefix, *job.get("reach", [])])
        for path in job.get("hide", []):
            if os.path.isdir(path):
                flags = MS_RDONLY | MS_NOSUID | MS_NODEV | MS_NOEXEC
                if libc.mount(b"tmpfs", path.encode(), b"tmpfs", flags, b"size=4k,mode=0555") != 0:
                    raise OSError(ctypes.get_errno(), f"hiding {path} failed")
        resource.setrlimit(resource.RLIMIT_NPROC, (job.get("max_procs", 64),) * 2)
        _refuse_an_account(uid)
        os.setgroups([])
        os.setgid(uid)
        os.setuid(uid)
        if os.getuid() != uid or os.geteuid() != uid:
            raise OSError("could not drop privileges")
    prctl(PR_SET_NO_NEW_PRIVS, 1)
    prctl(PR_SET_PDEATHSIG, 9)  # SIGKILL when the judge goes (set after setuid)
    if os.getppid() != job.get("judge_pid", os.getppid()):
        os._exit(1)  # the judge is already gone
    mem = int(job["memory_mb"]) << 20
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    resource.setrlimit(resource.RLIMIT_CPU, (int(job["cpu_s"]), int(job["cpu_s"]) + 5))
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 << 20,) * 2)
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    # Open files, and so sockets: a socket's unread send buffer (up to net.core.wmem_max, 208 KiB) is kernel
    # memory that RLIMIT_AS does not see, and that no cgroup bounds for an ordinary user. At this machine's hard
    # limit of 20000, socket pairs filled and never read held 2.2 GiB at a VmRSS of 12 MB; at 1024, 113 MiB.
    hard = resource.getrlimit(resource.RLIMIT_NOFILE)[1]
    files = MAX_OPEN_FILES if hard == resource.RLIM_INFINITY else min(MAX_OPEN_FILES, hard)
    resource.setrlimit(resource.RLIMIT_NOFILE, (files, files))
    from grader.judging import world

    try:  # last: memory that no limit above would see is refused (grader.judging.world.refuse_unbounded_memory)
        world.refuse_unbounded_memory()
    except world.WorldError:
        if job.get("world"):
            raise
        # --unsafe, on a machine without libseccomp: the instructor chose less isolation


def _refuse_an_account(uid: int) -> None:
    """The student's user id must be nobody's: on a host whose directory (LDAP, SSSD) names it, the
    student would run as that person, and the reaper would kill that person's processes."""
    import pwd

    try:
        owner = pwd.getpwuid(uid).pw_name
    except KeyError:
        return
    raise OSError(f"user id {uid} belongs to the account {owner!r}; change grader.judging.reaper.UID_BASE")


def _mount(libc, source: str, target: str, fstype: str | None, flags: int, data: str | None) -> None:
    if libc.mount(source.encode(), target.encode(), fstype.encode() if fstype else None, flags,
                  data.encode() if data else None) != 0:
        raise OSError(ctypes.get_errno(), f"mount {source} on {target} failed")


def _make_reachable(libc, paths: list[str]) -> None:
    """Inside the private mount namespace: make each of ``paths`` reachable for an unprivileged
    user, where a parent directory is closed to others (a Python installed under ``/root``).
    The closed directory is covered by an empty tmpfs holding only the needed paths, bound in
    from their real place, so the rest of it stays out of sight."""
    from pathlib import Path

    closed: dict[str, list[str]] = {}
    for p in dict.fromkeys(os.path.realpath(p) for p in paths):
        for a in [*reversed(Path(p).parents), Path(p)]:
            if not os.stat(a).st_mode & 0o001:
                if str(a) != p:
                    closed.setdefault(str(a), []).append(p)
                break
    if not closed:
        return
    import tempfile

    stage = tempfile.mkdtemp(prefix="grader-stage-")
    _mount(libc, "tmpfs", stage, "tmpfs", 0, "mode=0700")
    for i, (a, ps) in enumerate(closed.items()):
        staged = []
        for j, p in enumerate(ps):
            s = os.path.join(stage, f"{i}-{j}")
            os.mkdir(s)
            _mount(libc, p, s, None, MS_BIND | MS_REC, None)
            staged.append((s, p))
        _mount(libc, "tmpfs", a, "tmpfs", MS_NOSUID | MS_NODEV, "mode=0755")
        for s, p in staged:
            os.makedirs(p, mode=0o755, exist_ok=True)
            _mount(libc, s, p, None, MS_MOVE, None)
