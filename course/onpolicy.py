"""On-policy actor-critic: the rollout loop and A2C as its agent (PPO, notebook 10, comes next).

The loop, :func:`run_on_policy`, steps N environments together (:func:`course.rollout.make_vector_env`)
for T steps with the agent's current stochastic policy, hands the ``(T, N)``
:class:`~course.rollout.Rollout` to ``agent.update`` and throws it away; then it
collects the next one. Steps count environment interactions: one iteration is
``N * T`` of them. Evaluations of ``agent.policy`` (the most likely action, no
sampling) and the stop rule are :class:`course.loop.Monitor`'s, as in the replay
loop, and the result is the same :class:`course.loop.RunResult`.

An agent of this loop implements :class:`OnPolicyAgent`. :class:`A2CAgent` is
built from the student's two functions:

* ``advantages(rewards, values, next_values, terminated, truncated, gamma, lam)
  -> (advantages (T, N), returns (T, N))`` -- GAE(gamma, lambda) over the rollout;
* ``loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef)
  -> scalar`` -- the A2C loss on the flattened ``T * N`` steps.

One update per rollout: advantages from the values recorded while collecting,
one forward pass of both networks on the rollout's observations, the loss, one
clipped gradient step. **PPO reuses all of it**: the same loop, the same
rollouts, the same advantages; its agent's ``update`` runs several epochs of
minibatches over ``rollout.flat()`` with the clipped surrogate loss against the
stored ``log_probs``, instead of A2C's single step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import gymnasium as gym
import numpy as np
import torch

from course.envs import spaces
from course.loop import EvalSchedule, Monitor, RunResult
from course.networks import CategoricalActorCritic, GaussianActorCritic, as_tensor
from course.rollout import EnvState, Rollout, RolloutBuffer, collect, make_vector_env, stagger


class OnPolicyAgent(Protocol):
    """What an agent of the rollout loop implements (A2C here, PPO in notebook 10)."""

    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(N, obs_dim) -> sampled actions, their log-probabilities (N,), the values V(s) (N,)."""

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """(M, obs_dim) -> V(s), (M,)."""

    def to_env(self, actions: torch.Tensor) -> np.ndarray:
        """Sampled actions as the vector environment takes them (clipped to the box)."""

    def policy(self, obs: np.ndarray):
        """One observation -> the action evaluation plays (the most likely one)."""

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Learn from one rollout; returns the numbers to log."""


@dataclass(frozen=True)
class A2CConfig:
    """A2C's hyper-parameters, tuned to solve CartPole-v1 quickly on a CPU (Mnih et al. 2016 for the
    algorithm; seed 003's experiment for 16 workers and gradient clipping)."""

    n_envs: int = 16  # N, the workers (seed 003: 16 learn on every seed)
    n_steps: int = 8  # T, steps per worker per update
    total_steps: int = 100_000  # environment interactions (N * T per update)
    lr: float = 2e-3  # Adam, shared by actor and critic
    gamma: float = 0.99
    gae_lambda: float = 0.95  # 1: n-step returns bootstrapped at the rollout's end; 0: one-step TD
    value_coef: float = 0.5  # c_V, weight of the critic's loss (SB3's vf_coef)
    entropy_coef: float = 0.01  # c_H (seed 002: "in practice c_H = 0.01")
    max_grad_norm: float | None = 0.5  # clip the gradient's global norm (SB3's default)
    normalize_advantages: bool = False  # standardise the advantages of each rollout (notebook 04, Exercise 3)
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = 0.0  # Gaussian policies: initial log std, in units of the half-width
    stagger: int = 0  # > 1: each worker first plays Uniform{0..stagger-1} random steps (rollout.stagger)
    eval_every: int = 5_000  # environment steps between evaluations
    eval_episodes: int = 5
    stop_at: float | None = None  # stop once a mean evaluation return reaches this value


