"""Checks for ``dqn_target(target_net, batch, gamma) -> y``."""

import time
from dataclasses import replace

import torch

from course.dqn import DQN_LOOP, train_dqn
from grader.checks import Hint, check
from grader.suites.common import check_float32
from grader.suites.nb03_dqn.cases import (TableQ, as_targets, cartpole_batch, check_bootstrap_mask, hand_batch,
                                             network_pair, show, with_random_rewards)
from grader.suites.nb03_dqn.cases import NET_PAIRS, as_finite, check_follows_target_net, q_network

# Q_target(s, .) of the hand-made batch: state 1 is worth [1, 3], state 2 [2, -1]
TABLE = [[0.0, 0.0], [1.0, 3.0], [2.0, -1.0]]
# (s, a, r, s', terminated, truncated): ordinary, terminated, truncated by the time limit
ROWS = [(0, 1, 2.0, 1, 0.0, 0.0), (0, 0, 1.0, 2, 1.0, 0.0), (2, 1, -1.0, 1, 0.0, 1.0)]

LEARNING_SEEDS = (1, 2, 3)  # the reference target solves CartPole on these (at steps 2000, 5000, 5500)
LEARNING_STEPS = 10_000  # environment steps per seed at most


def _target(submission, target_net, batch, gamma):
    return as_targets(submission.dqn_target(target_net, batch, gamma), len(batch.reward))


@check(exercise="dqn_target", points=2, visibility="public",
       message="With Q_target(s'=1, .) = [1, 3] and gamma = 0.9: an ordinary transition with r = 2 has "
               "y = 2 + 0.9 * max(1, 3) = 4.7; a terminated one with r = 1 has y = 1 (no future); one "
               "truncated by the time limit, r = -1, still bootstraps: y = -1 + 0.9 * 3 = 1.7.")
def test_hand_computed(submission):
    y = _target(submission, TableQ(TABLE), hand_batch(ROWS), 0.9)
    assert torch.allclose(y, torch.tensor([4.7, 1.0, 1.7]), atol=1e-5), f"your y = {show(y)}"


@check(exercise="dqn_target", points=1, visibility="public",
       message="The target must be a constant for the loss: no gradient may flow into the target network. "
               "Compute y under `with torch.no_grad():` (or detach it). (This check counts once y is a "
               "finite target that follows the target network.)")
def test_no_gradient_into_target_net(submission):
    batch = cartpole_batch(0)
    q_net, target_net = network_pair(0, batch)
    y = submission.dqn_target(target_net, batch, 0.99)
    if isinstance(y, torch.Tensor) and y.requires_grad:
        raise Hint("y.requires_grad is True: it is still attached to the target network's graph")
    y = as_finite(as_targets(y, len(batch.reward)), "y")
    q = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
    ((q - y) ** 2).mean().backward()
    assert all(p.grad is None for p in target_net.parameters())
    # a y without gradient counts only if it is a target: it must follow the target network
    check_follows_target_net(y, _target(submission, q_network(NET_PAIRS[1][1]), batch, 0.99), batch)


@check(exercise="dqn_target", points=2, visibility="hidden",
       message="Only `terminated` stops the bootstrap. On real CartPole transitions, a terminated one "
               "(the pole fell) must have y = r, and one truncated by the time limit must still have "
               "y = r + gamma * max_a' Q_target(s', a'). Masking with `terminated or truncated` (a "
               "`done` flag), or with (1 - truncated), is the bug.")
def test_terminated_vs_truncated(submission, reference):
    for i in range(3):
        batch = cartpole_batch(i)
        _, target_net = network_pair(i, batch)
        y = _target(submission, target_net, batch, 0.99)
        expected = reference.dqn_target(target_net, batch, 0.99)
        check_bootstrap_mask(y, expected, batch)


@check(exercise="dqn_target", points=2, visibility="hidden",
       message="Your targets differ from y = r + gamma * (1 - terminated) * max_a' Q_target(s', a') on "
               "batches of CartPole transitions (check the max over the next actions, dim=1 of the "
               "(B, A) output, the discount gamma, and the reward).")
def test_matches_reference_on_cartpole(submission, reference):
    for i in range(3):
        batch = cartpole_batch(i)
        _, target_net = network_pair(i, batch)
        for b in (batch, with_random_rewards(batch, seed=i)):
            for gamma in (0.99, 0.9, 0.5):
                y = _target(submission, target_net, b, gamma)
                torch.testing.assert_close(y, reference.dqn_target(target_net, b, gamma), rtol=1e-5, atol=1e-5)


@check(exercise="dqn_target", points=1, visibility="hidden",
       message="y depends on a transition only through r, terminated and the target network's values at "
               "the NEXT state s': it must not change with the state s or the action taken, and it must "
               "leave the batch untouched.")
def test_uses_only_target_net_and_next_states(submission):
    batch = cartpole_batch(1)
    _, target_net = network_pair(1, batch)
    before = [t.clone() for t in batch]
    y = _target(submission, target_net, batch, 0.99)
    assert all(torch.equal(a, b) for a, b in zip(before, batch)), "batch modified"
    other = batch._replace(obs=torch.randn_like(batch.obs), action=1 - batch.action)
    torch.testing.assert_close(_target(submission, target_net, other, 0.99), y)
    # ... and not through nothing at all (zeros, r alone): y must follow the target network
    check_follows_target_net(as_finite(y, "y"), _target(submission, q_network(NET_PAIRS[0][1]), batch, 0.99), batch)


@check(exercise="dqn_target", points=3, visibility="hidden", timeout=60, after_others=True,
       message="Inside the course's DQN loop (CartPole-v1, DQNConfig and DQN_LOOP defaults, the reference loss and "
               "epsilon schedule), your target should let the greedy policy reach a mean evaluation "
               "return of 475 within 10000 environment steps on at least 2 of 3 seeds.")
def test_learns_cartpole(submission, reference):
    torch.set_num_threads(1)  # small networks: threads only add overhead
    loop = replace(DQN_LOOP, total_steps=LEARNING_STEPS, stop_at=475.0)
    best = []  # best mean evaluation return of each seed run so far
    needed = len(LEARNING_SEEDS) // 2 + 1
    start = time.perf_counter()
    for seed in LEARNING_SEEDS:
        result = train_dqn("CartPole-v1", target=submission.dqn_target, loss=reference.dqn_loss,
                           epsilon=reference.linear_epsilon, loop=loop, seed=seed, show_progress=False)
        best.append(float(result.eval_returns.max()))
        wins = sum(b >= 475.0 for b in best)
        if wins >= needed or len(best) - wins > len(LEARNING_SEEDS) - needed:
            break  # the majority is reached, or can no longer be
    if wins < needed:
        raise Hint(f"solved on {wins} of {len(best)} seeds run; best mean evaluation returns "
                   f"{', '.join(f'{b:.0f}' for b in best)} ({time.perf_counter() - start:.0f} s)")


@check(exercise="dqn_target", points=1, visibility="public",
       message="y is a float32 tensor, as the docstring says (the batch's rewards are float32): a float64 target "
               "(a NumPy array, a float64 constant) is not, and the loss against a float32 critic would mix dtypes.")
def test_float32(submission):
    batch = hand_batch(ROWS)
    y = submission.dqn_target(TableQ(TABLE), batch, 0.9)
    as_targets(y, len(batch.reward))
    check_float32(y, "y")
