"""The student process: the only place where submitted code runs.

Started by the judge (:mod:`grader.remote`) as ``python -m grader.student REQ_FD ANS_FD``, the
file descriptors of two pipes, requests and answers (its stdout and stderr are a third pipe, which the
judge drains with a bound and never reads as a verdict; ``print`` formats only the output the judge
still wants, see :mod:`grader.printed`). Before it runs a line of the submission it locks itself in:

* as root: a private mount namespace in which ``solutions/``, ``grader/suites/``, ``tests/``,
  ``build/`` and ``.git`` of the repository (and any other path the job names) are empty,
  read-only directories; then it drops to a user id of its own, unique to this process and
  unprivileged, so it can signal, trace or read nothing of the grader's, and every process it
  forks can be killed afterwards by that user id;
* always: no new privileges, the parent-death signal (it dies with the judge), and resource
  limits on memory (address space), total CPU time, file size, core dumps and (with its own user
  id) the number of processes.

Then it executes the notebook's import statements and the exercise's cell, says whether that
worked, and serves calls: each request names the exercise function and carries its arguments
(plain data, see :mod:`grader.wire`); each answer carries what the function returned, what
became of every mutable argument, and, for a returned scalar loss, the gradient it sends to
every argument tensor that requires grad (this process calls ``backward``). Nothing it says is
a verdict: the judge checks the data.
"""

from __future__ import annotations

import ctypes
import os
import resource
import sys
import traceback

CLONE_NEWNS = 0x00020000
MS_RDONLY, MS_NOSUID, MS_NODEV, MS_NOEXEC, MS_BIND, MS_MOVE, MS_REC, MS_PRIVATE = 1, 2, 4, 8, 4096, 8192, 1 << 14, 1 << 18
PR_SET_PDEATHSIG, PR_SET_NO_NEW_PRIVS = 1, 38
ERROR_CHARS = 600


def lock_in(job: dict) -> None:
    """Namespace, user id and limits (see the module docstring). Raises if a step that must
    work does not."""
    libc = ctypes.CDLL(None, use_errno=True)
    uid = job.get("uid")
    if job.get("world"):  # the whitelisted world (grader.world); this process ends there, its pid 1 goes on
        if os.getppid() != job.get("judge_pid", os.getppid()):
            os._exit(1)  # the judge is already gone
        libc.prctl(PR_SET_PDEATHSIG, 9, 0, 0, 0)
        if os.geteuid() == 0 and uid:
            resource.setrlimit(resource.RLIMIT_NPROC, (job.get("max_procs", 64),) * 2)
            _refuse_an_account(uid)
        from grader import REPO_ROOT, world

        world.enter(REPO_ROOT, uid if os.geteuid() == 0 else None)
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
    libc.prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0)
    libc.prctl(PR_SET_PDEATHSIG, 9, 0, 0, 0)  # SIGKILL when the judge goes (set after setuid)
    if os.getppid() != job.get("judge_pid", os.getppid()):
        os._exit(1)  # the judge is already gone
    mem = int(job["memory_mb"]) << 20
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    resource.setrlimit(resource.RLIMIT_CPU, (int(job["cpu_s"]), int(job["cpu_s"]) + 5))
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 << 20,) * 2)
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _refuse_an_account(uid: int) -> None:
    """The student's user id must be nobody's: on a host whose directory (LDAP, SSSD) names it, the
    student would run as that person, and the reaper would kill that person's processes."""
    import pwd

    try:
        owner = pwd.getpwuid(uid).pw_name
    except KeyError:
        return
    raise OSError(f"user id {uid} belongs to the account {owner!r}; change grader.reaper.UID_BASE")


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


def _error(exc: BaseException, filename: str) -> dict:
    lines = [f.lineno for f in traceback.extract_tb(exc.__traceback__) if f.filename == filename]
    return {"type": type(exc).__name__, "message": str(exc)[:ERROR_CHARS], "line": lines[-1] if lines else None}


def _load(job: dict) -> dict:
    """Run the notebook's imports and the exercise's cell; the namespace or the error."""
    namespace: dict = {"__name__": "__submission__"}
    for statement in job["imports"]:
        try:
            exec(compile(statement, "<notebook imports>", "exec"), namespace)
        except BaseException:  # noqa: BLE001 -- an import that fails in the notebook fails here too
            pass
    exec(compile(job["source"], job["filename"], "exec"), namespace)
    return namespace


def _scalar_losses(value, found: list) -> None:
    torch = sys.modules.get("torch")
    if torch is None:
        return
    if isinstance(value, torch.Tensor):
        if value.ndim == 0 and value.requires_grad and value.grad_fn is not None:
            found.append(value)
    elif isinstance(value, (tuple, list)):
        for v in value[:16]:
            _scalar_losses(v, found)


