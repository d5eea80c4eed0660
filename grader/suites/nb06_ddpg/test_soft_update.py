"""Checks for ``soft_update(target, online, tau) -> None`` (Polyak averaging, in place)."""

import copy

import torch

from grader.checks import Hint, check
from grader.suites.common import assert_close
from grader.suites.continuous import BOX, actor, critic, parameters, same_values


def _linear(weight, bias) -> torch.nn.Linear:
    layer = torch.nn.Linear(2, 1)
    with torch.no_grad():
        layer.weight.copy_(torch.tensor([weight]))
        layer.bias.copy_(torch.tensor(bias))
    return layer


def _pairs():
    """(target, online) pairs of course networks, initialised differently, as in an agent after some
    training: the target frozen (requires_grad False), the online network trainable."""
    yield actor(17, BOX, seed=0).requires_grad_(False), actor(17, BOX, seed=1)
    yield critic(17, 6, seed=2).requires_grad_(False), critic(17, 6, seed=3)


def _check_moved(target, saved_target, saved_online, tau) -> None:
    """The target must now hold tau * online + (1 - tau) * target, parameter by parameter (``saved_*``: the
    parameters before the call): how the update was done is judged only for an update that happened."""
    for p, t, o in zip(target.parameters(), saved_target, saved_online):
        if not torch.allclose(p.detach(), tau * o + (1 - tau) * t, rtol=1e-6, atol=1e-7):
            raise Hint("the target's parameters did not become tau * online + (1 - tau) * target (see the other "
                       "checks): this check counts only once the update itself is right")


@check(exercise="soft_update", points=2, visibility="public",
       message="theta_target <- tau * theta_online + (1 - tau) * theta_target, tau being the weight on the "
               "ONLINE network. With target weights [1, 2], bias 0, online weights [3, -2], bias 1 and "
               "tau = 0.25 the target becomes weights [1.5, 1.0], bias 0.25.")
def test_hand_computed(submission):
    target, online = _linear([1.0, 2.0], [0.0]), _linear([3.0, -2.0], [1.0])
    submission.soft_update(target, online, 0.25)
    assert_close(target.weight.detach(), torch.tensor([[1.5, 1.0]]))
    assert_close(target.bias.detach(), torch.tensor([0.25]))


@check(exercise="soft_update", points=2, visibility="hidden",
       message="On the course's Actor and Critic, every parameter of the target must move a fraction tau "
               "towards the online network (tau = 1 copies it, tau = 0 leaves the target as it was). "
               "Update the target's own tensors in place (p_target.mul_(1 - tau).add_(p, alpha=tau), "
               "p_target.copy_(...)): assigning to a loop variable or returning a new network changes "
               "nothing in the agent.")
def test_polyak_average_on_course_networks(submission, reference):
    for target, online in _pairs():
        for tau in (0.005, 0.3, 1.0, 0.0):
            mine, ref = copy.deepcopy(target), copy.deepcopy(target)
            submission.soft_update(mine, online, tau)
            reference.soft_update(ref, online, tau)
            for p, q in zip(mine.parameters(), ref.parameters()):
                assert_close(p.detach(), q.detach(), rtol=1e-6, atol=1e-7)


@check(exercise="soft_update", points=1, visibility="hidden",
       message="The online network must be left untouched: only the target moves (towards the online one). "
               "(This check counts once the target moves by tau towards the online network.)")
def test_online_network_untouched(submission):
    for target, online in _pairs():
        saved, saved_target = parameters(online), parameters(target)
        submission.soft_update(target, online, 0.3)
        assert same_values(online, saved)
        assert all(p.grad is None for p in online.parameters())
        _check_moved(target, saved_target, saved, 0.3)


@check(exercise="soft_update", points=1, visibility="hidden",
       message="Update the target network in place: after the call it must hold the same parameter "
               "tensors as before, with new values (the agent, and any optimiser, keep references to "
               "them). Do not replace its parameters or return a new network.")
def test_in_place(submission):
    for target, online in _pairs():
        before = list(target.parameters())
        saved, saved_online = parameters(target), parameters(online)
        out = submission.soft_update(target, online, 0.3)
        if isinstance(out, torch.nn.Module) and out is not target:
            raise Hint("returned a new network; the agent ignores the return value and keeps using `target`")
        after = list(target.parameters())
        assert len(after) == len(before) and all(p is q for p, q in zip(after, before))
        assert not same_values(target, saved), "the target's parameters did not change"
        _check_moved(target, saved, saved_online, 0.3)


@check(exercise="soft_update", points=1, visibility="hidden",
       message="Do the update under torch.no_grad(): otherwise autograd records it, and the target network "
               "becomes part of the online network's computation graph (a frozen target starts to require "
               "grad; a trainable one raises 'a leaf Variable that requires grad is being used in an in-place "
               "operation'). (This check counts once the target moves by tau towards the online network.)")
def test_no_gradient_recorded(submission):
    for target, online in _pairs():
        saved_target, saved_online = parameters(target), parameters(online)
        submission.soft_update(target, online, 0.3)  # the agent's case: frozen target, trainable online
        assert all(p.grad_fn is None and not p.requires_grad for p in target.parameters())
        _check_moved(target, saved_target, saved_online, 0.3)
    for target, online in _pairs():
        target.requires_grad_(True)  # and with both trainable
        saved_target, saved_online = parameters(target), parameters(online)
        submission.soft_update(target, online, 0.3)
        assert all(p.grad_fn is None for p in target.parameters())
        _check_moved(target, saved_target, saved_online, 0.3)
