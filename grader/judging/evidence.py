"""The gradient a returned loss reports, checked against the loss's own values.

The student process computes the gradient of a returned scalar loss (``backward`` runs there, see
:mod:`grader.judging.student`), and the judge's copy of the loss delivers exactly that gradient
(:func:`grader.judging.studentproc._rebuild`). That gradient is the student process's word, so
before a check sees it the judge tests it by finite differences along a few directions ``d`` in
the space of the loss's leaves (every floating-point tensor of the call's arguments that requires
grad, module parameters included, to which the reported gradient is not zero): it calls the
student's function again on copies of the arguments moved to ``x + h d`` and ``x - h d``, all of
them in one more round trip, and compares how the loss's value changed with what the reported
gradient predicts.

A leaf whose reported gradient is zero is left where it is: the loss may depend on it through a
stop-gradient (``weights.detach()``, a target, a temperature), where its value moves and its gradient
is zero by design. So what the judge cannot see is a gradient forged to zero, which is the gradient
of the same function with that input detached: an answer the function could have given honestly.
For the same reason an input that reaches the loss both with and without a stop-gradient would be
refused; no answer of this course's exercises does that.

Kinks (ReLU, clamp, min and max, Huber's bend) make a central difference wrong where the point
lies on one; so the test is the one a piecewise-smooth function passes wherever it is: the
reported directional derivative ``<g, d>`` must lie between the two one-sided differences
``(L(x + h d) - L(x)) / h`` and ``(L(x) - L(x - h d)) / h`` (on a smooth stretch they differ only by
the curvature, ``h d^T H d``), widened by the float32 rounding of the three values. That holds wherever the function is smooth
along ``d`` on each side, and at kinks of one kind (a clamp at its upper bounds, or at its lower
ones: each one-sided slope is one of torch's choices); a point that lies exactly on kinks of both
kinds at once (a clamp with one entry at each bound) can be refused, since torch's gradient there
mixes the two sides. No check of this course's evaluates a loss at such a point (measured: the
honest answers' largest excursion over the interval is 0.16 of the tolerance). A gradient off
by ``delta`` moves ``<g, d>`` by ``<delta, d>`` outside that interval once ``h <delta, d>`` exceeds the
curvature and the rounding; the first direction is the reported gradient itself, the second is
random (drawn from the operating system's entropy, in the judge, after the student process was
forked). Perturbed inputs are realised in the leaves' own dtype and the change actually made is
what the prediction uses.

Cost: two directions, so four more calls of the student's function for each verified loss. Every
loss of a check's first :data:`ALWAYS` loss-returning calls is verified, and each later one with
probability :data:`LATER`, along one direction (the sum of the two), so that a learning check's
hundreds or thousands of updates are sampled rather than repeated: about 3% more calls of the
loss there (one update in 16 along two directions would be 25%). A function that forges the gradient of ``n`` later updates goes unseen with
probability ``(1 - 1/64)^n``: 4% for 200.
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from grader.judging.protocol import EvidenceError
from grader.judging.wire import torch_if_loaded

ALWAYS = 4  # the first loss-returning calls of a check: each verified, along two directions
LATER = 1 / 64  # each later one: verified with this probability, along one
REL_STEP = 1e-3  # h = REL_STEP * max(|x|, 1), x all the leaves' values; |d| = 1
ROUNDING = 1e-5  # the float32 rounding of a loss value, relative to |L| + |g| |x| (about 170 float32 epsilons)
RTOL = 1e-2  # and one percent of the largest change measured or predicted

_RNG: list = []


def _rng() -> np.random.Generator:
    if not _RNG:
        _RNG.append(np.random.default_rng())  # fresh entropy from the OS, drawn in the judge
    return _RNG[0]


def losses(value, path: tuple = ()):
    """(path, loss) for each returned loss that came with gradients, as :func:`_rebuild` made it."""
    torch = torch_if_loaded()
    if isinstance(value, torch.Tensor):
        if getattr(value, "_judge_vjp", None) is not None:
            yield path, value
    elif isinstance(value, (tuple, list)):
        for i, v in enumerate(value[:16]):
            yield from losses(v, (*path, i))


def _at(value, path: tuple):
    for i in path:
        if not isinstance(value, (tuple, list)) or i >= len(value):
            return None
        value = value[i]
    return value


def _tensors(value, found: dict, depth: int = 0) -> None:
    """Every tensor reachable from the arguments (the objects the encoder sends), by id."""
    torch = torch_if_loaded()
    if depth > 32 or id(value) in found:
        return
    if isinstance(value, torch.Tensor):
        found[id(value)] = value
    elif isinstance(value, torch.nn.Module):
        found[id(value)] = value
        for t in (*value.parameters(), *value.buffers()):
            found.setdefault(id(t), t)
        for sub in value.modules():
            for k, x in vars(sub).items():
                if not k.startswith("_"):
                    _tensors(x, found, depth + 1)
    elif isinstance(value, (tuple, list)):
        for x in value:
            _tensors(x, found, depth + 1)
    elif isinstance(value, dict):
        for x in value.values():
            _tensors(x, found, depth + 1)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        found[id(value)] = value
        for x in vars(value).values():
            _tensors(x, found, depth + 1)


@dataclasses.dataclass
class _Probe:
    index: int  # which call of the batch
    leaves: list  # the judge's leaf tensors
    x: np.ndarray  # their values, flat, float64
    losses: list  # [(path, L0, g flat float64)]
    calls: list = dataclasses.field(default_factory=list)  # the perturbed (args, kwargs)
    deltas: list = dataclasses.field(default_factory=list)  # the change each made to x, flat float64
    step: float = 0.0


def _flat(tensors) -> np.ndarray:
    if not tensors:
        return np.zeros(0)
    return np.concatenate([t.detach().double().reshape(-1).cpu().numpy() for t in tensors])


def _copy(args: tuple, kwargs: dict, tensors: dict):
    """A deep copy of one call's arguments, with ``memo`` to find each copy; tensors that deepcopy
    refuses (ones with a history) become leaves with the same values and flag, as the student
    process sees them; torch Generators get the same state; copied modules lose the judge's hooks."""
    torch = torch_if_loaded()
    memo: dict = {}
    for t in tensors.values():
        if isinstance(t, torch.Tensor) and not t.is_leaf:
            memo[id(t)] = t.detach().clone().requires_grad_(t.requires_grad)
    found: dict = {}
    _generators((args, kwargs), found)
    for g in found.values():
        twin = torch.Generator()
        twin.set_state(g.get_state())
        memo[id(g)] = twin
    a, k = copy.deepcopy((args, kwargs), memo)
    for v in list(memo.values()):
        if isinstance(v, torch.nn.Module):
            for name in ("_forward_pre_hooks", "_forward_hooks", "_backward_hooks", "_backward_pre_hooks"):
                getattr(v, name).clear()
    return a, k, memo