MODULE_CACHE: dict = {}  # key -> a module the judge sent before, in preorder (see grader.wire.ModuleCache)


def serve_call(fn, header: dict, payload: bytes, filename: str) -> tuple[dict, list[bytes]]:
    import numpy as np

    from grader import wire

    for key in header.get("evict", []):
        MODULE_CACHE.pop(key, None)
    dec = wire.TrustedDecoder(payload, MODULE_CACHE)
    requests = [(dec.value(c["args"]), dec.value(c["kwargs"])) for c in header["calls"]]
    torch = wire.torch_if_loaded()  # imported by now if any tensor or network came in
    snapshots = _snapshot(dec)
    calls = _record_calls(dec)
    enc = wire.AnswerEncoder({id(o): r for r, o in dec.refs.items()})
    leaves = {r: t for r, t in dec.refs.items() if isinstance(t, torch.Tensor) and t.requires_grad and t.is_leaf}
    results, error = [], None
    for args, kwargs in requests:  # in order; the first exception ends the batch
        try:
            out = fn(*args, **kwargs)
        except BaseException as exc:  # noqa: BLE001 -- the student's exception is the answer
            error = _error(exc, filename)
            break
        error = _backward(out, leaves, filename, enc)
        if error is not None:
            break
        results.append(out)
    answer = {"ok": error is None, "error": error}
    try:
        values = []
        for out in results:
            node = enc.value(out)
            _attach_vjps(node, out, _VJPS)
            values.append(node)
        answer["values"] = values
        answer["state"] = _states(dec, enc, snapshots, calls, np, torch)
    except BaseException as exc:  # noqa: BLE001 -- e.g. a tensor subclass that cannot be read
        answer = {"ok": False, "error": {"type": "AnswerError", "message": f"the answer could not be sent: {exc}"[:ERROR_CHARS],
                                          "line": None}}
        enc = wire.AnswerEncoder({})
    return answer, enc.payload


_VJPS: dict = {}  # id(returned loss) -> {leaf ref: gradient}, for the answer being built


def _backward(out, leaves: dict, filename: str, enc) -> dict | None:
    """For each scalar loss in ``out``: the gradient it sends to every leaf argument (the leaves'
    own ``.grad`` is left as the student's function left it). The error, if backward raised."""
    losses: list = []
    _scalar_losses(out, losses)
    for loss in losses:
        before = {r: t.grad for r, t in leaves.items()}
        for t in leaves.values():
            t.grad = None
        try:
            loss.backward(retain_graph=True)
        except BaseException as exc:  # noqa: BLE001
            return _error(exc, filename)
        _VJPS[id(loss)] = {str(r): enc.tensor_data(t.grad) for r, t in leaves.items() if t.grad is not None}
        for r, t in leaves.items():
            t.grad = before[r]
    return None


def _attach_vjps(node, value, vjps: dict) -> None:
    if not vjps:
        return
    if isinstance(node, dict) and node.get("t") == "tensor" and id(value) in vjps:
        node["vjp"] = vjps[id(value)]
    elif isinstance(node, dict) and node.get("t") in ("tuple", "list") and isinstance(value, (tuple, list)):
        for n, v in zip(node["items"], value):
            _attach_vjps(n, v, vjps)


def _snapshot(dec) -> dict:
    import numpy as np

    from grader.wire import torch_if_loaded

    torch = torch_if_loaded()

    snap = {}
    for r, o in dec.refs.items():
        if isinstance(o, np.ndarray):
            snap[r] = o.copy()
        elif isinstance(o, torch.Tensor):
            snap[r] = (o.detach().clone(), o.requires_grad, o.grad)
        elif isinstance(o, torch.nn.Module):  # its mode, and the parameter slots that hold None (Linear(bias=False))
            snap[r] = (o.training, frozenset(k for k, p in o._parameters.items() if p is None))
        elif not isinstance(o, (np.random.Generator, torch.Generator)):
            snap[r] = dict(vars(o))
    return snap


def _record_calls(dec) -> dict:
    """Forward pre-hooks and hooks on the modules the judge watches: their inputs and outputs."""
    calls: dict[int, list] = {}
    for r in dec.hooked:
        m = dec.refs[r]
        calls[r] = []

        def hook(module, args, kwargs, output, _log=calls[r]):
            _log.append((args, kwargs, output))

        m.register_forward_hook(hook, with_kwargs=True)
    return calls


