"""Checks for ``twin_critic_loss(critic, batch, y) -> loss``."""

import copy

import torch

from course.replay import Batch
from grader.checks import Hint, check
from grader.suites.common import as_loss, assert_close
from grader.suites.continuous import CHEETAH, Recorder, parameters, real_batch, same_values, twin_critic
from grader.testnets import Fixed, FixedTwin


def _case(seed: int, q2_offset: float = 0.0):
    """A real HalfCheetah batch, trainable twin critics and targets y (random, of the critics' scale).
    ``q2_offset`` is added to Q_2's output bias (large: Q_2 > Q_1 on every row)."""
    batch = real_batch(CHEETAH)
    critic = twin_critic(17, 6, seed)
    with torch.no_grad():
        critic.q2.net[-1].bias.add_(q2_offset)
    y = torch.randn(len(batch.reward), generator=torch.Generator().manual_seed(seed)) + q2_offset / 2
    return batch, critic, y


def _grads(module: torch.nn.Module) -> list[torch.Tensor]:
    return [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in module.parameters()]


def _loss_and_grads(fn, critic, batch, y):
    critic = copy.deepcopy(critic)
    loss = as_loss(fn(critic, batch, y.clone()))
    loss.backward()
    return loss.detach(), _grads(critic.q1), _grads(critic.q2)


@check(exercise="twin_critic_loss", points=2, visibility="public",
       message="L = mean_i (Q_1(s_i, a_i) - y_i)^2 + mean_i (Q_2(s_i, a_i) - y_i)^2: both critics regress on "
               "the same y. With Q_1 = (1, 2), Q_2 = (0, 4) and y = (1, 1): L = 0.5 + 5 = 5.5, and the "
               "gradients are dL/dQ_1 = (0, 1), dL/dQ_2 = (-1, 3).")
def test_hand_computed(submission):
    batch = Batch(torch.zeros(2, 3), torch.zeros(2, 1), torch.zeros(2), torch.zeros(2, 3), torch.zeros(2),
                  torch.zeros(2))
    critic = FixedTwin([1.0, 2.0], [0.0, 4.0])
    loss = as_loss(submission.twin_critic_loss(critic, batch, torch.tensor([1.0, 1.0])))
    assert_close(loss.detach(), torch.tensor(5.5))
    loss.backward()
    for q, expected in ((critic.q1, [0.0, 1.0]), (critic.q2, [-1.0, 3.0])):
        assert q.values.grad is not None, "a critic got no gradient"
        assert_close(q.values.grad, torch.tensor(expected))


@check(exercise="twin_critic_loss", points=2, visibility="hidden",
       message="On a real HalfCheetah batch with the course's TwinCritic, your loss or its gradients differ from "
               "MSE(Q_1(s, a), y) + MSE(Q_2(s, a), y) (the sum of two means over the batch, at the stored "
               "actions batch.action).")
def test_matches_reference_on_halfcheetah(submission, reference):
    batch, critic, y = _case(seed=0)
    mine, ref = (_loss_and_grads(fn, critic, batch, y) for fn in (submission.twin_critic_loss,
                                                                  reference.twin_critic_loss))
    assert_close(mine[0], ref[0], rtol=1e-5, atol=1e-6)
    for g, h in zip(mine[1] + mine[2], ref[1] + ref[2]):
        assert_close(g, h, rtol=1e-4, atol=1e-7)


@check(exercise="twin_critic_loss", points=2, visibility="hidden",
       message="Each critic regresses on y on its own: L = MSE(Q_1, y) + MSE(Q_2, y), so that both critics get "
               "the full gradient. A loss on Q_1 alone leaves Q_2 untrained, and a loss on min(Q_1, Q_2) "
               "trains only whichever is lower (the min belongs in the target y, not in the loss).")
def test_both_critics_regress_on_y(submission, reference):
    batch, critic, y = _case(seed=1, q2_offset=5.0)  # Q_2 above Q_1 on every row: min(Q_1, Q_2) = Q_1
    q1, q2 = critic(batch.obs, batch.action)
    assert (q2 > q1).all()
    mine, ref = (_loss_and_grads(fn, critic, batch, y) for fn in (submission.twin_critic_loss,
                                                                  reference.twin_critic_loss))
    for name, g, h in (("critic.q1", mine[1], ref[1]), ("critic.q2", mine[2], ref[2])):
        if all(t.abs().sum() == 0 for t in g):
            raise Hint(f"{name} received no gradient from your loss")
        for a, b in zip(g, h):
            assert_close(a, b, rtol=1e-4, atol=1e-7)


@check(exercise="twin_critic_loss", points=1, visibility="hidden",
       message="Evaluate both critics at the batch's own transitions, (batch.obs, batch.action), and leave "
               "everything else alone: no backward() or optimiser step inside the function, no change to y "
               "or to the critics' parameters. (This check counts once the loss is right.)")
def test_stored_transitions_and_no_side_effects(submission, reference):
    batch, critic, y = _case(seed=2)
    expected = reference.twin_critic_loss(copy.deepcopy(critic), batch, y.clone()).item()
    calls = Recorder(critic.q1, critic.q2)
    saved, y_saved = parameters(critic), y.clone()
    loss = as_loss(submission.twin_critic_loss(critic, batch, y))
    for q in (critic.q1, critic.q2):
        obs, action = calls.inputs(q, 0), calls.inputs(q, 1)
        if obs is None:
            raise Hint("a critic was never called: both Q_1 and Q_2 regress on y")
        assert torch.equal(obs, batch.obs) and torch.equal(action, batch.action), "not at (s, a) of the batch"
    assert same_values(critic, saved) and torch.equal(y, y_saved), "parameters or y changed"
    assert all(p.grad is None for p in critic.parameters()), "gradients were computed inside the function"
    # leaving everything alone counts only if the loss is right
    if not loss.requires_grad or abs(loss.item() - expected) > 1e-6 + 1e-5 * abs(expected):
        raise Hint("your loss is not MSE(Q_1(s, a), y) + MSE(Q_2(s, a), y), with a gradient into the critics, here "
                   "(see the other checks): this check counts only once the loss is right")
