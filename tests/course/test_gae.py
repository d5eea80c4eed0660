"""course/gae.py: the course's GAE gives notebook 09's numbers (its specification, the reference solution)."""

import torch

from course.gae import gae
from solutions.nb09_a2c_gae import gae_advantages


def test_matches_notebook_09_on_random_rollouts_with_both_episode_ends():
    g = torch.Generator().manual_seed(0)
    T, N = 30, 6
    rewards, values, next_values = (torch.randn(T, N, generator=g) for _ in range(3))
    terminated = (torch.rand(T, N, generator=g) < 0.1).float()
    truncated = (torch.rand(T, N, generator=g) < 0.1).float() * (1 - terminated)
    for lam in (0.0, 0.8, 1.0):
        mine, ref = gae(rewards, values, next_values, terminated, truncated, 0.98, lam), \
            gae_advantages(rewards, values, next_values, terminated, truncated, 0.98, lam)
        assert torch.allclose(mine[0], ref[0], atol=1e-6) and torch.allclose(mine[1], ref[1], atol=1e-6)


def test_no_gradient_and_hand_numbers():
    # one column: rewards 1, 1; V = 0.5, 0.5; the episode terminates at t = 1 (V(s_2) must not count)
    values = torch.tensor([[0.5], [0.5]], requires_grad=True)
    adv, ret = gae(torch.ones(2, 1), values, torch.tensor([[0.5], [9.0]]), torch.tensor([[0.0], [1.0]]),
                   torch.zeros(2, 1), 0.5, 1.0)
    # delta_1 = 1 - 0.5 = 0.5; delta_0 = 1 + 0.25 - 0.5 = 0.75; A_0 = 0.75 + 0.5 * 0.5 = 1.0
    assert torch.allclose(adv, torch.tensor([[1.0], [0.5]])) and torch.allclose(ret, torch.tensor([[1.5], [1.0]]))
    assert not adv.requires_grad and not ret.requires_grad