def _generators(value, found: dict, depth: int = 0) -> None:
    torch = torch_if_loaded()
    if depth > 32:
        return
    if isinstance(value, torch.Generator):
        found[id(value)] = value
    elif isinstance(value, (tuple, list)):
        for x in value:
            _generators(x, found, depth + 1)
    elif isinstance(value, dict):
        for x in value.values():
            _generators(x, found, depth + 1)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for x in vars(value).values():
            _generators(x, found, depth + 1)


def plan(arg_tuples, kwarg_dicts, outs, state: dict) -> list[_Probe]:
    """The calls whose losses are verified (``state`` counts a check's loss-returning calls), each with
    its perturbed copies of the arguments."""
    torch = torch_if_loaded()
    probes = []
    for i, out in enumerate(outs):
        found = list(losses(out))
        if not found:
            continue
        state["n"] = state.get("n", 0) + 1
        later = state["n"] > ALWAYS
        if later and _rng().random() >= LATER:
            continue
        tensors: dict = {}
        _tensors((arg_tuples[i], kwarg_dicts[i]), tensors)
        leaves = {k: t for k, t in tensors.items() if isinstance(t, torch.Tensor) and t.requires_grad
                  and t.dtype.is_floating_point and t.is_leaf}
        for _, loss in found:
            for leaf, _g in loss._judge_vjp:
                leaves.setdefault(id(leaf), leaf)
                tensors.setdefault(id(leaf), leaf)
        reported = [{id(leaf): g for leaf, g in loss._judge_vjp} for _, loss in found]
        # a leaf to which no loss sends a gradient is one the function may have detached (a stop-gradient:
        # its value counts, its gradient is zero by design), so it is not moved
        leaf_list = [t for t in leaves.values() if any(id(t) in r and bool((r[id(t)] != 0).any()) for r in reported)]
        entries = []
        for (path, loss), grads in zip(found, reported):
            g = _flat([grads.get(id(t), torch.zeros(t.shape)) for t in leaf_list])
            entries.append((path, float(loss.detach().double()), g))
        probe = _Probe(i, leaf_list, _flat(leaf_list), entries)
        if probe.x.size == 0:
            continue
        probe.step = REL_STEP * max(float(np.linalg.norm(probe.x)), 1.0)
        directions = []
        g0 = entries[0][2]
        if np.linalg.norm(g0) > 0 and np.all(np.isfinite(g0)):
            directions.append(g0 / np.linalg.norm(g0))
        while len(directions) < 2:
            r = _rng().standard_normal(probe.x.size)
            directions.append(r / np.linalg.norm(r))
        if later:  # one direction that is both: half the calls
            mixed = directions[0] + directions[1]
            directions = [mixed / np.linalg.norm(mixed)]
        for d in directions:
            for sign in (1.0, -1.0):
                a, k, memo = _copy(arg_tuples[i], kwarg_dicts[i], tensors)
                moved, offset = [], 0
                for leaf in leaf_list:
                    twin = memo.get(id(leaf))
                    if twin is None:  # a leaf the copy does not hold: this call cannot be probed
                        break
                    n = leaf.numel()
                    with torch.no_grad():
                        change = torch.from_numpy(sign * probe.step * d[offset:offset + n]).reshape(leaf.shape)
                        twin.add_(change.to(twin.dtype))
                    moved.append(twin)
                    offset += n
                else:
                    probe.calls.append((a, k))
                    probe.deltas.append(_flat(moved) - probe.x)
                    continue
                break
        if len(probe.calls) == 2 * len(directions):
            probes.append(probe)
    return probes


