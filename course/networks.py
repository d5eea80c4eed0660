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
* :class:`CategoricalActorCritic`, :class:`GaussianActorCritic` -- a stochastic policy
  pi_theta(a | s) and a state-value critic V_phi(s) for the on-policy loops (A2C, PPO):

  ======================  ==================================================================
  ``dist(obs)``           pi_theta(. | s): ``log_prob(a)`` (B,), ``entropy()`` (B,) in nats
  ``value(obs)``          V_phi(s), (B,)
  ``mode(obs)``           the most likely action (what evaluation plays), (B,) or (B, act_dim)
  ======================  ==================================================================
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


def _orthogonal(net: nn.Sequential, last_gain: float) -> nn.Sequential:
    """Orthogonal weights (gain sqrt 2 on hidden layers, ``last_gain`` on the output) and zero biases,
    as in SB3's and CleanRL's A2C/PPO: a near-uniform first policy and a near-zero first value."""
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for layer in linears:
        nn.init.orthogonal_(layer.weight, last_gain if layer is linears[-1] else np.sqrt(2))
        nn.init.zeros_(layer.bias)
    return net


class CategoricalActorCritic(nn.Module):
    """pi_theta(a | s) = softmax(logits(s)) over ``n_actions``, and V_phi(s): two separate MLPs (tanh
    hidden layers), so that the value loss cannot pull on the policy's features.

    ``(B, obs_dim) -> dist`` with ``log_prob((B,) int64) -> (B,)``; ``value: (B, obs_dim) -> (B,)``.
    """

    def __init__(self, obs_dim: int, n_actions: int, hidden: Sequence[int] = (64, 64)):
        super().__init__()
        self.actor = _orthogonal(mlp(obs_dim, n_actions, hidden, nn.Tanh), 0.01)
        self.critic = _orthogonal(mlp(obs_dim, 1, hidden, nn.Tanh), 1.0)

    def dist(self, obs: torch.Tensor) -> torch.distributions.Categorical:
        return torch.distributions.Categorical(logits=self.actor(obs), validate_args=False)  # the course's own inputs

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)  # (B, 1) -> (B,)

    def mode(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(obs).argmax(-1)


class GaussianActorCritic(nn.Module):
    """pi_theta(a | s) = N(mean(s), diag(std^2)) per action dimension, and V_phi(s).

    The network works in units of the action box's half-width, per dimension: ``mean(s) = center +
    half_width * f(s)`` and ``std = half_width * exp(log_std)``, with ``log_std`` one learned number per
    dimension that does not depend on the state (A3C, Mnih et al. 2016; SB3's default). So the same
    initial ``log_std`` explores Pendulum's torque in [-2, 2] and a [-1, 1] joint alike. Samples are
    not squashed; the loop clips them to the box before the environment sees them, and keeps the
    sampled action, whose log-probability is the one the loss needs.

    ``(B, obs_dim) -> dist`` with ``log_prob((B, act_dim)) -> (B,)`` (summed over dimensions) and
    ``entropy() -> (B,)``; ``value: (B, obs_dim) -> (B,)``.
    """

    def __init__(self, obs_dim: int, action_space: gym.spaces.Box, hidden: Sequence[int] = (64, 64),
                 log_std_init: float = 0.0):
        super().__init__()
        low = torch.as_tensor(action_space.low, dtype=torch.float32)
        high = torch.as_tensor(action_space.high, dtype=torch.float32)
        self.actor = _orthogonal(mlp(obs_dim, low.numel(), hidden, nn.Tanh), 0.01)
        self.critic = _orthogonal(mlp(obs_dim, 1, hidden, nn.Tanh), 1.0)
        self.log_std = nn.Parameter(torch.full((low.numel(),), float(log_std_init)))  # (act_dim,)
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_width", (high - low) / 2)

    def dist(self, obs: torch.Tensor) -> torch.distributions.Distribution:
        mean = self.center + self.half_width * self.actor(obs)  # (B, act_dim)
        std = self.half_width * self.log_std.exp()  # (act_dim,), broadcast over the batch
        return torch.distributions.Independent(torch.distributions.Normal(mean, std, validate_args=False), 1,
                                               validate_args=False)  # the course's own inputs

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(obs).squeeze(-1)  # (B, 1) -> (B,)

    def mode(self, obs: torch.Tensor) -> torch.Tensor:
        return self.center + self.half_width * self.actor(obs)


def as_tensor(obs: np.ndarray) -> torch.Tensor:
    """An observation (or a batch of them) as a float32 tensor; HalfCheetah's are float64."""
    return torch.as_tensor(np.asarray(obs, dtype=np.float32))
