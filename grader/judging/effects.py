"""The side effects of a call, written once for both sides: what the student's function did to its
arguments, taken on the student side and put back into the judge's own objects.

The student process snapshots every argument the judge sent (:func:`snapshot`, and :func:`record_calls`
on the modules whose calls the judge watches), calls the function, and reports what changed
(:func:`changes`): for each changed argument, by its reference number in the request, a dict of

=========================  ==================================================================
argument                   keys (absent: unchanged)
=========================  ==================================================================
``np.ndarray``             ``v``: its new values
``torch.Tensor``           ``v``: new values; ``rg``: new ``requires_grad``; ``gf``: an in-place
                           update recorded by autograd (it is no leaf any more); ``grad``: its new
                           ``.grad`` (None: cleared)
``np.random.Generator``    ``state``: its bit generator's state (always sent; the judge compares)
``torch.Generator``        ``v``: its state
``torch.nn.Module``        ``params``: replaced parameter slots (``{"new": value}`` or ``{"ref": n}``);
                           ``training``: the new mode; ``calls``: the watched forward calls (args,
                           kwargs, out)
any other object           ``attrs``: rebound attributes (``{"new": value}`` or ``{"ref": n}``)
=========================  ==================================================================

The judge puts each change into its own object (:func:`apply`), and tells which arguments the call
changed at all (:func:`mutated_arguments`, for the suites' ``MAY_MODIFY`` rule). Values travel as
:mod:`grader.judging.wire` encodes them; nothing is believed that does not fit the judge's object.

Two of these are evidence a check may read, not just state, and the judge checks them before it
believes them. A watched module's ``calls`` are replayed into the judge's hooks only once the judge,
calling its own copy of the module on each logged input, gets the logged output
(:func:`verified_calls`; a mismatch fails the check). A ``grad`` is applied as it came: the checks
read it only to see that a function filled a ``.grad`` it should have left alone, which a forgery
could only make worse; but a call that also returns a loss with gradients into that tensor is
refused (:func:`grader.judging.studentproc._rebuild`), since the judge's ``backward()`` would add the
loss's gradient to it. The gradient a returned loss reports is verified by
:mod:`grader.judging.evidence`. Probes of :mod:`grader.testnets` keep no lists of outputs: what a
check reads of them is a parameter's gradient, verified like any other.
"""

from __future__ import annotations

import numpy as np

from grader.judging import wire
from grader.judging.protocol import EvidenceError
from grader.judging.wire import torch_if_loaded

IN_PLACE = ("v", "rg", "gf", "grad")  # the keys above that mean the object itself was changed in place


# --------------------------------------------------------------------------- the student's side

def snapshot(dec) -> dict:
    """What the judge sent, as it was before the call: the arguments' values and what :func:`changes` compares."""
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


def record_calls(dec) -> dict:
    """Forward pre-hooks and hooks on the modules the judge watches: their inputs and outputs."""
    calls: dict[int, list] = {}
    for r in dec.hooked:
        m = dec.refs[r]
        calls[r] = []

        def hook(module, args, kwargs, output, _log=calls[r]):
            _log.append((args, kwargs, output))

        m.register_forward_hook(hook, with_kwargs=True)
    return calls


def changes(dec, enc, snap: dict, calls: dict) -> dict:
    """What the call did to each argument, by reference number (the table of the module docstring)."""
    torch = torch_if_loaded()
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


# --------------------------------------------------------------------------- the judge's side

def mutated_arguments(answer: dict, owner: dict, rng_states: dict) -> set:
    """The arguments (positions, or names for keyword arguments) whose objects the call changed."""
    out = set()
    states = answer.get("state") if isinstance(answer, dict) else None
    for key, st in (states or {}).items() if isinstance(states, dict) else ():
        if not (isinstance(key, str) and key.isdigit() and isinstance(st, dict)) or int(key) not in owner:
            continue
        ref = int(key)
        if any(k in st for k in IN_PLACE) or st.get("params") or st.get("attrs") or \
                (ref in rng_states and st.get("state") != rng_states[ref]):
            out.add(owner[ref])
    return out


