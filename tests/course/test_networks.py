"""course/networks.py: the actors and critics, their shapes and their action boxes."""

import gymnasium as gym
import numpy as np
import torch
from gymnasium.spaces import Box

from course.networks import Actor, CategoricalActorCritic, GaussianActorCritic, TwinCritic


def test_actor_stays_inside_per_dimension_bounds():
    space = Box(low=np.array([-2.0, 0.0, -0.5], dtype=np.float32), high=np.array([2.0, 1.0, 3.0], dtype=np.float32))
    torch.manual_seed(0)
    actor = Actor(4, space, hidden=(8,))
    with torch.no_grad():
        actor.net[-1].bias.copy_(torch.tensor([100.0, -100.0, 0.0]))  # saturate two dimensions
        a = actor(torch.randn(5, 4))
    assert torch.allclose(a[:, 0], torch.tensor(2.0)) and torch.allclose(a[:, 1], torch.tensor(0.0))
    assert ((a[:, 2] > -0.5) & (a[:, 2] < 3.0)).all()


def test_twin_critics_are_independent():
    torch.manual_seed(0)
    q1, q2 = TwinCritic(3, 2, hidden=(8,))(torch.randn(4, 3), torch.randn(4, 2))
    assert q1.shape == q2.shape == (4,) and not torch.allclose(q1, q2)


def test_categorical_actor_critic_shapes():
    torch.manual_seed(0)
    net = CategoricalActorCritic(4, 3, hidden=(8,))
    obs = torch.randn(5, 4)
    dist = net.dist(obs)
    assert dist.log_prob(torch.tensor([0, 1, 2, 0, 1])).shape == (5,) and net.value(obs).shape == (5,)
    assert torch.allclose(dist.probs, torch.full((5, 3), 1 / 3), atol=0.02)  # near uniform at the start
    assert net.mode(obs).shape == (5,) and net.mode(obs).dtype == torch.int64


def test_gaussian_actor_critic_is_scaled_per_dimension_to_the_box():
    space = gym.spaces.Box(np.array([-2.0, 0.0], np.float32), np.array([2.0, 1.0], np.float32))
    torch.manual_seed(0)
    net = GaussianActorCritic(3, space, hidden=(8,), log_std_init=np.log(0.5))
    obs = torch.randn(6, 3)
    dist = net.dist(obs)
    assert torch.allclose(dist.base_dist.scale, torch.tensor([1.0, 0.25]).expand(6, 2))  # 0.5 * half-width
    assert torch.allclose(net.mode(obs), torch.tensor([0.0, 0.5]), atol=0.05)  # near the box's centre
    a = torch.randn(6, 2)
    by_hand = torch.distributions.Normal(dist.base_dist.loc, dist.base_dist.scale).log_prob(a).sum(-1)
    assert dist.log_prob(a).shape == (6,) and torch.allclose(dist.log_prob(a), by_hand)
    assert dist.entropy().shape == (6,) and net.value(obs).shape == (6,)
