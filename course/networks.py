"""Small PyTorch networks for value-based and actor-critic agents.

Sizes are chosen for a laptop CPU: CartPole and Pendulum are solved with two
hidden layers of 64-256 units, and at these sizes the cost of an update is
dominated by PyTorch's per-operation overhead, not by arithmetic.

* :func:`mlp` -- the building block; :class:`QNetwork` maps a state to one value per
  discrete action.
* :class:`Actor` -- a deterministic policy mu(s) whose output is squashed by tanh
  and scaled, per dimension, to the action space's ``[low, high]`` box.
* :class:`Critic` -- Q(s, a) for continuous actions; :class:`TwinCritic` holds two
  independent critics (TD3, SAC) and returns both estimates.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from torch import nn


def mlp(in_dim: int, out_dim: int, hidden: Sequence[int] = (64, 64),
        activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """A fully connected network ``in_dim -> hidden... -> out_dim`` (no output activation)."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(in_dim, width), activation()]
        in_dim = width
    layers.append(nn.Linear(in_dim, out_dim))
    return nn.Sequential(*layers)


class QNetwork(nn.Module):
    """Q(s, .) for a discrete action space: ``(B, obs_dim) -> (B, n_actions)``."""

    def __init__(self, obs_dim: int, n_actions: int, hidden: Sequence[int] = (64, 64)):
        super().__init__()
        self.net = mlp(obs_dim, n_actions, hidden)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs)


class Actor(nn.Module):
    """A deterministic policy ``mu(s) = center + half_width * tanh(f(s))``, per action dimension,
    so every output lies inside the action box ``[low, high]``."""

    def __init__(self, obs_dim: int, action_space: gym.spaces.Box, hidden: Sequence[int] = (64, 64)):
        super().__init__()
        low = torch.as_tensor(action_space.low, dtype=torch.float32)
        high = torch.as_tensor(action_space.high, dtype=torch.float32)
        self.net = mlp(obs_dim, low.numel(), hidden)
        self.register_buffer("action_low", low)
        self.register_buffer("action_high", high)
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_width", (high - low) / 2)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.center + self.half_width * torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Q(s, a) for continuous actions: ``(B, obs_dim), (B, act_dim) -> (B,)``."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64)):
        super().__init__()
        self.net = mlp(obs_dim + act_dim, 1, hidden)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action], dim=-1)).squeeze(-1)


class TwinCritic(nn.Module):
    """Two independent critics: ``critic(s, a)`` returns ``(q1, q2)``, each ``(B,)``.

    ``critic.q1`` alone is the critic the TD3 actor ascends.
    """

    def __init__(self, obs_dim: int, act_dim: int, hidden: Sequence[int] = (64, 64)):
        super().__init__()
        self.q1 = Critic(obs_dim, act_dim, hidden)
        self.q2 = Critic(obs_dim, act_dim, hidden)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.q1(obs, action), self.q2(obs, action)


def as_tensor(obs: np.ndarray) -> torch.Tensor:
    """An observation (or a batch of them) as a float32 tensor; HalfCheetah's are float64."""
    return torch.as_tensor(np.asarray(obs, dtype=np.float32))
