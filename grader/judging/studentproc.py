"""The judge's side of the student process: its life cycle, and the calls into it.

:class:`StudentProcess` starts ``python -m grader.judging.student`` (see that module, and
:mod:`grader.judging.sandbox` for how it locks itself in), counts its CPU time, kills it and
everything it forked, and makes the calls: it sends the arguments, waits for the answer while the
student's CPU time stays within the check's budget, puts what became of each mutable argument back
into the judge's own objects (:mod:`grader.judging.effects`), and returns the answer rebuilt from
plain data -- a returned loss as a tensor whose ``backward()`` delivers exactly the gradients the
student's loss sent to the judge's parameters. What the checks hold, ``submission.<name>``, is a
proxy of :mod:`grader.judging.proxies`. Nothing the student process says is judged except as data.
"""

from __future__ import annotations

import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from grader import REPO_ROOT
from grader.authoring.release import number, release
from grader.judging import effects, spawn, wire, world
from grader.judging.printed import Printed, drain
from grader.judging.wire import torch_if_loaded
from grader.judging.protocol import DETAIL_CHARS, STARTUP_CPU_S, STARTUP_S, CheckTimeout, EvidenceError, StudentError
from grader.judging.reaper import cpu_of_the_rest, cpu_seconds, kill_tree, uid_for_judge
from grader.judging.protocol import Event

HIDDEN = ("solutions", "grader/suites", "tests", "build", ".git")  # not readable by submitted code
MAX_RESTARTS = 3
CGROUP_PIDS = 256  # processes and threads of one student process, all together
REST_SCAN_S = 0.5


def student_uid() -> int | None:
    return uid_for_judge(os.getpid()) if os.geteuid() == 0 else None