class A2CAgent:
    """Advantage actor-critic built from the student's ``advantages`` and ``loss``; an :class:`OnPolicyAgent`."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.Space, *, advantages: Callable,
                 loss: Callable, config: A2CConfig = A2CConfig(), seed: int = 0,
                 normalize: Callable[[torch.Tensor], torch.Tensor] | None = None):
        torch.manual_seed(seed)
        obs_dim = observation_space.shape[0]
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        if self.discrete:
            self.net = CategoricalActorCritic(obs_dim, int(action_space.n), config.hidden)
        else:
            self.net = GaussianActorCritic(obs_dim, action_space, config.hidden, config.log_std_init)
            self.low, self.high = action_space.low, action_space.high
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, fused=True)
        self.config, self.advantages_fn, self.loss_fn, self.normalize = config, advantages, loss, normalize
        self.generator = torch.Generator().manual_seed(seed)  # action sampling

    @torch.no_grad()
    def act(self, obs: torch.Tensor):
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
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if c.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.net.parameters(), c.max_grad_norm)
        self.optimizer.step()
        return {"loss": loss.item(), "entropy": entropy.mean().item()}


def run_on_policy(env_id: str, agent: OnPolicyAgent, *, n_envs: int, n_steps: int, total_steps: int,
                  schedule: EvalSchedule, seed: int = 0, stagger_steps: int = 0,
                  callback: Callable[[int, OnPolicyAgent, Rollout, RolloutBuffer], None] | None = None,
                  show_progress: bool = True, desc: str = "training", env_kwargs: dict | None = None) -> RunResult:
    """Train ``agent`` on ``n_envs`` copies of ``env_id``: collect ``n_steps`` steps of each, update,
    repeat, for ``total_steps // (n_envs * n_steps)`` updates. ``callback(step, agent, rollout,
    buffer)`` sees each rollout before the update, off the clock (the buffer also has each step's
    ``phase``). Evaluations and the stop rule as in :func:`course.loop.run_off_policy`."""
    envs = make_vector_env(env_id, n_envs, seed, **(env_kwargs or {}))
    obs, _ = envs.reset()  # each sub-environment's first reset is seeded (make_vector_env)
    state = EnvState(obs)
    stagger(envs, state, stagger_steps, np.random.default_rng(seed))
    single = envs.single_action_space
    buffer = RolloutBuffer(n_steps, n_envs, envs.single_observation_space.shape[0], single.shape)
    per_iteration = n_envs * n_steps
    monitor = Monitor(env_id, agent.policy, schedule, total_steps, seed=seed, n_envs=n_envs,
                      show_progress=show_progress, desc=desc, env_kwargs=env_kwargs)
    done_steps = 0

    def on_step(rewards, ended):
        nonlocal done_steps
        done_steps += n_envs
        monitor.episodes.record(rewards, ended, done_steps)

    for step in monitor.steps(total_steps // per_iteration, per_iteration):
        rollout = collect(envs, state, buffer, agent.act, agent.value, agent.to_env, on_step)
        if callback is not None:
            with monitor.paused():
                callback(step, agent, rollout, buffer)
        with monitor.updating():
            monitor.log(agent.update(rollout))
        if monitor.evaluate_if_due(step):
            break
    envs.close()
    return monitor.result(agent)


def train_a2c(env_id: str, *, advantages: Callable, loss: Callable, config: A2CConfig = A2CConfig(), seed: int = 0,
              normalize: Callable | None = None, **run_kwargs) -> RunResult:
    """A2C on ``env_id`` with the student's ``advantages`` (GAE) and ``loss`` (and, if given, ``normalize``
    for the advantages when ``config.normalize_advantages``); ``run_kwargs`` go to :func:`run_on_policy`
    (``callback``, ``show_progress``, ``desc``, ``env_kwargs``)."""
    agent = A2CAgent(*spaces(env_id, **run_kwargs.get("env_kwargs", None) or {}), advantages=advantages,
                     loss=loss, config=config, seed=seed,
                     normalize=normalize if config.normalize_advantages else None)
    schedule = EvalSchedule(config.eval_every, config.eval_episodes, config.stop_at)
    return run_on_policy(env_id, agent, n_envs=config.n_envs, n_steps=config.n_steps,
                         total_steps=config.total_steps, schedule=schedule, seed=seed,
                         stagger_steps=config.stagger, **{"desc": "A2C", **run_kwargs})
