"""The judge's side of the student process: start it locked in, call the student's functions
through it, judge nothing it says except as data.

:class:`StudentProcess` starts ``python -m grader.student`` (see that module for how it locks
itself in), counts its CPU time, and kills it and everything it forked. :class:`Functions`
gives the checks ``submission.<name>``: a :class:`RemoteFunction` that sends the arguments,
waits for the answer while the student's CPU time stays within the check's budget, puts what
became of each mutable argument back into the judge's own objects, and returns the answer
rebuilt from plain data -- a returned loss as a tensor whose ``backward()`` delivers exactly the
gradients the student's loss sent to the judge's parameters.
"""

from __future__ import annotations

import fcntl
import os
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import numpy as np

from grader import REPO_ROOT, wire, world
from grader.printed import Printed, drain
from grader.wire import torch_if_loaded
from grader.protocol import DETAIL_CHARS, CheckTimeout, StudentError
from grader.reaper import cpu_of_the_rest, cpu_seconds, kill_tree, uid_for_judge

HIDDEN = ("solutions", "grader/suites", "tests", "build", ".git")  # not readable by submitted code
F_SETPIPE_SZ = 1031
STARTUP_CPU_S = 60.0  # importing torch and the cell
MAX_RESTARTS = 3
CGROUP_PIDS = 256  # processes and threads of one student process, all together
REST_SCAN_S = 0.5


def student_uid() -> int | None:
    return uid_for_judge(os.getpid()) if os.geteuid() == 0 else None