class StudentProcess:
    def __init__(self, exercise: str, source: str, imports: list[str], *, memory_mb: int, cpu_s: float,
                 hide: tuple[str, ...] = (), notebook: str | None = None):
        self.exercise = exercise
        self.filename = f"<your {exercise}>"
        self.job = {"exercise": exercise, "source": source, "imports": imports, "filename": self.filename,
                    "memory_mb": memory_mb, "cpu_s": int(cpu_s + STARTUP_CPU_S), "judge_pid": os.getpid(),
                    "uid": student_uid(), "hide": [str(REPO_ROOT / h) for h in HIDDEN] + list(hide),
                    "reach": [str(REPO_ROOT)], "world": world.wanted(),
                    # the course modules of the release through this notebook (grader.authoring.release): an
                    # answer in course/ to an exercise of a notebook still open is not there to call
                    "course_files": None if notebook is None else
                    [str(f) for f in release(number(notebook)).course_files()]}
        self.cgroup: world.Cgroup | None = None  # where the machine gives one: CPU, memory, kill (grader.judging.world)
        self._pidns: str | None = None
        self.proc: subprocess.Popen | spawn.Forked | None = None
        self.restarts = 0
        self.budget_s = float("inf")  # CPU seconds the current check may still use
        self.budget_start = 0.0
        self.check_budget = float("inf")
        self._cpu_read_at = 0.0
        self._rest_at, self._rest_cpu = float("-inf"), 0.0  # CPU of the processes it started and did not wait for
        self.printed = Printed()  # what the student's code printed, over restarts (grader.judging.printed)
        self.out: int | None = None  # the read end of its stdout and stderr

    # ----------------------------------------------------------------- life cycle
    def start(self) -> dict:
        self.spawn()
        return self.wait_started()

    def spawn(self, fork: bool = False) -> None:
        """Start the student process: a fresh interpreter, or (``fork``, only while this process
        holds nothing secret: before the judge imports the suite or the solutions) a fork of this
        one, which saves the interpreter's start-up and the imports already made (torch)."""
        uid = self.job["uid"]
        if self.job["world"]:  # its working directory is a tmpfs of its own world (grader.judging.world): nothing here
            workdir = "/"
        else:
            workdir = tempfile.mkdtemp(prefix="grader-student-", dir="/tmp" if os.path.isdir("/tmp") else None)
            if uid is not None:
                os.chown(workdir, uid, uid)
            os.chmod(workdir, 0o700)
        self.workdir = workdir
        self.cache = wire.ModuleCache()  # a new process holds no module yet
        req_r, req_w = spawn.pipe()  # room for a whole call, so that neither side waits to write
        ans_r, ans_w = spawn.pipe()
        # Its stdout and stderr: a pipe this side drains as it waits (grader.judging.printed), never a file the
        # student process could replace or fill.
        out_r, out_w = spawn.pipe()
        os.set_blocking(out_r, False)
        env = spawn.child_env(workdir)
        try:
            if fork:
                self.proc = _fork_student(workdir, env, out_w, req_r, ans_w)
            else:
                self.proc = subprocess.Popen(
                    [sys.executable, "-m", "grader.judging.student", str(req_r), str(ans_w)], stdin=subprocess.DEVNULL,
                    stdout=out_w, stderr=out_w, cwd=workdir, env=env, start_new_session=True,
                    pass_fds=(req_r, ans_w))
        finally:
            os.close(out_w)
            os.close(req_r)
            os.close(ans_w)
        self.req, self.ans, self.out = req_w, ans_r, out_r
        self._pidns = None
        if os.geteuid() == 0:  # before it reads its job, so everything it starts is in the cgroup
            self.cgroup = world.Cgroup.create(world.cgroup_name(os.getpid(), self.proc.pid), self.job["memory_mb"] << 20,
                                              CGROUP_PIDS)
            if self.cgroup is not None:
                try:
                    self.cgroup.add(self.proc.pid)
                except OSError:
                    self.cgroup.remove()
                    self.cgroup = None
        wire.write_frame(self.req, {**self.job, "workdir": workdir})

    def wait_started(self) -> dict:
        """The start-up event: ``loaded``, ``load_error``, or ``sandbox_error`` -- the grader's own
        failure, which only the first frame may report, before any submitted code has run (the
        student process sends ``locked`` once it is locked in; after that, a ``sandbox_error`` is
        the submission's word, and is taken as its load error)."""
        try:
            first, _ = self._read(deadline_cpu=STARTUP_CPU_S, wall_s=STARTUP_S)
            if isinstance(first, dict) and first.get("event") == Event.SANDBOX_ERROR:
                return {"event": Event.SANDBOX_ERROR, "detail": str(first.get("detail", ""))[:DETAIL_CHARS]}
            if not (isinstance(first, dict) and first.get("event") == "locked"):
                raise wire.WireError("no start-up message")
            event, _ = self._read(deadline_cpu=STARTUP_CPU_S, wall_s=STARTUP_S)
        except (EOFError, wire.WireError, CheckTimeout, OSError) as err:
            return {"event": Event.LOAD_ERROR, "detail": "the process that runs your code ended before it was ready "
                                                     f"({self._death(str(err))})"}
        if not isinstance(event, dict) or event.get("event") not in (Event.LOADED, Event.LOAD_ERROR):
            return {"event": Event.LOAD_ERROR, "detail": "the process that runs your code sent no start-up message "
                                                     f"({self._death('')})"}
        return {"event": event["event"], "detail": str(event.get("detail", ""))[:DETAIL_CHARS]}

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def ensure(self) -> None:
        if self.alive():
            return
        if self.restarts >= MAX_RESTARTS:
            raise StudentError("not run: your code's process kept ending (it was restarted "
                               f"{MAX_RESTARTS} times)")
        self.restarts += 1
        self.stop()
        event = self.start()
        if event.get("event") != Event.LOADED:
            raise StudentError(f"your cell could not be run again: {event.get('detail', '')}")
        self.budget_start = self.cpu_time()  # the new process's start-up is not the check's

    def stop(self) -> None:
        """Kill the student process and every process it started; remove its files."""
        if self.proc is None:
            return
        self.drain_output()
        for fd in (getattr(self, "req", None), getattr(self, "ans", None), self.out):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.req = self.ans = self.out = None
        if self.cgroup is not None:
            self.cgroup.kill()
        kill_tree(self.proc, self.job["uid"])
        if self.cgroup is not None:
            self.cgroup.remove()
            self.cgroup = None
        self.proc = None
        self._rest_at, self._rest_cpu = float("-inf"), 0.0
        if self.workdir != "/":
            shutil.rmtree(self.workdir, ignore_errors=True)

    # ----------------------------------------------------------------- CPU budget
    def cpu_time(self) -> float:
        """CPU seconds used by the student process and everything it started: its threads, the children
        it waited for, and those it did not (a computation handed to a child that is never waited for
        is counted too)."""
        if self.proc is None:
            return 0.0
        if self.cgroup is not None:  # every process it started, waited for or not, gone or not
            return self.cgroup.cpu_s()
        now = time.monotonic()
        if now - self._rest_at > REST_SCAN_S:  # a scan of /proc: at most twice a second
            if self.job["world"] and self._pidns is None:
                try:  # the PID namespace its pid 1 lives in (grader.judging.world)
                    ns = os.readlink(f"/proc/{self.proc.pid}/ns/pid_for_children")
                    self._pidns = ns if ns != os.readlink("/proc/self/ns/pid") else None
                except OSError:
                    pass
            self._rest_at, self._rest_cpu = now, cpu_of_the_rest(self.proc.pid, self.job["uid"], self._pidns)
        return cpu_seconds(self.proc.pid) + self._rest_cpu

    def begin_check(self, cpu_budget_s: float, title: str = "", public: bool = False) -> None:
        """A check starts: its CPU budget, and whether what the student's code prints in it may be
        shown (only in a public check: a hidden check's inputs stay hidden)."""
        self.drain_output()
        self.printed.begin(title, public)
        self.check_budget = cpu_budget_s
        self.budget_start = self.cpu_time() if self.alive() else 0.0
        self._cpu_read_at = time.monotonic()

    def drain_output(self) -> None:
        """Take what the student process has printed so far (its writes never wait for long)."""
        if self.out is not None and not drain(self.out, self.printed):
            os.close(self.out)  # end of file: it and all it forked are gone
            self.out = None

    # ----------------------------------------------------------------- calls
    def _read(self, deadline_cpu: float, wall_s: float) -> tuple[dict, bytes]:
        """The next frame from the student process, while its CPU time since ``self.budget_start``
        stays within ``deadline_cpu`` and the wall time within ``wall_s``. The CPU time is read from
        /proc only while the answer is late (50 ms), so a quick call costs no /proc read."""
        start_wall = time.monotonic()
        checked = [start_wall]  # when the CPU time was last read

        def wait() -> None:
            while True:
                watched = [self.ans] if self.out is None else [self.ans, self.out]
                ready, _, _ = select.select(watched, [], [], 0.05)
                if self.out is not None and self.out in ready:
                    self.drain_output()
                if self.ans in ready:
                    return
                if self.proc.poll() is not None:
                    return  # the read sees EOF
                now = time.monotonic()
                if ready and now - checked[0] < 0.05:
                    continue  # output is flowing: read the CPU time at most every 50 ms
                checked[0] = now
                if self.cpu_time() - self.budget_start > deadline_cpu:
                    raise CheckTimeout(f"your code used more than {deadline_cpu:g} s of CPU time")
                if now - start_wall > wall_s:
                    raise CheckTimeout(f"no answer after {wall_s:g} s of wall time (the backstop)")

        return wire.read_frame(self.ans, wait)

    def call(self, name: str, calls: list[tuple[tuple, dict]], wall_s: float, cached: bool = True) -> list:
        """Call the student's ``name`` once per ``(args, kwargs)``, in order, in one round trip; the
        answers. The student's first exception is raised (the later calls are not made). ``cached``:
        whether the modules may be remembered (:class:`grader.judging.wire.ModuleCache`); not the
        judge's throw-away copies."""
        self.ensure()
        enc = wire.Encoder(self.cache if cached else None)
        owner: dict[int, object] = {}  # reference number -> the argument (position or name) it came in with
        encoded = []
        for a, k in calls:
            items = []
            for where, value in [*enumerate(a), *k.items()]:
                start = len(enc.refs)
                items.append(enc.value(value))
                owner.update({r: where for r in range(start, len(enc.refs))})
            encoded.append({"args": {"t": "list", "items": items[:len(a)]},
                            "kwargs": {"t": "dict", "items": dict(zip(k, items[len(a):]))}})
        header = {"op": "call", "fn": name, "calls": encoded, "evict": self.cache.take_evicted(),
                  "print": self.printed.wanted()}
        rng_states = {r: o.bit_generator.state for r, o in enumerate(enc.refs) if isinstance(o, np.random.Generator)}
        now = time.monotonic()
        if now - self._cpu_read_at > 0.05:  # a /proc read at most every 50 ms of calls
            self._cpu_read_at = now
            if self.cpu_time() - self.budget_start > self.check_budget:
                raise CheckTimeout(f"your code used more than {self.check_budget:g} s of CPU time in this check")
        try:
            wire.write_frame(self.req, header, enc.payload)
            answer, payload = self._read(deadline_cpu=self.check_budget, wall_s=wall_s)
        except CheckTimeout as err:
            self.stop()
            raise CheckTimeout(f"{err} in this check (an infinite loop?)") from None
        except (EOFError, BrokenPipeError, OSError) as err:
            raise StudentError(f"your code's process ended during the call ({self._death(str(err))})") from None
        except wire.WireError as err:
            self.stop()
            raise StudentError(f"your function's answer could not be read ({err})") from None
        self.drain_output()  # all it printed before answering is in the pipe by now
        self.printed.count_skipped(answer.get("printed"))
        self.mutated = effects.mutated_arguments(answer, owner, rng_states)
        try:
            return _judge_answer(answer, payload, enc, len(calls))
        except (wire.WireError, KeyError, TypeError, ValueError, RuntimeError) as err:
            raise StudentError(f"your function's answer could not be read ({type(err).__name__}: {err})") from None

    def _death(self, fallback: str) -> str:
        if self.proc is None:
            return fallback
        try:
            code = self.proc.wait(timeout=2)
        except subprocess.TimeoutExpired:
            return fallback
        if code < 0:
            name = signal.Signals(-code).name
            why = {"SIGXCPU": "it used up its CPU time", "SIGSEGV": "it crashed (segmentation fault)",
                   "SIGKILL": "it was killed (out of memory?)", "SIGXFSZ": "it wrote too much output"}
            return why.get(name, f"killed by {name}")
        self.drain_output()
        tail = self.printed.tail.decode("utf-8", "replace").strip()
        last = tail.splitlines()[-1][:200] if tail else ""
        if "MemoryError" in last:
            return "it ran out of memory"
        return f"it exited with status {code}" + (f": {last}" if last else "")