def _states(dec, enc, snap, calls, np, torch) -> dict:
    known = {id(o): r for r, o in dec.refs.items()}
    out = {}
    for r, o in dec.refs.items():
        st: dict = {}
        if isinstance(o, np.ndarray):
            before = snap[r]
            if o.shape != before.shape or o.dtype != before.dtype or o.tobytes() != before.tobytes():
                st["v"] = enc.array(o)
        elif isinstance(o, torch.Tensor):
            values, rg, grad = snap[r]
            if o.shape != values.shape or not torch.equal(o.detach(), values):
                st["v"] = enc.tensor_data(o)
            if o.requires_grad != rg:
                st["rg"] = o.requires_grad
            if o.grad_fn is not None:
                st["gf"] = True
            if o.grad is not grad:
                st["grad"] = enc.tensor_data(o.grad) if isinstance(o.grad, torch.Tensor) else None
        elif isinstance(o, np.random.Generator):
            st["state"] = o.bit_generator.state
        elif isinstance(o, torch.Generator):
            st["v"] = enc.tensor_data(o.get_state())
        elif isinstance(o, torch.nn.Module):
            training, empty = snap[r]
            replaced = {k: {"new": enc.value(p)} for k, p in o._parameters.items()
                        if (k not in empty if p is None else id(p) not in known)}
            if replaced:  # a parameter that is not the one the judge sent (or a slot emptied)
                st["params"] = replaced
            if o.training != training:
                st["training"] = o.training
            if type(o).__module__ == "grader.testnets":  # probes such as Recording keep lists of outputs
                lists = {k: enc.value(v) for k, v in vars(o).items()
                         if not k.startswith("_") and isinstance(v, (list, dict)) and v}
                if lists:
                    st["lists"] = lists
            if r in calls:
                st["calls"] = [{"args": enc.value(list(a)), "kwargs": enc.value(dict(kw)), "out": enc.value(y)}
                               for a, kw, y in calls[r][:1000]]
        else:
            before = snap[r]
            rebound = {k: ({"ref": known[id(v)]} if id(v) in known else {"new": enc.value(v)})
                       for k, v in vars(o).items() if k in before and v is not before[k]}
            if rebound:
                st["attrs"] = rebound
        if st:
            out[str(r)] = st
    return out


def main(fds: tuple[int, int] | None = None) -> None:
    """Serve one exercise: ``python -m grader.student REQ_FD ANS_FD``, or ``main((req, ans))`` in a
    process the judge forked before it loaded anything secret (see ``grader.remote``)."""
    from grader import wire

    global REQUESTS_FD, ANSWERS_FD
    REQUESTS_FD, ANSWERS_FD = fds if fds is not None else (int(sys.argv[1]), int(sys.argv[2]))

    header, _ = wire.read_frame(REQUESTS_FD)
    job = header
    try:
        lock_in(job)
    except BaseException as exc:  # noqa: BLE001
        wire.write_frame(ANSWERS_FD, {"event": "sandbox_error", "detail": f"{type(exc).__name__}: {exc}"[:ERROR_CHARS]})
        return
    # Before any submitted code runs: from here on, nothing this process says can be the grader's fault
    # (the judge takes a sandbox_error only in place of this frame).
    wire.write_frame(ANSWERS_FD, {"event": "locked"})
    os.chdir("/exercise" if job.get("world") else job["workdir"])
    import builtins

    from grader.printed import CappedPrint

    capped = builtins.print = CappedPrint(allowance=4096)  # start-up output: only its tail is kept
    filename = job["filename"]
    try:
        namespace = _load(job)
    except BaseException as exc:  # noqa: BLE001 -- anything the student's cell raises
        e = _error(exc, filename)
        wire.write_frame(ANSWERS_FD, {"event": "load_error", "detail": f"{e['type']}: {e['message']}"})
        return
    fn = namespace.get(job["exercise"])
    wire.write_frame(ANSWERS_FD, {"event": "loaded", "callable": callable(fn)})
    while True:
        try:
            header, payload = wire.read_frame(REQUESTS_FD)
        except EOFError:
            break
        if header.get("op") != "call":
            break
        target = namespace.get(header.get("fn", ""))
        wanted = header.get("print")
        capped.allowance = min(wanted, 1 << 16) if isinstance(wanted, int) else 0
        answer, blobs = serve_call(target, header, payload, filename)
        _VJPS.clear()
        answer["printed"], capped.skipped = capped.skipped, 0
        for stream in (sys.stdout, sys.stderr):  # what the call printed reaches the judge before its answer
            try:
                stream.flush()
            except BaseException:  # noqa: BLE001 -- a stream the student's code replaced or closed
                pass
        wire.write_frame(ANSWERS_FD, answer, blobs)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