class StudentProcess:
    def __init__(self, exercise: str, source: str, imports: list[str], *, memory_mb: int, cpu_s: float,
                 hide: tuple[str, ...] = ()):
        self.exercise = exercise
        self.filename = f"<your {exercise}>"
        self.job = {"exercise": exercise, "source": source, "imports": imports, "filename": self.filename,
                    "memory_mb": memory_mb, "cpu_s": int(cpu_s + STARTUP_CPU_S), "judge_pid": os.getpid(),
                    "uid": student_uid(), "hide": [str(REPO_ROOT / h) for h in HIDDEN] + list(hide),
                    "reach": [str(REPO_ROOT)], "world": world.wanted()}
        self.cgroup: world.Cgroup | None = None  # where the machine gives one: CPU, memory, kill (grader.world)
        self._pidns: str | None = None
        self.proc: subprocess.Popen | None = None
        self.restarts = 0
        self.budget_s = float("inf")  # CPU seconds the current check may still use
        self.budget_start = 0.0
        self.check_budget = float("inf")
        self._cpu_read_at = 0.0
        self._rest_at, self._rest_cpu = float("-inf"), 0.0  # CPU of the processes it started and did not wait for
        self.printed = Printed()  # what the student's code printed, over restarts (grader.printed)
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
        if self.job["world"]:  # its working directory is a tmpfs of its own world (grader.world): nothing here
            workdir = "/"
        else:
            workdir = tempfile.mkdtemp(prefix="grader-student-", dir="/tmp" if os.path.isdir("/tmp") else None)
            if uid is not None:
                os.chown(workdir, uid, uid)
            os.chmod(workdir, 0o700)
        self.workdir = workdir
        self.cache = wire.ModuleCache()  # a new process holds no module yet
        req_r, req_w = os.pipe()
        ans_r, ans_w = os.pipe()
        for fd in (req_w, ans_w):  # room for a whole call, so that neither side waits to write
            try:
                fcntl.fcntl(fd, F_SETPIPE_SZ, 1 << 20)
            except OSError:
                pass
        # Its stdout and stderr: a pipe this side drains as it waits (grader.printed), never a file the
        # student process could replace or fill.
        out_r, out_w = os.pipe()
        try:
            fcntl.fcntl(out_w, F_SETPIPE_SZ, 1 << 20)
        except OSError:
            pass
        os.set_blocking(out_r, False)
        env = _student_env(workdir)
        try:
            if fork:
                self.proc = _fork_student(workdir, env, out_w, req_r, ans_w)
            else:
                self.proc = subprocess.Popen(
                    [sys.executable, "-m", "grader.student", str(req_r), str(ans_w)], stdin=subprocess.DEVNULL,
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
            first, _ = self._read(deadline_cpu=STARTUP_CPU_S, wall_s=STARTUP_CPU_S * 5)
            if isinstance(first, dict) and first.get("event") == "sandbox_error":
                return {"event": "sandbox_error", "detail": str(first.get("detail", ""))[:DETAIL_CHARS]}
            if not (isinstance(first, dict) and first.get("event") == "locked"):
                raise wire.WireError("no start-up message")
            event, _ = self._read(deadline_cpu=STARTUP_CPU_S, wall_s=STARTUP_CPU_S * 5)
        except (EOFError, wire.WireError, CheckTimeout, OSError) as err:
            return {"event": "load_error", "detail": "the process that runs your code ended before it was ready "
                                                     f"({self._death(str(err))})"}
        if not isinstance(event, dict) or event.get("event") not in ("loaded", "load_error"):
            return {"event": "load_error", "detail": "the process that runs your code sent no start-up message "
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
        if event.get("event") != "loaded":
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
                try:  # the PID namespace its pid 1 lives in (grader.world)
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

    def call(self, name: str, calls: list[tuple[tuple, dict]], wall_s: float) -> list:
        """Call the student's ``name`` once per ``(args, kwargs)``, in order, in one round trip; the
        answers. The student's first exception is raised (the later calls are not made)."""
        self.ensure()
        enc = wire.Encoder(self.cache)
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
        self.mutated = _mutated_arguments(answer, owner, rng_states)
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


class _Forked:
    """The little of ``subprocess.Popen`` that the judge uses, for a forked student process."""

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
                raise subprocess.TimeoutExpired("student", timeout)
            time.sleep(0.005)
        return self.returncode

    def kill(self) -> None:
        try:
            os.kill(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _fork_student(workdir: str, env: dict, out_fd: int, req_r: int, ans_w: int) -> _Forked:
    pid = os.fork()
    if pid:
        return _Forked(pid)
    try:  # the child: only its two pipes and its output pipe stay open; then it is an ordinary student process
        os.setsid()
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.dup2(out_fd, 1)
        os.dup2(out_fd, 2)
        keep = sorted({req_r, ans_w})
        os.closerange(3, keep[0])
        os.closerange(keep[0] + 1, keep[1])
        os.closerange(keep[1] + 1, os.sysconf("SC_OPEN_MAX"))
        os.environ.clear()
        os.environ.update(env)
        os.chdir(workdir)
        sys.argv = ["grader.student", str(req_r), str(ans_w)]
        from grader import student

        student.main((req_r, ans_w))
    finally:
        os._exit(1)


def _student_env(workdir: str) -> dict[str, str]:
    keep = ("PATH", "LANG", "LC_ALL", "VIRTUAL_ENV", "COURSE_FAST", "MUJOCO_GL", "OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE")
    env = {k: v for k, v in os.environ.items() if k in keep}
    env.update(PYTHONPATH=str(REPO_ROOT), HOME=workdir, TMPDIR=workdir, PYTHONDONTWRITEBYTECODE="1",
               MPLBACKEND="Agg", COURSE_PROGRESS="0", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1",
               OPENBLAS_NUM_THREADS="1")
    return env


# --------------------------------------------------------------------------- judging an answer

_CHANGES = ("v", "rg", "gf", "grad")  # what counts as changing an argument in place (with replaced parts)


def _mutated_arguments(answer: dict, owner: dict, rng_states: dict) -> set:
    """The arguments (positions, or names for keyword arguments) whose objects the call changed."""
    out = set()
    states = answer.get("state") if isinstance(answer, dict) else None
    for key, st in (states or {}).items() if isinstance(states, dict) else ():
        if not (isinstance(key, str) and key.isdigit() and isinstance(st, dict)) or int(key) not in owner:
            continue
        ref = int(key)
        if any(k in st for k in _CHANGES) or st.get("params") or st.get("attrs") or \
                (ref in rng_states and st.get("state") != rng_states[ref]):
            out.add(owner[ref])
    return out


def _judge_answer(answer: dict, payload: bytes, enc: wire.Encoder, n_calls: int) -> list:
    dec = wire.AnswerDecoder(payload, enc.refs)
    states = answer.get("state") or {}
    if not isinstance(states, dict):
        raise wire.WireError("bad state")
    for key, st in states.items():
        if not (key.isdigit() and int(key) < len(enc.refs)) or not isinstance(st, dict):
            raise wire.WireError("bad state")
        _apply_state(enc.refs[int(key)], st, dec, enc)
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
    return [_rebuild(v, dec, enc) for v in values]


def _rebuild(node, dec: wire.AnswerDecoder, enc: wire.Encoder):
    """The returned value; a scalar loss with gradients becomes a tensor wired to the judge's leaves."""
    torch = torch_if_loaded()
    if isinstance(node, dict) and node.get("t") == "tensor" and "vjp" in node:
        value = dec.value({k: v for k, v in node.items() if k != "vjp"})
        vjp = node["vjp"]
        if not isinstance(vjp, dict) or value.ndim != 0 or not value.dtype.is_floating_point:
            raise wire.WireError("bad gradient")
        out = value.detach()
        for key, g in vjp.items():
            if not (key.isdigit() and int(key) < len(enc.refs)):
                raise wire.WireError("bad gradient reference")
            leaf = enc.refs[int(key)]
            grad = dec.tensor(g)
            if not isinstance(leaf, torch.Tensor) or grad.shape != leaf.shape or not leaf.requires_grad:
                raise wire.WireError("bad gradient")
            term = (leaf * grad.to(leaf.dtype)).sum().to(out.dtype)
            out = out + (term - term.detach())
        if not out.requires_grad:
            out = out.clone().requires_grad_(True)
        return out
    if isinstance(node, dict) and node.get("t") in ("tuple", "list") and isinstance(node.get("items"), list) and \
            any(isinstance(n, dict) and "vjp" in n for n in node["items"]):
        items = [_rebuild(n, dec, enc) for n in node["items"]]
        return items if node["t"] == "list" else tuple(items)
    return dec.value(node)


def _apply_state(obj, st: dict, dec: wire.AnswerDecoder, enc: wire.Encoder) -> None:
    """Put what the student's call did to an argument into the judge's own object."""
    torch = torch_if_loaded()
    if isinstance(obj, np.ndarray):
        if "v" in st:
            new = dec.value({"t": "nd", **st["v"]})
            if new.shape == obj.shape:
                obj[...] = new
    elif isinstance(obj, torch.Tensor):
        _apply_tensor(obj, st, dec)
    elif isinstance(obj, np.random.Generator):
        try:
            obj.bit_generator.state = st["state"]
        except (TypeError, ValueError, KeyError) as err:
            raise wire.WireError(f"bad generator state ({err})") from None
    elif isinstance(obj, torch.Generator):
        obj.set_state(dec.tensor(st["v"]).to(torch.uint8))
    elif isinstance(obj, torch.nn.Module):
        _apply_module(obj, st, dec, enc)
    else:
        for k, change in (st.get("attrs") or {}).items():
            if k in vars(obj) and isinstance(change, dict) and "new" in change:
                object.__setattr__(obj, k, dec.value(change["new"]))
            elif k in vars(obj) and isinstance(change, dict) and "ref" in change:
                object.__setattr__(obj, k, dec.value({"t": "ref", "ref": change["ref"]}))


def _apply_tensor(obj: torch.Tensor, st: dict, dec: wire.AnswerDecoder) -> None:
    torch = torch_if_loaded()
    if "v" in st:
        new = dec.tensor(st["v"])
        if new.shape == obj.shape:
            with torch.no_grad():
                obj.copy_(new)
    if st.get("gf") and obj.grad_fn is None and obj.dtype.is_floating_point:
        # the student's in-place update was recorded by autograd: make the judge's tensor a
        # non-leaf too (the same value, a graph that leads nowhere)
        if obj.is_leaf and obj.requires_grad:
            obj.requires_grad_(False)
        obj.add_(torch.zeros((), dtype=obj.dtype, requires_grad=True) * 0)
    elif "rg" in st and obj.is_leaf and obj.dtype.is_floating_point:
        obj.requires_grad_(bool(st["rg"]))
    if "grad" in st and obj.is_leaf:
        g = st["grad"]
        if g is None:
            obj.grad = None
        else:
            grad = dec.tensor(g)
            if grad.shape == obj.shape and grad.dtype == obj.dtype:
                obj.grad = grad


def _apply_module(m: torch.nn.Module, st: dict, dec: wire.AnswerDecoder, enc: wire.Encoder) -> None:
    torch = torch_if_loaded()
    params = st.get("params") or {}
    for name, change in params.items():
        if name not in m._parameters or not isinstance(change, dict):
            continue
        if "new" in change:
            new = dec.value(change["new"])
            if new is None:
                m._parameters[name] = None
            elif isinstance(new, torch.Tensor) and new.dtype.is_floating_point:
                m._parameters[name] = torch.nn.Parameter(new.detach(), requires_grad=new.requires_grad)
        elif "ref" in change:
            p = dec.value({"t": "ref", "ref": change["ref"]})
            if isinstance(p, torch.nn.Parameter):
                m._parameters[name] = p
    if isinstance(st.get("training"), bool):
        m.training = st["training"]
    for k, node in (st.get("lists") or {}).items():
        if isinstance(vars(m).get(k), (list, dict)):
            object.__setattr__(m, k, dec.value(node))
    for call in st.get("calls") or []:
        args = tuple(dec.value(call["args"]))
        kwargs = dec.value(call["kwargs"])
        out = dec.value(call["out"])
        for hid, hook in list(m._forward_pre_hooks.items()):
            if m._forward_pre_hooks_with_kwargs.get(hid):
                hook(m, args, kwargs)
            else:
                hook(m, args)
        for hid, hook in list(m._forward_hooks.items()):
            if m._forward_hooks_with_kwargs.get(hid):
                hook(m, args, kwargs, out)
            else:
                hook(m, args, out)


# --------------------------------------------------------------------------- what the checks see

def show(value, limit: int = 60) -> str:
    """A short, student-readable rendering of a value (no memory addresses)."""
    torch = torch_if_loaded()
    if isinstance(value, torch.nn.Module):
        text = type(value).__name__
    elif isinstance(value, torch.Tensor):
        text = f"tensor{list(value.shape)}" if value.numel() > 6 else f"tensor({value.detach().tolist()})"
    elif isinstance(value, np.ndarray):
        text = f"array{list(value.shape)}" if value.size > 6 else f"array({value.tolist()})"
    elif isinstance(value, np.random.Generator):
        text = "rng"
    elif isinstance(value, tuple) and hasattr(value, "_fields"):
        text = type(value).__name__ + "(...)"
    elif isinstance(value, (float, np.floating)):
        text = f"{float(value):.6g}"
    elif isinstance(value, (int, bool, str, type(None))):
        text = repr(value)
    elif isinstance(value, (list, tuple)):
        text = "[" + ", ".join(show(v, 20) for v in value[:4]) + (", ..." if len(value) > 4 else "") + "]"
    else:
        text = type(value).__name__
    return text if len(text) <= limit else text[:limit] + "..."


class RemoteFunction:
    def __init__(self, student: StudentProcess, name: str, functions: "Functions"):
        self.student, self.name, self.functions = student, name, functions

    def __call__(self, *args, **kwargs):
        return self.map([args], [kwargs])[0]

    def map(self, arg_tuples, kwarg_dicts=None) -> list:
        """The answers of one call per argument tuple, made in order in one round trip (see
        :func:`grader.checks.calls`)."""
        arg_tuples = [tuple(a) for a in arg_tuples]
        kwarg_dicts = [{} for _ in arg_tuples] if kwarg_dicts is None else list(kwarg_dicts)
        if not arg_tuples:
            return []
        log = self.functions._log
        args, kwargs = arg_tuples[-1], kwarg_dicts[-1]
        call = f"{self.name}({', '.join([show(a) for a in args] + [f'{k}={show(v)}' for k, v in kwargs.items()])})"
        try:
            out = self.student.call(self.name, list(zip(arg_tuples, kwarg_dicts)), wall_s=self.functions._wall_s())
        except NotImplementedError:
            raise
        except StudentError as err:
            log.append(f"{call} raised {err}" if len(arg_tuples) == 1 else f"one of {len(arg_tuples)} calls raised {err}")
            raise
        finally:
            self.functions._note_changes(getattr(self.student, "mutated", set()))
            self.student.mutated = set()
        log.append(f"{call} returned {show(out[-1])}")
        return out


class Functions:
    """``submission.<name>`` in the judge: the student's functions, called in the student process.

    ``parameters`` names the exercise's arguments (the reference's signature) and ``may_modify``
    those the exercise may change in place (a Q-table, a target network, an rng: the suite's
    ``MAY_MODIFY``). A call that changes any other argument spoils the check it is made in (see
    :meth:`forbidden_changes`): a check that computes its expected value from the arguments after
    the call must not be fooled by a function that rewrote them."""

    def __init__(self, student: StudentProcess, wall_s, parameters: tuple[str, ...] = (),
                 may_modify: tuple[str, ...] = ()):
        self._student = student
        self._log: list[str] = []
        self._wall_s = wall_s
        self._parameters = tuple(parameters)
        self._may_modify = set(may_modify)
        self._changed: set[str] = set()

    def _note_changes(self, where: set) -> None:
        for w in where:
            name = self._parameters[w] if isinstance(w, int) and w < len(self._parameters) else str(w)
            if name not in self._may_modify:
                self._changed.add(name)

    def forbidden_changes(self) -> list[str]:
        """The arguments changed in place, that may not be, since the last call of this; then forgets."""
        out, self._changed = sorted(self._changed), set()
        return out

    def __getattr__(self, name: str):
        if name.startswith("_"):
            raise AttributeError(name)
        if name != self._student.exercise:
            raise NotImplementedError(name)
        return RemoteFunction(self._student, name, self)
