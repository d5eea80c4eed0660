"""The student process: the only place where submitted code runs.

Started by the judge (:mod:`grader.judging.studentproc`) as ``python -m grader.judging.student REQ_FD ANS_FD``, the
file descriptors of two pipes, requests and answers (its stdout and stderr are a third pipe, which the
judge drains with a bound and never reads as a verdict; ``print`` formats only the output the judge
still wants, see :mod:`grader.judging.printed`). Before it runs a line of the submission it locks
itself in (:mod:`grader.judging.sandbox`: namespace, user id, limits).

Then it executes the notebook's import statements and the exercise's cell, says whether that
worked, and serves calls: each request names the exercise function and carries its arguments
(plain data, see :mod:`grader.judging.wire`); each answer carries what the function returned, what
became of every mutable argument, and, for a returned scalar loss, the gradient it sends to
every argument tensor that requires grad (this process calls ``backward``). Nothing it says is
a verdict: the judge checks the data.
"""

from __future__ import annotations

import os
import sys
import traceback

from grader.judging import effects
from grader.judging.sandbox import lock_in

ERROR_CHARS = 600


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


MODULE_CACHE: dict = {}  # key -> a module the judge sent before, in preorder (see grader.judging.wire.ModuleCache)


def serve_call(fn, header: dict, payload: bytes, filename: str) -> tuple[dict, list[bytes]]:
    from grader.judging import wire

    for key in header.get("evict", []):
        MODULE_CACHE.pop(key, None)
    dec = wire.TrustedDecoder(payload, MODULE_CACHE)
    requests = [(dec.value(c["args"]), dec.value(c["kwargs"])) for c in header["calls"]]
    torch = wire.torch_if_loaded()  # imported by now if any tensor or network came in
    snapshots = effects.snapshot(dec)
    calls = effects.record_calls(dec)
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
        answer["state"] = effects.changes(dec, enc, snapshots, calls)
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


def main(fds: tuple[int, int] | None = None) -> None:
    """Serve one exercise: ``python -m grader.judging.student REQ_FD ANS_FD``, or ``main((req, ans))`` in a
    process the judge forked before it loaded anything secret (see ``grader.judging.studentproc``)."""
    from grader.judging import wire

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

    from grader.judging.printed import CappedPrint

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