def _fork_student(workdir: str, env: dict, out_fd: int, req_r: int, ans_w: int) -> spawn.Forked:
    pid = os.fork()
    if pid:
        return spawn.Forked(pid)
    try:  # the child: only its two pipes and its output pipe stay open; then it is an ordinary student process
        spawn.become(["grader.judging.student", str(req_r), str(ans_w)], env, workdir,
                     stdin=os.open(os.devnull, os.O_RDONLY), stdout=out_fd, stderr=out_fd, keep=(req_r, ans_w))
        from grader.judging import student

        student.main((req_r, ans_w))
    finally:
        os._exit(1)


# --------------------------------------------------------------------------- reading an answer

def _judge_answer(answer: dict, payload: bytes, enc: wire.Encoder, n_calls: int) -> list:
    dec = wire.AnswerDecoder(payload, enc.refs)
    states = answer.get("state") or {}
    if not isinstance(states, dict):
        raise wire.WireError("bad state")
    for key, st in states.items():
        if not (isinstance(key, str) and key.isdigit() and int(key) < len(enc.refs)) or not isinstance(st, dict):
            raise wire.WireError("bad state")
    torch = torch_if_loaded()
    calls = {key: effects.verified_calls(enc.refs[int(key)], st, dec) for key, st in states.items()
             if st.get("calls") and isinstance(enc.refs[int(key)], torch.nn.Module)}  # all, before any state is applied
    for key, st in states.items():
        effects.apply(enc.refs[int(key)], st, dec, enc, calls.get(key))
    written = {int(key) for key, st in states.items() if st.get("grad") is not None}  # a .grad the function filled
    if answer.get("ok") is not True:
        err = answer.get("error") if isinstance(answer.get("error"), dict) else {}
        kind = str(err.get("type", "Error"))[:80]
        message = str(err.get("message", ""))[:DETAIL_CHARS]
        line = err.get("line") if isinstance(err.get("line"), int) else None
        if kind == "NotImplementedError":
            raise NotImplementedError(message)
        raise StudentError(f"{kind}: {message}".strip().rstrip(":"), line)
    values = answer.get("values")
    if not isinstance(values, list) or len(values) != n_calls:
        raise wire.WireError("not one answer per call")
    return [_rebuild(v, dec, enc, written) for v in values]