def _value(out) -> float | None:
    torch = torch_if_loaded()
    if isinstance(out, torch.Tensor) and out.numel() == 1 and out.dtype.is_floating_point:
        return float(out.detach().double().reshape(()))
    return None


def judge(probes: list[_Probe], results: list, name: str) -> None:
    """Each verified loss against its function's values at the perturbed inputs (``results``, in the
    order of the probes' calls); a disagreement raises :class:`EvidenceError`."""
    at = 0
    for probe in probes:
        answers = results[at:at + len(probe.calls)]
        at += len(probe.calls)
        norm_x = float(np.linalg.norm(probe.x))
        for path, l0, g in probe.losses:
            values = [_value(_at(r, path)) for r in answers]
            if any(v is None for v in values):
                raise EvidenceError(f"{name} returned no scalar loss for inputs within {probe.step:.2g} of the "
                                    "check's, where it returned one for the check's own: its gradient cannot be "
                                    "confirmed")
            noise = ROUNDING * (abs(l0) + float(np.linalg.norm(g)) * norm_x)
            for j in range(0, len(values), 2):
                plus, minus = values[j] - l0, values[j + 1] - l0  # measured changes
                p_plus, p_minus = float(g @ probe.deltas[j]), float(g @ probe.deltas[j + 1])  # predicted
                tol = noise + RTOL * max(abs(plus), abs(minus), abs(p_plus), abs(p_minus))
                e_plus, e_minus = plus - p_plus, minus - p_minus
                if not (math.isfinite(e_plus) and math.isfinite(e_minus)):
                    if not all(math.isfinite(v) for v in (l0, *values, float(np.sum(g)))):
                        continue  # a loss that is not finite here fails the checks of its value
                    raise EvidenceError(f"the gradient {name} reported is not finite")
                # the reported slope lies between the two one-sided ones iff e_plus and e_minus do not
                # disagree in sign (beyond the rounding)
                if (e_plus > tol and e_minus < -tol) or (e_plus < -tol and e_minus > tol):
                    raise EvidenceError(
                        f"the gradient that {name}'s loss reported does not match how the loss's value changes: "
                        f"moving its inputs by {probe.step:.2g} along a direction changed the loss by "
                        f"{plus:+.4g} and {minus:+.4g} (back), where the reported gradient predicts "
                        f"{p_plus:+.4g} and {p_minus:+.4g}")
