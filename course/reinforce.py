"""REINFORCE: the score-function policy gradient, learned from batches of whole episodes.

The batches come from the rollout layer (:mod:`course.rollout`): N workers step together for T
steps, and :func:`episode_batch` lays the ``(T, N)`` grid out **worker by worker** as one flat batch
of ``B = N * T`` steps, so that each worker's episodes sit one after the other. Every episode in it
ends, by one of two flags kept apart:

* ``terminated``: the MDP ended (CartPole's pole fell); nothing follows, the return stops;
* ``truncated``: the episode was cut while it still had a future: by the environment's time limit
  (CartPole-v1: 500 steps), or by the end of the batch (the last step of each worker's stretch).
  The return-to-go then **bootstraps** from ``next_values``, the critic's value of the real next
  observation (which :func:`course.rollout.collect` already records, also where an episode ended):
  ``G_t = r_t + gamma V(s_{t+1})`` at such a step. Counting a cut as the end of the world (0) would
  tell the policy that the last steps before every time limit are worth nothing (Pardo et al. 2018,
  "Time limits in reinforcement learning").

So REINFORCE here always trains a critic ``V_phi`` (on the returns-to-go, by least squares); what
:attr:`ReinforceConfig.baseline` switches is whether the policy's weights subtract it. The loop is
:func:`course.rollout.run_on_policy` (evaluation, stop rule, :class:`course.loop.RunResult`); the
agent extends :class:`course.actor_critic.ActorCriticAgent` with the student's functions, notebook
04's exercises:

==================  ======================================================================  =========
hole                signature                                                               exercise
==================  ======================================================================  =========
``reward_to_go``    ``(rewards, terminated, truncated, next_values (B,), gamma) -> G (B,)``  1
``loss``            ``(log_probs (B,), weights (B,)) -> scalar``, its gradient REINFORCE's    2
``advantages``      ``(returns (B,), baseline (B,)) -> weights (B,)``, standardised           3
==================  ======================================================================  =========

One update per batch: the weights (``G_t``, or ``advantages(G_t, V_phi(s_t))``), then
``loss + value_coef * mean((G - V_phi)^2) - entropy_coef * mean(H)``, one clipped Adam step. The
policy term has no ``gamma^t`` in front of ``G_t``, as in every deep-RL implementation (notebook 04
says what that changes; :mod:`course.tabular_pg` keeps it).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import gymnasium as gym
import torch

from course.actor_critic import ActorCriticAgent
from course.loop import RunResult, train
from course.rollout import OnPolicyConfig, Rollout, run_on_policy
from course.batched import Seedwise, BatchedAgent, run_seeds_batched
from course.envs import spaces


class EpisodeBatch(NamedTuple):
    """``B`` steps, worker after worker: each worker's episodes are consecutive, and the batch's last
    step of every worker is an episode end (terminated, or truncated by the batch)."""

    obs: torch.Tensor  # (B, obs_dim) s_t
    actions: torch.Tensor  # (B,) int64 or (B, act_dim) float32, as sampled
    rewards: torch.Tensor  # (B,) r_t
    terminated: torch.Tensor  # (B,) 1.0 where s_{t+1} is terminal
    truncated: torch.Tensor  # (B,) 1.0 where the episode was cut at t (time limit or batch end)
    next_values: torch.Tensor  # (B,) V_phi(s_{t+1}) of the real next observation, at collection time


def episode_batch(rollout: Rollout) -> EpisodeBatch:
    """The ``(T, N)`` rollout as a flat batch worker by worker (``(T, N) -> (N, T) -> (N * T,)``), with
    the last step of each worker marked ``truncated`` unless it terminated there."""
    terminated, truncated = rollout.terminated.clone(), rollout.truncated.clone()
    truncated[-1] = torch.maximum(truncated[-1], 1.0 - terminated[-1])  # the batch's end cuts the episode

    def flat(x: torch.Tensor) -> torch.Tensor:
        return x.transpose(0, 1).reshape(-1, *x.shape[2:])  # (T, N, ...) -> (N, T, ...) -> (N * T, ...)

    return EpisodeBatch(flat(rollout.obs), flat(rollout.actions), flat(rollout.rewards), flat(terminated),
                        flat(truncated), flat(rollout.next_values))


@dataclass(frozen=True)
class ReinforceConfig:
    """REINFORCE's hyper-parameters, set to learn CartPole-v1 in a few CPU-seconds with a small network
    (Williams 1992 for the algorithm; measured in notebook 04 and grader/suites/nb04_reinforce)."""

    lr: float = 3e-3  # Adam, actor and critic (Spinning Up's VPG uses 3e-4 for pi, 1e-3 for V; ours is faster)
    gamma: float = 0.99
    baseline: bool = True  # weights = advantages(G, V_phi(s)) (exercise 3) instead of G
    value_coef: float = 0.5  # c_V, weight of the critic's least-squares loss (SB3's vf_coef)
    entropy_coef: float = 0.0  # c_H; CartPole needs none
    max_grad_norm: float | None = 0.5  # clip the gradient's global norm (SB3's default)
    hidden: tuple[int, ...] = (32, 32)  # CartPole solves with 2 x 32
    log_std_init: float = 0.0  # Gaussian policies: initial log std, in units of the half-width


# REINFORCE's rollout loop: N = 4 workers of T = 256 steps, so B = N * T = 1024 steps a batch, several whole
# episodes
REINFORCE_LOOP = OnPolicyConfig(n_envs=4, n_steps=256, total_steps=200_000, eval_every=10_000)


class ReinforceAgent(ActorCriticAgent):
    """REINFORCE built from the student's ``reward_to_go``, ``loss`` and ``advantages``; an
    :class:`course.rollout.OnPolicyAgent`. Acting, the network and evaluation are the base's (softmax for
    a discrete action space; Gaussian with a state-independent std otherwise, whose mean is what ``policy``
    plays at test time); what is REINFORCE's is :meth:`update`."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.Space, *, reward_to_go: Callable,
                 loss: Callable, advantages: Callable | None = None, config: ReinforceConfig = ReinforceConfig(),
                 seed: int = 0):
        if config.baseline and advantages is None:
            raise ValueError("config.baseline needs the advantages function")
        super().__init__(observation_space, action_space, hidden=config.hidden, log_std_init=config.log_std_init,
                         optimizer=functools.partial(torch.optim.Adam, lr=config.lr),  # not fused: as measured for 04
                         seed=seed)
        self.config, self.reward_to_go, self.loss_fn, self.advantages_fn = config, reward_to_go, loss, advantages

    def weights(self, batch: EpisodeBatch) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(returns G (B,), the policy's weights (B,), V_phi(s) (B,) with gradient) of one batch."""
        c = self.config
        returns = self.reward_to_go(batch.rewards, batch.terminated, batch.truncated, batch.next_values, c.gamma)
        values = self.net.value(batch.obs)  # (B,), with gradient into the critic
        weights = self.advantages_fn(returns, values) if c.baseline else returns
        return returns, weights, values

    def update(self, rollout: Rollout) -> dict[str, float]:
        c = self.config
        batch = episode_batch(rollout)
        returns, weights, values = self.weights(batch)
        dist = self.net.dist(batch.obs)
        log_probs, entropy = dist.log_prob(batch.actions), dist.entropy()  # (B,), (B,)
        policy_loss = self.loss_fn(log_probs, weights)
        value_loss = ((returns.detach() - values) ** 2).mean()  # the critic regresses on G (fixed targets)
        loss = policy_loss + c.value_coef * value_loss - c.entropy_coef * entropy.mean()
        self.step(loss, c.max_grad_norm)
        ended = batch.terminated + batch.truncated
        return {"policy_loss": policy_loss.item(), "value_loss": value_loss.item(), "entropy": entropy.mean().item(),
                "episodes_per_batch": float(ended.sum())}


def train_reinforce(env_id: str, *, reward_to_go: Callable, loss: Callable, advantages: Callable | None = None,
                    config: ReinforceConfig = ReinforceConfig(), loop: OnPolicyConfig = REINFORCE_LOOP, seed: int = 0,
                    **run_kwargs) -> RunResult:
    """REINFORCE on ``env_id`` with the student's functions (``advantages`` only with ``config.baseline``);
    ``run_kwargs`` go to :func:`course.rollout.run_on_policy` (``callback``, ``show_progress``, ``desc``,
    ``env_kwargs``)."""
    make_agent = functools.partial(ReinforceAgent, reward_to_go=reward_to_go, loss=loss, advantages=advantages,
                                   config=config, seed=seed)
    return train(run_on_policy, env_id, make_agent, loop, seed=seed, name="REINFORCE", **run_kwargs)


# --------------------------------------------------------------------------- its seeds batched (course.batched)

class BatchedReinforce(BatchedAgent):
    """:class:`course.reinforce.ReinforceAgent`'s update for S seeds at once (same Adam, not fused)."""

    def __init__(self, env_spaces, config: ReinforceConfig, seeds, *, reward_to_go: Callable, loss: Callable,
                 advantages: Callable | None = None):
        if config.baseline and advantages is None:
            raise ValueError("config.baseline needs the advantages function")
        super().__init__(env_spaces, config, seeds)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr)
        self.reward_to_go = Seedwise(reward_to_go, (0, 0, 0, 0, None), "reward_to_go")
        self.loss = Seedwise(loss, (0, 0), "loss")
        self.advantages = Seedwise(advantages, (0, 0), "advantages") if config.baseline else None

    def update(self, rollout: Rollout) -> dict[str, torch.Tensor]:
        c = self.config
        n_seeds, T, N = rollout.rewards.shape
        # seed-major columns (T, S * N): course.reinforce.episode_batch lays them out worker by worker, so
        # seed k's batch is the k-th block of N * T steps, exactly its unbatched episode batch
        wide = Rollout(*(x.transpose(0, 1).reshape(T, n_seeds * N, *x.shape[3:]) for x in rollout))
        flat = episode_batch(wide)  # (S * N * T, ...)
        batch = type(flat)(*(x.reshape(n_seeds, N * T, *x.shape[1:]) for x in flat))  # (S, B = N * T, ...)
        returns = self.reward_to_go(batch.rewards, batch.terminated, batch.truncated, batch.next_values, c.gamma)
        values = self.net.value(batch.obs)  # (S, B), with gradient into the critics
        weights = self.advantages(returns, values) if c.baseline else returns
        dist = self.net.dist(batch.obs)
        log_probs, entropy = dist.log_prob(batch.actions), dist.entropy()  # (S, B)
        policy_loss = self.loss(log_probs, weights)  # (S,)
        value_loss = ((returns.detach() - values) ** 2).mean(1)
        self.step(policy_loss + c.value_coef * value_loss - c.entropy_coef * entropy.mean(1))
        return {"policy_loss": policy_loss.detach(), "value_loss": value_loss.detach(),
                "entropy": entropy.detach().mean(1), "episodes_per_batch": (batch.terminated + batch.truncated).sum(1)}


def train_reinforce_seeds(env_id: str, seeds: Sequence[int], *, reward_to_go: Callable, loss: Callable,
                          advantages: Callable | None = None, config: ReinforceConfig = ReinforceConfig(),
                          loop: OnPolicyConfig = REINFORCE_LOOP, show_progress: bool = True, desc: str = "REINFORCE",
                          env_kwargs: dict | None = None) -> list[RunResult]:
    """``[train_reinforce(env_id, ..., seed=s) for s in seeds]`` (:func:`course.reinforce.train_reinforce`),
    the seeds batched."""
    agent = BatchedReinforce(spaces(env_id, **(env_kwargs or {})), config, seeds, reward_to_go=reward_to_go,
                             loss=loss, advantages=advantages)
    return run_seeds_batched(env_id, agent, loop, show_progress=show_progress, desc=desc, env_kwargs=env_kwargs)
