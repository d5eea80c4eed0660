"""Checks for ``double_dqn_target(online_net, target_net, batch, gamma) -> y``."""

import torch

from grader.checks import Hint, check
from grader.suites.common import check_float32
from grader.suites.nb03_dqn.cases import (TableQ, as_targets, cartpole_batch, check_bootstrap_mask, hand_batch,
                                             network_pair, show, with_random_rewards)
from grader.suites.nb03_dqn.cases import NET_PAIRS, as_finite, check_follows_target_net, q_network

# At s' = 1 the online network prefers action 1 (values [1, 3]), the target network action 0 ([4, 2])
ONLINE = [[0.0, 0.0], [1.0, 3.0], [0.5, -0.5]]
TARGET = [[0.0, 0.0], [4.0, 2.0], [1.0, 2.0]]
# (s, a, r, s', terminated, truncated): ordinary, terminated, truncated by the time limit
ROWS = [(0, 1, 2.0, 1, 0.0, 0.0), (0, 0, 1.0, 2, 1.0, 0.0), (2, 1, -1.0, 1, 0.0, 1.0)]


def _target(submission, online, target_net, batch, gamma):
    return as_targets(submission.double_dqn_target(online, target_net, batch, gamma), len(batch.reward))


def _diagnose(y, rows, batch, online, target_net, gamma, reference):
    """Name the mix-up if ``y[rows]`` is one of the classic wrong targets."""
    wrong = {
        "this is the plain DQN target max_a' Q_target(s', a'): Double DQN selects a* with the ONLINE "
        "network and only evaluates it with the target network": reference.dqn_target(target_net, batch, gamma),
        "both the choice of a* and its value come from the online network: evaluate Q_target(s', a*) "
        "with the TARGET network": reference.dqn_target(online, batch, gamma),
        "the roles are swapped: a* must be the argmax of the ONLINE network, and its value read from "
        "the TARGET network": reference.double_dqn_target(target_net, online, batch, gamma),
    }
    for hint, other in wrong.items():
        if torch.allclose(y[rows], other[rows], atol=1e-5):
            raise Hint(hint)


@check(exercise="double_dqn_target", points=2, visibility="public",
       message="At s' = 1 the online network's values are [1, 3] and the target network's [4, 2], gamma "
               "= 0.9. The online network selects a* = 1, the target network evaluates it: Q_target(s', 1) "
               "= 2. So an ordinary transition with r = 2 has y = 2 + 0.9 * 2 = 3.8, a terminated one with "
               "r = 1 has y = 1, and one truncated by the time limit, r = -1, still bootstraps: y = 0.8.")
def test_hand_computed(submission):
    y = _target(submission, TableQ(ONLINE), TableQ(TARGET), hand_batch(ROWS), 0.9)
    assert torch.allclose(y, torch.tensor([3.8, 1.0, 0.8]), atol=1e-5), f"your y = {show(y)}"


@check(exercise="double_dqn_target", points=1, visibility="public",
       message="The target must be a constant for the loss: no gradient may flow into the target network "
               "(nor the online one) through y. Compute y under `with torch.no_grad():`. (This check counts "
               "once y is a finite target that follows the target network.)")
def test_no_gradient_through_target(submission):
    batch = cartpole_batch(0)
    online, target_net = network_pair(0, batch)
    y = submission.double_dqn_target(online, target_net, batch, 0.99)
    if isinstance(y, torch.Tensor) and y.requires_grad:
        raise Hint("y.requires_grad is True: it is still attached to a network's graph")
    y = as_finite(as_targets(y, len(batch.reward)), "y")
    q = online(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
    ((q - y) ** 2).mean().backward()
    assert all(p.grad is None for p in target_net.parameters())
    # a y without gradient counts only if it is a target: it must follow the target network
    check_follows_target_net(y, _target(submission, online, q_network(NET_PAIRS[1][1]), batch, 0.99), batch)


@check(exercise="double_dqn_target", points=3, visibility="hidden",
       message="Double DQN selects the next action with the online network, a* = argmax_a' "
               "Q_online(s', a'), and evaluates it with the target network, Q_target(s', a*). On CartPole "
               "batches where the two networks prefer different actions, your target mixes them up.")
def test_select_online_evaluate_target(submission, reference):
    for i in range(3):
        batch = cartpole_batch(i)
        online, target_net = network_pair(i, batch)
        y = _target(submission, online, target_net, batch, 0.99)
        expected = reference.double_dqn_target(online, target_net, batch, 0.99)
        keep = (batch.truncated == 0) | (batch.terminated > 0)  # truncations are another check's business
        if not torch.allclose(y[keep], expected[keep], atol=1e-5):
            _diagnose(y, keep, batch, online, target_net, 0.99, reference)
            raise AssertionError("differs")


@check(exercise="double_dqn_target", points=2, visibility="hidden",
       message="Only `terminated` stops the bootstrap. On real CartPole transitions, a terminated one "
               "must have y = r, and one truncated by the time limit must still have y = r + gamma * "
               "Q_target(s', a*). Masking with `terminated or truncated` (a `done` flag), or with "
               "(1 - truncated), is the bug.")
def test_terminated_vs_truncated(submission, reference):
    for i in range(3):
        batch = cartpole_batch(i)
        online, target_net = network_pair(i, batch)
        y = _target(submission, online, target_net, batch, 0.99)
        expected = reference.double_dqn_target(online, target_net, batch, 0.99)
        check_bootstrap_mask(y, expected, batch)


@check(exercise="double_dqn_target", points=1, visibility="hidden",
       message="Your targets differ from y = r + gamma * (1 - terminated) * Q_target(s', argmax_a' "
               "Q_online(s', a')) on CartPole batches with other rewards and discounts (check the argmax "
               "over the next actions, dim=1, the gather, and gamma).")
def test_matches_reference_on_cartpole(submission, reference):
    for i in range(3):
        batch = cartpole_batch(i)
        online, target_net = network_pair(i, batch)
        for b in (batch, with_random_rewards(batch, seed=i)):
            for gamma in (0.99, 0.9, 0.5):
                expected = reference.double_dqn_target(online, target_net, b, gamma)
                torch.testing.assert_close(_target(submission, online, target_net, b, gamma), expected,
                                           rtol=1e-5, atol=1e-5)


@check(exercise="double_dqn_target", points=1, visibility="public",
       message="y is a float32 tensor, as the docstring says (the batch's rewards are float32): a float64 target "
               "(a NumPy array, a float64 constant) is not, and the loss against a float32 critic would mix dtypes.")
def test_float32(submission):
    batch = hand_batch(ROWS)
    y = submission.double_dqn_target(TableQ(ONLINE), TableQ(TARGET), batch, 0.9)
    as_targets(y, len(batch.reward))
    check_float32(y, "y")
