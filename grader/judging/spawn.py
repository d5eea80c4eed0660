"""Spawning and hardening the grader's processes: the one place that starts a judge or a student
process, gives it its environment, and sets the kernel's protections on it.

* :func:`child_env` -- the environment every judge and student process gets: a whitelist of the
  grading process's variables, the repository on ``PYTHONPATH``, a home and temporary folder of its
  own, one BLAS thread, no plotting window, no progress bars.
* :func:`pipe` -- a pipe with room for a whole call, so that neither side waits to write.
* :func:`become` -- in a child just forked from a warm process (the judge server, or a judge that
  forks its student process): become what ``Popen([python, -m, module, ...], start_new_session=True)``
  would have started -- its own session, the given standard streams, every other descriptor closed,
  the given environment and working folder.
* :class:`Forked` -- the little of :class:`subprocess.Popen` the judge uses, for a process it forked.
* :func:`prctl` and its options -- not dumpable (no ptrace, no core, no /proc/PID/mem from another
  uid), subreaper, no new privileges, the parent-death signal.

(The sandbox a student process locks itself into -- namespaces, user id, limits -- is
:mod:`grader.judging.sandbox`; a judge forked by the judge server is waited for by the server,
and :class:`grader.judging.judgeserver.ServedJudge` stands in for its ``Popen``.)
"""

from __future__ import annotations

import ctypes
import fcntl
import os
import signal
import subprocess
import sys
import tempfile
import time

from grader import REPO_ROOT

PR_SET_PDEATHSIG, PR_SET_DUMPABLE, PR_SET_CHILD_SUBREAPER, PR_SET_NO_NEW_PRIVS = 1, 4, 36, 38
F_SETPIPE_SZ = 1031
PIPE_BYTES = 1 << 20

# What a judge or a student process keeps of the grading process's environment; the last two are
# machine-specific BLAS fixes.
KEEP_ENV = ("PATH", "LANG", "LC_ALL", "VIRTUAL_ENV", "COURSE_FAST", "MUJOCO_GL",
            "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE",  # these two: machine-specific BLAS fixes
            "GRADER_UNSAFE_NO_WORLD")  # grader check --unsafe (grader.judging.world)


def prctl(option: int, value: int) -> int:
    """``prctl(option, value)`` of this process; its return value (0 on success)."""
    return ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0)


def child_env(home: str, **extra: str) -> dict[str, str]:
    """The environment of a judge or a student process whose home and temporary folder is ``home``
    (``extra`` added), from the whitelist :data:`KEEP_ENV` of this process's."""
    env = {k: v for k, v in os.environ.items() if k in KEEP_ENV}
    env.update(PYTHONPATH=str(REPO_ROOT), HOME=home, TMPDIR=home, PYTHONDONTWRITEBYTECODE="1",
               MPLBACKEND="Agg", COURSE_PROGRESS="0", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1", **extra)
    return env


def pipe(size: int = PIPE_BYTES) -> tuple[int, int]:
    """``os.pipe()`` whose buffer holds ``size`` bytes where the kernel allows it."""
    r, w = os.pipe()
    try:
        fcntl.fcntl(w, F_SETPIPE_SZ, size)
    except OSError:
        pass
    return r, w


def become(argv: list[str], env: dict[str, str], cwd: str, stdin: int, stdout: int, stderr: int,
           keep: tuple[int, ...] = (), default_sigint: bool = False) -> None:
    """In a freshly forked child: a new session; ``stdin``, ``stdout`` and ``stderr`` on 0, 1, 2;
    every other descriptor closed but ``keep``; ``env`` as the whole environment (and the temporary
    folder read from it again); ``cwd``; ``sys.argv = argv``; and, with ``default_sigint``, SIGINT's
    default action. The caller then runs the process's ``main`` and ends with ``os._exit``."""
    os.setsid()
    os.dup2(stdin, 0)
    os.dup2(stdout, 1)
    os.dup2(stderr, 2)
    last = 2
    for fd in sorted(set(keep)):
        os.closerange(last + 1, fd)
        last = fd
    os.closerange(last + 1, os.sysconf("SC_OPEN_MAX"))
    os.environ.clear()
    os.environ.update(env)
    os.chdir(cwd)
    tempfile.tempdir = None  # TMPDIR is this process's own now
    sys.argv = list(argv)
    if default_sigint:
        signal.signal(signal.SIGINT, signal.SIG_DFL)


class Forked:
    """The little of ``subprocess.Popen`` that the judge uses, for a child it forked itself."""

    def __init__(self, pid: int):
        self.pid, self.returncode = pid, None

    def poll(self):
        if self.returncode is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:  # reaped elsewhere
                self.returncode = -signal.SIGKILL
            else:
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None):
        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired("forked", timeout)
            time.sleep(0.005)
        return self.returncode

    def kill(self) -> None:
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
