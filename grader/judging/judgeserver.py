"""Warm judges: a process that has made the imports every judge makes, and forks one judge per job.

A judge (:mod:`grader.judging.judge`) started as a fresh interpreter spends much of a small exercise's
grading importing torch and pytest: 1.4 of the 3.5 CPU-seconds that grading 03's ``linear_epsilon``
costs here. The judge server makes those imports once, for the whole grading process, and then
forks each judge from itself, so that a judge starts with them done. It imports only what is public and holds nothing secret -- torch, numpy, gymnasium, pytest
and the grader's own plumbing; never a suite or the reference solutions -- because the judge forks the
student process from itself before it imports those (see :mod:`grader.judging.judge`), and the student process
inherits the server's memory through it.

Each forked judge is what :func:`subprocess.Popen` would have started: its own session (so that the
grader's backstop kills its whole process group), the job on its stdin, its records on its stdout, the
judge's environment and working directory, and every other descriptor closed. The server reports each
judge's exit status when it has reaped it. The server is not dumpable, and exits when the grading
process closes the channel or ends. (Not ``PR_SET_PDEATHSIG``: that fires when the *thread* that
started the server ends, and a grading thread of a pool does, long before the process.)

Used by :func:`grader.judging.launcher.run_judge` unless ``GRADER_WARM_JUDGE=0``; if the server cannot be
started or dies, judges start cold, as before.
"""

from __future__ import annotations

import atexit
import gc
import json
import os
import select
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time

from grader.judging.protocol import STARTUP_S
from grader.judging.spawn import PR_SET_DUMPABLE, become, prctl

MAX_MESSAGE = 1 << 16


# --------------------------------------------------------------------------- the grader's side

class ServedJudge:
    """The part of :class:`subprocess.Popen` that :func:`grader.judging.launcher.run_judge` uses, for a judge
    forked by the server: ``pid``, ``communicate(input, timeout)``, ``wait()``, ``returncode``."""

    def __init__(self, server: JudgeServer, pid: int, stdin_w: int, stdout_r: int):
        self.server, self.pid, self.returncode = server, pid, None
        self._stdin, self._stdout, self._out = stdin_w, stdout_r, bytearray()

    def communicate(self, data: bytes = b"", timeout: float | None = None) -> tuple[bytes, None]:
        """Write ``data`` to the judge's stdin and close it; read its stdout until EOF and wait for the
        judge's exit, as ``Popen.communicate`` does (``subprocess.TimeoutExpired`` after ``timeout``;
        called again after a kill, it returns everything the judge wrote)."""
        if self._stdin is not None:
            writer = threading.Thread(target=_write_all, args=(self._stdin, data), daemon=True)
            self._stdin = None
            writer.start()
        end = None if timeout is None else time.monotonic() + timeout
        while self._stdout is not None:
            left = None if end is None else end - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired("grader.judging.judge", timeout)
            ready, _, _ = select.select([self._stdout], [], [], left)
            if ready:
                chunk = os.read(self._stdout, 1 << 16)
                if chunk:
                    self._out += chunk
                else:
                    os.close(self._stdout)
                    self._stdout = None
        if self.returncode is None:  # as Popen.communicate: the judge's exit too, not only its output's end
            self.wait(timeout=None if end is None else max(end - time.monotonic(), 0.0))
        return bytes(self._out), None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self.server.exit_status(self.pid, block=False)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        if self.returncode is None:
            self.returncode = self.server.exit_status(self.pid, timeout=timeout)
        if self._stdout is not None:
            os.close(self._stdout)
            self._stdout = None
        return self.returncode


def _write_all(fd: int, data: bytes) -> None:
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
    except OSError:  # the judge died before reading it all: its exit says why
        pass
    finally:
        os.close(fd)


class JudgeServer:
    """One server process and its two channels: requests (a job's pipes go over, its pid comes back)
    and exit statuses (``pid code`` lines, read by a thread of this process)."""

    def __init__(self, env: dict[str, str]):
        self.env = env
        self.requests, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        statuses, their_statuses = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        self.home = tempfile.mkdtemp(prefix="grader-judgeserver-")
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "grader.judging.judgeserver", str(theirs.fileno()), str(their_statuses.fileno())],
                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=self.home,
                env={**env, "HOME": self.home, "TMPDIR": self.home}, start_new_session=True,
                pass_fds=(theirs.fileno(), their_statuses.fileno()))
        finally:
            theirs.close()
            their_statuses.close()
        atexit.register(shutil.rmtree, self.home, True)  # without waiting for the server: it exits by itself
        self.lock, self.done = threading.Lock(), threading.Condition()
        self.codes: dict[int, int] = {}
        self.closed = False
        threading.Thread(target=self._read_statuses, args=(statuses,), daemon=True).start()
        self.requests.settimeout(STARTUP_S)  # the server's imports
        try:
            ready = self.requests.recv(16)  # the server sends b"ready" once its imports are made
        except OSError:
            ready = b""
        self.requests.settimeout(None)
        if ready != b"ready":
            self.close()
            raise OSError("the judge server did not start")

    def start(self, cwd: str, env: dict[str, str]) -> ServedJudge:
        """Fork a judge with ``env`` in ``cwd``; raises ``OSError`` if the server is gone."""
        in_r, in_w = os.pipe()
        out_r, out_w = os.pipe()
        try:
            with self.lock:
                socket.send_fds(self.requests, [json.dumps({"cwd": cwd, "env": env}).encode()], [in_r, out_w])
                reply = self.requests.recv(32)
            if not reply:
                raise OSError("the judge server has ended")
            pid = int(reply)
        except (OSError, ValueError):
            os.close(in_w)
            os.close(out_r)
            raise
        finally:
            os.close(in_r)
            os.close(out_w)
        return ServedJudge(self, pid, in_w, out_r)

    def exit_status(self, pid: int, timeout: float | None = None, block: bool = True) -> int | None:
        """The exit code of judge ``pid`` once the server has reaped it (None: not yet, with ``block=False``).
        If the server is gone first, 0: the status is lost, and a judge that did not finish its work
        shows it in its records, which the caller reads for every verdict."""
        end = None if timeout is None else time.monotonic() + timeout
        with self.done:
            while pid not in self.codes:
                if self.closed:
                    return 0
                if not block:
                    return None
                left = None if end is None else end - time.monotonic()
                if left is not None and left <= 0:
                    raise subprocess.TimeoutExpired("grader.judging.judge", timeout)
                self.done.wait(left)
            return self.codes.pop(pid)

    def _read_statuses(self, sock: socket.socket) -> None:
        buffer = b""
        while True:
            try:
                chunk = sock.recv(4096)
            except OSError:
                chunk = b""
            if not chunk:
                break
            buffer += chunk
            *lines, buffer = buffer.split(b"\n")
            with self.done:
                for line in lines:
                    pid, code = map(int, line.split())
                    self.codes[pid] = code
                self.done.notify_all()
        with self.done:
            self.closed = True
            self.done.notify_all()

    def alive(self) -> bool:
        return not self.closed and self.proc.poll() is None

    def close(self) -> None:
        self.requests.close()  # the server exits when its request channel closes
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        shutil.rmtree(self.home, ignore_errors=True)


