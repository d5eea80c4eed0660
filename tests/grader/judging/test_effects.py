"""The side-effect format, both sides at once (grader/judging/effects.py): what a call did to its
arguments, taken in the student process (snapshot, changes) and put into the judge's own objects
(apply), and the arguments it reports as changed (mutated_arguments). In one process here: the
student's side works on the decoded copies, as it does behind the wire."""

import numpy as np
import torch

from grader.judging import effects, student, wire


def _call(fn, *args):
    """Call ``fn`` on copies of ``args`` as the student process would; the judge's ``args`` then
    changed as the call changed the copies, and the positions the call reports as changed."""
    enc = wire.Encoder()
    owner, items = {}, []
    for where, a in enumerate(args):
        start = len(enc.refs)
        items.append(enc.value(a))
        owner.update({r: where for r in range(start, len(enc.refs))})
    header = {"calls": [{"args": {"t": "list", "items": items}, "kwargs": {"t": "dict", "items": {}}}]}
    rng_states = {r: o.bit_generator.state for r, o in enumerate(enc.refs) if isinstance(o, np.random.Generator)}
    answer, payload = student.serve_call(fn, header, b"".join(enc.payload), "<yours>")
    assert answer["ok"], answer
    dec = wire.AnswerDecoder(b"".join(payload), enc.refs)
    for key, st in answer["state"].items():
        effects.apply(enc.refs[int(key)], st, dec, enc)
    return effects.mutated_arguments(answer, owner, rng_states)


def test_in_place_changes_reach_the_judges_objects_and_are_reported():
    q, t, untouched = np.zeros(3), torch.zeros(2), np.ones(2)
    rng = np.random.default_rng(0)

    def f(q, t, untouched, rng):
        q[1] = 5.0
        t.add_(1.0)
        rng.random()

    changed = _call(f, q, t, untouched, rng)
    assert q.tolist() == [0.0, 5.0, 0.0] and t.tolist() == [1.0, 1.0] and untouched.tolist() == [1.0, 1.0]
    assert rng.random() == np.random.default_rng(0).random(2)[1]  # the judge's generator moved on too
    assert changed == {0, 1, 3}


def test_a_call_that_changes_nothing_reports_nothing():
    assert _call(lambda a, t, rng: float(a.sum() + t.sum()), np.ones(2), torch.ones(2), np.random.default_rng(1)) == set()


def test_a_grad_written_and_a_parameter_replaced_come_back():
    t = torch.zeros(2, requires_grad=True)
    net = torch.nn.Linear(2, 1)

    def f(t, net):
        t.grad = torch.full((2,), 3.0)
        net.weight = torch.nn.Parameter(torch.zeros(1, 2))

    changed = _call(f, t, net)
    assert t.grad.tolist() == [3.0, 3.0] and net.weight.detach().abs().sum() == 0
    assert changed == {0, 1}


def test_every_in_place_key_is_one_the_student_side_writes():
    """IN_PLACE names keys of the format; each is produced by changes() for some argument."""
    import inspect

    source = inspect.getsource(effects.changes)
    assert all(f'st["{k}"]' in source for k in effects.IN_PLACE)
