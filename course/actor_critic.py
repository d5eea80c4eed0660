"""The base of the rollout loop's agents: a stochastic policy and its critic in one network.

REINFORCE (notebook 04), A2C (09) and PPO (10) act alike and differ in how they learn.
:class:`ActorCriticAgent` is what they share; each extends it with its config, the student's
functions and its own :meth:`~ActorCriticAgent.update`, and nothing of the base is switched off:

* the network: :class:`~course.networks.CategoricalActorCritic` for a discrete action space, else
  :class:`~course.networks.GaussianActorCritic` (a state-independent std), both initialised after
  ``torch.manual_seed(seed)``;
* acting for :func:`course.rollout.collect` (:meth:`act`, :meth:`value`, :meth:`to_env`), with a
  generator of its own for the sampled actions, and evaluation's :meth:`policy` (the most likely
  action);
* the optimiser, which each algorithm chooses (``optimizer``: parameters -> optimiser), and one
  gradient step of a loss, :meth:`step`, with the gradient's global norm clipped.

It is an :class:`course.rollout.OnPolicyAgent` once a subclass writes ``update(rollout)``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import gymnasium as gym
import numpy as np
import torch

from course.networks import CategoricalActorCritic, GaussianActorCritic, as_tensor
from course.rollout import Rollout


def actor_critic_network(observation_space: gym.spaces.Box, action_space: gym.Space, hidden: tuple[int, ...],
                         log_std_init: float, seed: int) -> CategoricalActorCritic | GaussianActorCritic:
    """The network of an agent of ``seed``: ``torch.manual_seed(seed)``, then a
    :class:`~course.networks.CategoricalActorCritic` for a discrete action space, else a
    :class:`~course.networks.GaussianActorCritic` (:mod:`course.batched` builds each seed's by this rule)."""
    torch.manual_seed(seed)
    obs_dim = observation_space.shape[0]
    if isinstance(action_space, gym.spaces.Discrete):
        return CategoricalActorCritic(obs_dim, int(action_space.n), hidden)
    return GaussianActorCritic(obs_dim, action_space, hidden, log_std_init)


class ActorCriticAgent:
    """A policy pi_theta(a | s) and a critic V_phi(s) in ``self.net``, acting for the rollout loop."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.Space, *, hidden: tuple[int, ...],
                 log_std_init: float, optimizer: Callable[[Iterable[torch.nn.Parameter]], torch.optim.Optimizer],
                 seed: int = 0):
        self.net = actor_critic_network(observation_space, action_space, hidden, log_std_init, seed)
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if not self.discrete:
            self.low, self.high = action_space.low, action_space.high
        self.optimizer = optimizer(self.net.parameters())
        self.generator = torch.Generator().manual_seed(seed)  # action sampling

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(N, obs_dim) -> sampled actions, their log-probabilities (N,), the values V(s) (N,)."""
        dist = self.net.dist(obs)
        if self.discrete:  # Distribution.sample takes no generator; multinomial does
            actions = torch.multinomial(dist.probs, 1, generator=self.generator).squeeze(-1)
        else:
            base = dist.base_dist
            actions = base.loc + base.scale * torch.randn(base.loc.shape, generator=self.generator)
        return actions, dist.log_prob(actions), self.net.value(obs)

    @torch.no_grad()
    def value(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net.value(obs)

    def to_env(self, actions: torch.Tensor) -> np.ndarray:
        if self.discrete:
            return actions.numpy()
        return np.clip(actions.numpy(), self.low, self.high)

    @torch.no_grad()
    def policy(self, obs: np.ndarray):
        action = self.net.mode(as_tensor(obs)[None])[0]
        return int(action) if self.discrete else np.clip(action.numpy(), self.low, self.high)

    def step(self, loss: torch.Tensor, max_grad_norm: float | None) -> None:
        """One gradient step on ``loss`` (a scalar), the gradient's global norm clipped to ``max_grad_norm``
        (None: not clipped)."""
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), max_grad_norm)
        self.optimizer.step()

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Learn from one rollout; returns the numbers to log. Each algorithm writes its own."""
        raise NotImplementedError
