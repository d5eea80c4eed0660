"""course/a2c.py and notebook 09's functions: GAE and the A2C loss by hand, and (with the reference
solutions) that A2C learns CartPole."""

from dataclasses import replace

import torch

from course.a2c import A2C_LOOP, train_a2c
from solutions.nb09_a2c_gae import a2c_loss, gae_advantages, n_step_advantages


def test_gae_on_the_tiny_rollout_by_hand(counter_rollout):
    r, _ = counter_rollout()
    adv, ret = gae_advantages(r.rewards, r.values, r.next_values, r.terminated, r.truncated, gamma=0.5, lam=0.5)
    # column 0: deltas -3.5, -3, -9 (terminated: no bootstrap), -3.5, -3; A_t = delta_t + 0.25 A_{t+1} within
    # an episode. Column 1: deltas -53.5, -53 (truncated: bootstraps from V = 112), -53.5, -53, -53.5.
    expected = torch.tensor([[-4.8125, -5.25, -9.0, -4.25, -3.0], [-66.75, -53.0, -66.75, -53.0, -53.5]]).T
    assert torch.allclose(adv, expected)
    assert torch.allclose(ret, adv + r.values)
    # CleanRL's done = terminated or truncated would bootstrap column 1's step 1 from 0: delta 2 - 111
    done = torch.maximum(r.terminated, r.truncated)
    wrong, _ = gae_advantages(r.rewards, r.values, r.next_values, done, done, 0.5, 0.5)
    assert wrong[1, 1] == -109.0


def test_gae_limits_are_td_and_the_n_step_sum(counter_rollout):
    r, _ = counter_rollout()
    args = (r.rewards, r.values, r.next_values, r.terminated, r.truncated, 0.5)
    td, _ = gae_advantages(*args, lam=0.0)
    assert torch.allclose(td, n_step_advantages(*args, n=1))
    mc, _ = gae_advantages(*args, lam=1.0)
    assert torch.allclose(mc, n_step_advantages(*args, n=5))
    # GAE(lambda) = (1 - lambda) sum_k lambda^(k-1) A^(k), the tail's weight on the longest window
    lam, T = 0.7, 5
    mix = sum((1 - lam) * lam ** (k - 1) * n_step_advantages(*args, n=k) for k in range(1, T))
    mix = mix + lam ** (T - 1) * n_step_advantages(*args, n=T)
    assert torch.allclose(gae_advantages(*args, lam=lam)[0], mix, atol=1e-5)


def test_a2c_loss_gradients_by_hand():
    log_probs = torch.tensor([-1.0, -2.0], requires_grad=True)
    values = torch.tensor([1.0, 3.0], requires_grad=True)
    entropy = torch.tensor([0.5, 0.7], requires_grad=True)
    loss = a2c_loss(log_probs, values, entropy, torch.tensor([2.0, -1.0]), torch.tensor([2.0, 2.0]), 0.5, 0.01)
    # -(2 * -1 + -1 * -2) / 2 = 0; 0.5 * (1 + 1) / 2 = 0.5; -0.01 * 0.6
    assert torch.isclose(loss, torch.tensor(0.5 - 0.006))
    loss.backward()
    assert torch.allclose(log_probs.grad, torch.tensor([-1.0, 0.5]))
    assert torch.allclose(values.grad, torch.tensor([-0.5, 0.5]))
    assert torch.allclose(entropy.grad, torch.tensor([-0.005, -0.005]))


def test_a2c_learns_cartpole_within_a_step_budget():
    loop = replace(A2C_LOOP, total_steps=40_000, stop_at=475.0)
    r = train_a2c("CartPole-v1", advantages=gae_advantages, loss=a2c_loss, loop=loop, seed=2,
                  show_progress=False)
    assert r.solved_step is not None, r.eval_returns