_server: JudgeServer | None = None
_server_lock = threading.Lock()


def served_judge(base_env: dict[str, str], cwd: str, env: dict[str, str]) -> ServedJudge | None:
    """A judge forked by this process's judge server (started on first use, and again whenever the
    judges' environment ``base_env`` changes or the server has died); None if that fails or
    ``GRADER_WARM_JUDGE=0``: the caller then starts the judge cold."""
    global _server
    if os.environ.get("GRADER_WARM_JUDGE", "1") == "0":
        return None
    try:
        with _server_lock:
            if _server is None or _server.env != base_env or not _server.alive():
                if _server is not None:
                    _server.close()
                _server = None
                _server = JudgeServer(base_env)
            server = _server
        return server.start(cwd, env)
    except OSError:
        return None


# --------------------------------------------------------------------------- the server

def serve(requests: socket.socket, statuses: socket.socket) -> None:
    prctl(PR_SET_DUMPABLE, 0)
    # What every judge imports before it forks the student process: public code only.
    import numpy  # noqa: F401
    import pytest  # noqa: F401

    import grader.judging.judge  # noqa: F401
    import grader.judging.pytest_plugin  # noqa: F401
    import grader.judging.proxies  # noqa: F401
    import grader.judging.studentproc  # noqa: F401
    try:
        import gymnasium  # noqa: F401
        import torch  # noqa: F401
        # Every torch optimiser's constructor imports torch._dynamo (1.5-1.8 CPU-s here), and every
        # learning check and every course agent makes one: made once here, not once per judge.
        import torch._dynamo  # noqa: F401
    except ImportError:  # a NumPy-only installation grades the NumPy notebooks
        pass
    # Everything imported so far lives as long as the judge: out of the collector's sight, so that a
    # judge's gc.collect() (pytest makes several per run) walks only what the judge itself allocates,
    # and the forked judges do not copy the pages that collection would touch.
    gc.freeze()
    bytecode = os.path.join(os.getcwd(), "bytecode")  # in the server's private home (mkdtemp: 0700)
    requests.send(b"ready")
    while True:
        ready, _, _ = select.select([requests], [], [], 0.05)
        _reap(statuses)
        if not ready:
            continue
        try:
            message, fds, _, _ = socket.recv_fds(requests, MAX_MESSAGE, 2)
        except OSError:
            message, fds = b"", []
        if not message or len(fds) != 2:
            for fd in fds:
                os.close(fd)
            break  # the grading process has closed the channel, or is gone
        job = json.loads(message)
        pid = os.fork()
        if pid == 0:
            _be_judge(job, fds[0], fds[1], bytecode)
        for fd in fds:
            os.close(fd)
        requests.send(str(pid).encode())
    while _reap(statuses, block=True):  # judges still running: report them as they end
        pass


def _reap(statuses: socket.socket, block: bool = False) -> bool:
    """Report every judge that has ended; False when there are no children left."""
    while True:
        try:
            pid, status = os.waitpid(-1, 0 if block else os.WNOHANG)
        except ChildProcessError:
            return False
        if pid == 0:
            return True
        try:
            statuses.sendall(f"{pid} {os.waitstatus_to_exitcode(status)}\n".encode())
        except OSError:
            pass
        if block:
            return True


def _be_judge(job: dict, stdin_r: int, stdout_w: int, bytecode: str) -> None:
    """In the forked child: become what ``Popen([python, -m, grader.judging.judge], start_new_session=True)``
    would have started, then run the judge, which caches the suite's compiled (and assertion-rewritten)
    modules in ``bytecode``, a folder of the server's private home, shared by the server's judges."""
    try:
        become(["grader.judging.judge"], job["env"], job["cwd"], stdin=stdin_r, stdout=stdout_w,
               stderr=os.open(os.devnull, os.O_WRONLY), default_sigint=True)  # the server's channels closed
        from grader.judging import judge

        judge.main(bytecode=bytecode)
    finally:
        os._exit(1)


if __name__ == "__main__":
    serve(socket.socket(fileno=int(sys.argv[1])), socket.socket(fileno=int(sys.argv[2])))
