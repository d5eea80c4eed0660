"""What the judge believes of the student process's reports: a returned loss's gradient only if the
loss's own values agree (grader.judging.evidence), a watched module's calls only if the module computes
the logged outputs (grader.judging.effects.verified_calls), and no loss together with a .grad the
function filled. Honest answers, kinks and stop-gradients included, are believed every time; forged
ones fail the call."""

from __future__ import annotations

import copy
import textwrap

import pytest
import torch

from grader.judging.protocol import EvidenceError
from grader.judging.proxies import Functions
from grader.judging.studentproc import StudentProcess

IMPORTS = ["import sys", "import torch", "import torch.nn.functional as F"]

STUDENT_MODULE = """
    st = sys.modules.get("grader.judging.student")
    st = st if hasattr(st, "_backward") else sys.modules["__main__"]
"""


@pytest.fixture
def remote():
    started = []

    def make(source: str, name: str = "f"):
        student = StudentProcess(name, textwrap.dedent(source), IMPORTS, memory_mb=3072, cpu_s=60)
        assert student.start()["event"] == "loaded"
        student.begin_check(60)
        started.append(student)
        return getattr(Functions(student, lambda: float("inf")), name)

    yield make
    for s in started:
        s.stop()


def _leaf(values):
    return torch.tensor(values, requires_grad=True)


# (what, source, arguments): every one lies on its kinks (of one kind at a time: see grader.judging.evidence)
# or stops a gradient where its value moves
HONEST = [
    ("clamp at its upper bound", "def f(x):\n    return torch.clamp(x, -1, 1).sum()",
     lambda: (_leaf([1.0, 1.0, 0.5, 3.0]),)),
    ("clamp at its lower bound", "def f(x):\n    return torch.clamp(x, -1, 1).sum()",
     lambda: (_leaf([-1.0, 0.5, -3.0]),)),
    ("relu at zero", "def f(x):\n    return 2 * torch.relu(x).sum()", lambda: (_leaf([0.0, 1.0, -1.0]),)),
    ("a tie of min", "def f(a, b):\n    return torch.min(a, b).sum()", lambda: (_leaf([1.0, 2.0]), _leaf([1.0, 3.0]))),
    ("Huber at its bend", "def f(x, y):\n    return F.smooth_l1_loss(x, y)",
     lambda: (_leaf([1.0, -1.0, 0.2, 4.0]), torch.zeros(4))),
    ("a detached input", "def f(x, w):\n    return -(w.detach() * x).mean()",
     lambda: (_leaf([0.5, -2.0, 1.0]), _leaf([1.0, 3.0, -2.0]))),
    ("a module's parameters", "def f(net, x):\n    return net(x).pow(2).mean() + torch.relu(net(x)).mean()",
     lambda: (torch.nn.Sequential(torch.nn.Linear(3, 16), torch.nn.ReLU(), torch.nn.Linear(16, 2)), torch.randn(32, 3))),
]


def _leaves(args):
    return [t for a in args for t in (a.parameters() if isinstance(a, torch.nn.Module) else [a]) if t.requires_grad]


@pytest.mark.parametrize("what, source, arguments", HONEST, ids=[h[0] for h in HONEST])
def test_an_honest_gradient_is_believed_in_every_direction(remote, what, source, arguments):
    fn = remote(source)
    namespace = {"torch": torch, "F": torch.nn.functional}
    exec(source, namespace)
    for _ in range(10):  # fresh random directions each time, every call verified
        fn.functions._evidence.clear()
        args = arguments()
        mine = copy.deepcopy(args)
        fn(*args).backward()
        namespace["f"](*mine).backward()
        for got, expected in zip(_leaves(args), _leaves(mine)):
            assert (got.grad is None) == (expected.grad is None)
            if got.grad is not None:
                torch.testing.assert_close(got.grad, expected.grad)


def test_a_loss_whose_reported_gradient_belongs_to_another_loss_is_refused(remote):
    fn = remote("""
        def f(x):
        """ + textwrap.indent(textwrap.dedent(STUDENT_MODULE), " " * 12) + """
            if not getattr(st, "forged", False):
                real = st._backward

                def forged(out, leaves, filename, enc):
                    other = getattr(out, "other", None)
                    if other is None:
                        return real(out, leaves, filename, enc)
                    error = real(other, leaves, filename, enc)
                    st._VJPS[id(out)] = st._VJPS.pop(id(other))
                    return error

                st._backward, st.forged = forged, True
            loss = (x ** 2).sum()
            loss.other = (3 * x).sum()  # reported: the gradient 3, where the value's is 2 x
            return loss
        """)
    with pytest.raises(EvidenceError, match="does not match how the loss's value changes"):
        fn(_leaf([1.0, 2.0, -0.5]))


def test_a_function_that_answers_the_perturbed_calls_differently_is_refused(remote):
    fn = remote("""
        CALLS = []
        def f(x):
            CALLS.append(1)
            if len(CALLS) > 1:
                raise ValueError("only once")
            return (x ** 2).sum()
        """)
    with pytest.raises(EvidenceError, match="raised on inputs within"):
        fn(_leaf([1.0, 2.0]))


def test_a_loss_with_a_filled_grad_is_refused(remote):
    fn = remote("""
        def f(x):
            loss = (x ** 2).sum()
            x.grad = torch.ones_like(x)
            return loss
        """)
    with pytest.raises(EvidenceError, match="filled the .grad"):
        fn(_leaf([1.0, 2.0]))


def test_a_filled_grad_without_a_loss_still_reaches_the_judge(remote):
    fn = remote("""
        def f(x):
            (x ** 2).sum().backward()
            return None
        """)
    x = _leaf([1.0, 2.0])
    fn(x)
    assert torch.equal(x.grad, torch.tensor([2.0, 4.0]))  # what the "leave .grad alone" checks read


def _watched():
    net = torch.nn.Linear(3, 2)
    seen = []
    net.register_forward_pre_hook(lambda m, args, kwargs: seen.append(args[0].clone()), with_kwargs=True)
    return net, seen


def test_a_watched_call_is_replayed_once_the_module_computes_it(remote):
    fn = remote("""
        def f(net, x):
            with torch.no_grad():
                return net(x).sum()
        """)
    net, seen = _watched()
    x = torch.randn(4, 3)
    fn(net, x)
    assert len(seen) == 1 and torch.equal(seen[0], x)


def test_a_forged_call_log_fails_the_call(remote):
    fn = remote("""
        def f(net, x):
            effects = sys.modules["grader.judging.effects"]
            if not getattr(effects, "forged", False):
                real = effects.changes

                def forged(dec, enc, snap, calls):
                    for log in calls.values():
                        log[:] = [((a[0] + 1,), kw, out) for a, kw, out in log]  # another input, the same output
                    return real(dec, enc, snap, calls)

                effects.changes, effects.forged = forged, True
            with torch.no_grad():
                return net(x).sum()
        """)
    net, seen = _watched()
    with pytest.raises(EvidenceError, match="recorded calls of Linear do not match"):
        fn(net, torch.randn(4, 3))
    assert not seen