def _rebuild(node, dec: wire.AnswerDecoder, enc: wire.Encoder, written: set = frozenset()):
    """The returned value; a scalar loss with gradients becomes a tensor wired to the judge's leaves,
    which keeps the reported gradients as ``_judge_vjp`` ([(leaf, gradient)]) for
    :mod:`grader.judging.evidence` to verify. A loss whose function also filled the ``.grad`` of one of
    those leaves is refused: the judge's ``backward()`` would add the reported gradient to that
    ``.grad``, which the judge cannot check."""
    torch = torch_if_loaded()
    if isinstance(node, dict) and node.get("t") == "tensor" and "vjp" in node:
        value = dec.value({k: v for k, v in node.items() if k != "vjp"})
        vjp = node["vjp"]
        if not isinstance(vjp, dict) or value.ndim != 0 or not value.dtype.is_floating_point:
            raise wire.WireError("bad gradient")
        out = value.detach()
        reported = []
        for key, g in vjp.items():
            if not (isinstance(key, str) and key.isdigit() and int(key) < len(enc.refs)):
                raise wire.WireError("bad gradient reference")
            leaf = enc.refs[int(key)]
            grad = dec.tensor(g)
            if not isinstance(leaf, torch.Tensor) or grad.shape != leaf.shape or not leaf.requires_grad or \
                    not grad.dtype.is_floating_point:
                raise wire.WireError("bad gradient")
            if int(key) in written:
                raise EvidenceError("your function filled the .grad of an argument and returned a loss through it: "
                                    "return the loss only (no backward() inside the function; the grader calls it)")
            term = (leaf * grad.to(leaf.dtype)).sum().to(out.dtype)
            out = out + (term - term.detach())
            reported.append((leaf, grad))
        if not out.requires_grad:
            out = out.clone().requires_grad_(True)
        out._judge_vjp = reported
        return out
    if isinstance(node, dict) and node.get("t") in ("tuple", "list") and isinstance(node.get("items"), list) and \
            any(isinstance(n, dict) and "vjp" in n for n in node["items"]):
        items = [_rebuild(n, dec, enc, written) for n in node["items"]]
        return items if node["t"] == "list" else tuple(items)
    return dec.value(node)