def apply(obj, st: dict, dec: wire.AnswerDecoder, enc: wire.Encoder, calls: list | None = None) -> None:
    """Put what the student's call did to an argument into the judge's own object; ``calls``: a
    watched module's calls, as :func:`verified_calls` returned them (replayed into its hooks)."""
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
        _apply_module(obj, st, dec, enc, calls)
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


def _apply_module(m: torch.nn.Module, st: dict, dec: wire.AnswerDecoder, enc: wire.Encoder,
                  calls: list | None) -> None:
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
    for args, kwargs, out in calls or ():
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


def verified_calls(m: torch.nn.Module, st: dict, dec: wire.AnswerDecoder) -> list:
    """A watched module's logged calls, ``[(args, kwargs, out)]``, each checked before the call's
    other effects are applied: the judge calls its own module (the same class and parameters, as
    the student's function found them) on the logged inputs, without its hooks, and the logged
    output must be what it computes. Every call the student process logged is checked (its side
    sends at most the first 1000, one forward pass of the judge's each); a mismatch raises
    :class:`~grader.judging.protocol.EvidenceError`."""
    torch = torch_if_loaded()
    out = []
    for call in st.get("calls") or []:
        if not isinstance(call, dict):
            raise wire.WireError("bad call log")
        args, kwargs, logged = dec.value(call.get("args")), dec.value(call.get("kwargs")), dec.value(call.get("out"))
        if not isinstance(args, list) or not isinstance(kwargs, dict):
            raise wire.WireError("bad call log")
        if not _same_output(_forward_without_hooks(m, args, kwargs), logged):
            raise EvidenceError(f"the recorded calls of {type(m).__name__} do not match what it computes on the "
                                "recorded inputs: a call log is checked against the module itself")
        out.append((tuple(args), kwargs, logged))
    return out


_HOOKS = ("_forward_pre_hooks", "_forward_hooks", "_backward_hooks", "_backward_pre_hooks")


def _forward_without_hooks(m, args, kwargs):
    torch = torch_if_loaded()
    saved = [(getattr(sub, name), dict(getattr(sub, name))) for sub in m.modules() for name in _HOOKS]
    for table, _ in saved:
        table.clear()
    try:
        with torch.no_grad():
            return m(*args, **kwargs)
    except Exception:  # noqa: BLE001 -- inputs the module cannot take were never its call
        return _NOT_COMPUTED
    finally:
        for table, items in saved:
            table.update(items)


_NOT_COMPUTED = object()
OUTPUT_RTOL, OUTPUT_ATOL = 1e-5, 1e-6  # the same code on the same inputs: only the order of a sum may differ


def _same_output(mine, logged) -> bool:
    torch = torch_if_loaded()
    if isinstance(mine, torch.Tensor):
        if not isinstance(logged, torch.Tensor) or mine.shape != logged.shape or mine.dtype != logged.dtype:
            return False
        if not mine.dtype.is_floating_point:
            return torch.equal(mine, logged)
        a, b = mine.detach().double(), logged.detach().double()
        scale = float(a.abs().max()) if a.numel() else 0.0
        return bool(torch.allclose(a, b, rtol=OUTPUT_RTOL, atol=OUTPUT_ATOL * (1 + scale), equal_nan=True))
    if isinstance(mine, (tuple, list)):
        return isinstance(logged, (tuple, list)) and len(mine) == len(logged) and \
            all(_same_output(x, y) for x, y in zip(mine, logged))
    if mine is _NOT_COMPUTED or isinstance(mine, (torch.nn.Module, np.ndarray)):
        return False
    try:
        return bool(mine == logged)
    except Exception:  # noqa: BLE001
        return False
