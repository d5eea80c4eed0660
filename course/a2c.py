"""A2C (Mnih et al. 2016): the advantage actor-critic of notebook 09, an agent of the rollout loop.

:class:`A2CAgent` extends :class:`course.actor_critic.ActorCriticAgent` (the network, acting,
evaluation) with the student's two functions:

* ``advantages(rewards, values, next_values, terminated, truncated, gamma, lam)
  -> (advantages (T, N), returns (T, N))`` -- GAE(gamma, lambda) over the rollout;
* ``loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef)
  -> scalar`` -- the A2C loss on the flattened ``T * N`` steps.

One update per rollout: advantages from the values recorded while collecting,
one forward pass of both networks on the rollout's observations, the loss, one
clipped gradient step. It trains in the rollout loop, :func:`course.rollout.run_on_policy`,
with the budget of an :class:`~course.rollout.OnPolicyConfig` (:data:`A2C_LOOP` by default).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import torch

from course.actor_critic import ActorCriticAgent
from course.loop import RunResult, train
from course.rollout import OnPolicyConfig, Rollout, run_on_policy
from course.batched import ADVANTAGES_DIMS, Seedwise, BatchedAgent, flat_steps, run_seeds_batched
from course.envs import spaces


@dataclass(frozen=True)
class A2CConfig:
    """A2C's hyper-parameters, tuned to solve CartPole-v1 quickly on a CPU (Mnih et al. 2016 for the
    algorithm; seed 003's experiment for gradient clipping)."""

    lr: float = 2e-3  # Adam, shared by actor and critic
    gamma: float = 0.99
    gae_lambda: float = 0.95  # 1: n-step returns bootstrapped at the rollout's end; 0: one-step TD
    value_coef: float = 0.5  # c_V, weight of the critic's loss (SB3's vf_coef)
    entropy_coef: float = 0.01  # c_H (seed 002: "in practice c_H = 0.01")
    max_grad_norm: float | None = 0.5  # clip the gradient's global norm (SB3's default)
    normalize_advantages: bool = False  # standardise the advantages of each rollout (notebook 04, Exercise 3)
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = 0.0  # Gaussian policies: initial log std, in units of the half-width


# A2C's rollout loop: 16 workers (seed 003: 16 learn on every seed) of T = 8 steps per update
A2C_LOOP = OnPolicyConfig(n_envs=16, n_steps=8, total_steps=100_000, eval_every=5_000)


class A2CAgent(ActorCriticAgent):
    """Advantage actor-critic built from the student's ``advantages`` and ``loss``; an
    :class:`~course.rollout.OnPolicyAgent`."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.Space, *, advantages: Callable,
                 loss: Callable, config: A2CConfig = A2CConfig(), seed: int = 0,
                 normalize: Callable[[torch.Tensor], torch.Tensor] | None = None):
        super().__init__(observation_space, action_space, hidden=config.hidden, log_std_init=config.log_std_init,
                         optimizer=functools.partial(torch.optim.Adam, lr=config.lr, fused=True), seed=seed)
        self.config, self.advantages_fn, self.loss_fn, self.normalize = config, advantages, loss, normalize

    def update(self, rollout: Rollout) -> dict[str, float]:
        c = self.config
        advantages, returns = self.advantages_fn(rollout.rewards, rollout.values, rollout.next_values,
                                                 rollout.terminated, rollout.truncated, c.gamma, c.gae_lambda)
        flat = rollout.flat()  # (T * N, ...)
        advantages, returns = advantages.reshape(-1), returns.reshape(-1)  # (T, N) -> (T * N,)
        if self.normalize is not None:
            advantages = self.normalize(advantages)
        dist = self.net.dist(flat.obs)
        log_probs, entropy, values = dist.log_prob(flat.actions), dist.entropy(), self.net.value(flat.obs)
        loss = self.loss_fn(log_probs, values, entropy, advantages, returns, c.value_coef, c.entropy_coef)
        self.step(loss, c.max_grad_norm)
        return {"loss": loss.item(), "entropy": entropy.mean().item()}


def train_a2c(env_id: str, *, advantages: Callable, loss: Callable, normalize: Callable | None = None,
              config: A2CConfig = A2CConfig(), loop: OnPolicyConfig = A2C_LOOP, seed: int = 0,
              **run_kwargs) -> RunResult:
    """A2C on ``env_id`` with the student's ``advantages`` (GAE) and ``loss`` (and, if given, ``normalize``
    for the advantages when ``config.normalize_advantages``); ``run_kwargs`` go to
    :func:`course.rollout.run_on_policy` (``callback``, ``show_progress``, ``desc``, ``env_kwargs``)."""
    make_agent = functools.partial(A2CAgent, advantages=advantages, loss=loss, config=config, seed=seed,
                                   normalize=normalize if config.normalize_advantages else None)
    return train(run_on_policy, env_id, make_agent, loop, seed=seed, name="A2C", **run_kwargs)


# --------------------------------------------------------------------------- its seeds batched (course.batched)

class BatchedA2C(BatchedAgent):
    """:class:`course.a2c.A2CAgent`'s update for S seeds at once (same Adam, fused)."""

    def __init__(self, env_spaces, config: A2CConfig, seeds, *, advantages: Callable, loss: Callable,
                 normalize: Callable | None = None):
        super().__init__(env_spaces, config, seeds)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, fused=True)
        self.advantages = Seedwise(advantages, ADVANTAGES_DIMS, "advantages")
        self.loss = Seedwise(loss, (0, 0, 0, 0, 0, None, None), "loss")
        self.normalize = Seedwise(normalize, (0,), "normalize") if normalize is not None else None

    def update(self, rollout: Rollout) -> dict[str, torch.Tensor]:
        c = self.config
        advantages, returns = self.advantages(rollout.rewards, rollout.values, rollout.next_values,
                                              rollout.terminated, rollout.truncated, c.gamma, c.gae_lambda)
        obs, actions = flat_steps(rollout.obs), flat_steps(rollout.actions)  # (S, B = T * N, ...)
        advantages, returns = flat_steps(advantages), flat_steps(returns)  # (S, T, N) -> (S, B)
        if self.normalize is not None:
            advantages = self.normalize(advantages)
        dist = self.net.dist(obs)
        log_probs, entropy, values = dist.log_prob(actions), dist.entropy(), self.net.value(obs)  # (S, B) each
        losses = self.loss(log_probs, values, entropy, advantages, returns, c.value_coef, c.entropy_coef)  # (S,)
        self.step(losses)
        return {"loss": losses.detach(), "entropy": entropy.detach().mean(1)}


def train_a2c_seeds(env_id: str, seeds: Sequence[int], *, advantages: Callable, loss: Callable,
                    normalize: Callable | None = None, config: A2CConfig = A2CConfig(),
                    loop: OnPolicyConfig = A2C_LOOP, show_progress: bool = True, desc: str = "A2C",
                    env_kwargs: dict | None = None) -> list[RunResult]:
    """``[train_a2c(env_id, ..., seed=s) for s in seeds]`` (:func:`course.a2c.train_a2c`), the seeds batched."""
    agent = BatchedA2C(spaces(env_id, **(env_kwargs or {})), config, seeds, advantages=advantages, loss=loss,
                       normalize=normalize if config.normalize_advantages else None)
    return run_seeds_batched(env_id, agent, loop, show_progress=show_progress, desc=desc, env_kwargs=env_kwargs)
