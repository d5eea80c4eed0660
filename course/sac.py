"""Soft actor-critic (Haarnoja et al. 2018a, b) with automatic temperature tuning.

SAC is an agent of the replay loop (:func:`course.replay.run_off_policy`) and implements
:class:`course.replay.OffPolicyAgent` directly: unlike DDPG and TD3 it has a *stochastic* actor and no target
actor, it explores by sampling its own policy, and its critic target bootstraps from the online
actor's next action. The student writes four functions; :class:`SACAgent` takes them as arguments
(its holes), as :class:`course.td3.TD3Agent` takes TD3's:

==========================  ========================================================================
``sample(mean, log_std, eps, low, high) -> (action, log_prob)``
                            a = center + half_width * tanh(mean + std * eps), per dimension, and
                            log pi(a | s) with the tanh (and scaling) correction, summed over dims
``target(batch, next_action, next_log_prob, critic_target, alpha, gamma) -> y``
                            y = r + gamma (1 - terminated) (min_j Q'_j(s', a') - alpha log pi(a'|s'))
``actor_loss(batch, action, log_prob, critic, alpha) -> loss``
                            mean(alpha log pi(a|s) - min_j Q_j(s, a)), a reparameterised
``temperature_loss(log_alpha, log_prob, target_entropy) -> loss``
                            the dual loss of the entropy constraint, on log alpha
==========================  ========================================================================

Shapes: ``mean, log_std, eps, action``: (B, act_dim) float32; ``log_prob``: (B,); ``alpha``: a 0-dim
tensor exp(log_alpha) that requires grad (the temperature has its own loss: the other losses must
detach it). Actions are in the environment's units, so ``log_prob`` is the density of the action the
environment receives (the half-width enters as -sum_j log half_width_j).

The order of one update follows Stable-Baselines3's SAC (``sac.py: train``): sample a ~ pi(.|s) with
the reparameterisation (and a' ~ pi(.|s') in the same pass), step the temperature, step the twin critics on the soft target, step the actor
on the same sample (critics frozen), then soft-update the target critics.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from course.loop import RunResult, train
from course.networks import TwinCritic, as_tensor, mlp
from course.replay import Batch, OffPolicyConfig, run_off_policy

# Haarnoja et al.'s reference code and SB3 (sac/policies.py) clamp the log-std to [-20, 2]: a floor so
# that exp(log_std) cannot underflow, a ceiling so that tanh does not saturate from noise alone.
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


class SquashedGaussianActor(nn.Module):
    """pi_theta(. | s): a diagonal Gaussian over u = pre-squash actions, ``(B, obs_dim) -> (mean, log_std)``,
    each (B, act_dim), log_std clamped to [LOG_STD_MIN, LOG_STD_MAX]. The squash a = center + half_width *
    tanh(u) is the sampler's (the student's exercise), so that this module holds no answer.

    ``squashed_mean(obs)`` -> (B, act_dim): center + half_width * tanh(mean), the action evaluation plays.
    """

    def __init__(self, obs_dim: int, action_space: gym.spaces.Box, hidden: Sequence[int] = (64, 64)):
        super().__init__()
        low = torch.as_tensor(action_space.low, dtype=torch.float32)
        high = torch.as_tensor(action_space.high, dtype=torch.float32)
        self.act_dim = low.numel()
        self.net = mlp(obs_dim, 2 * self.act_dim, hidden)  # one head: (mean, log_std) side by side
        self.register_buffer("action_low", low)
        self.register_buffer("action_high", high)
        self.register_buffer("center", (high + low) / 2)
        self.register_buffer("half_width", (high - low) / 2)

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        mean, log_std = self.net(obs).chunk(2, dim=-1)  # (B, 2 act_dim) -> 2 x (B, act_dim)
        return mean, log_std.clamp(LOG_STD_MIN, LOG_STD_MAX)

    def squashed_mean(self, obs: torch.Tensor) -> torch.Tensor:
        mean, _ = self(obs)
        return self.center + self.half_width * torch.tanh(mean)


@dataclass(frozen=True)
class SACConfig:
    """SAC's hyper-parameters, sized for a CPU; sources per field."""

    hidden: tuple[int, ...] = (64, 64)  # SB3 (and RL-Zoo's Pendulum) 256 x 256: ~15x the multiply-adds (notebook 08)
    actor_lr: float = 1e-3  # RL-Zoo's Pendulum-v1 SAC (learning_rate 1e-3); the paper's 3e-4 suits MuJoCo
    critic_lr: float = 1e-3  # as actor_lr
    alpha_lr: float = 1e-3  # as actor_lr (SB3 uses one learning rate for all three)
    gamma: float = 0.99  # Haarnoja et al. 2018b, Table 1
    tau: float = 0.02  # the course's short-run tau (course.ddpg.ActorCriticConfig says why); paper 0.005
    init_alpha: float = 1.0  # SB3's ent_coef="auto" and CleanRL start at alpha = 1 (log alpha = 0)
    target_entropy: float | None = None  # None: -dim(A), Haarnoja et al. 2018b, Section 5
    fixed_alpha: float | None = None  # a number: no temperature tuning, alpha held at this value


class SACAgent:
    """SAC built from the student's four functions; a :class:`course.replay.OffPolicyAgent`.

    ``act`` samples pi(. | s) (no added noise); ``policy`` plays the squashed mean; ``update`` is one
    step of temperature, critics and actor, then the soft update of the target critics (``soft_update``:
    notebook 06's, target <- tau * online + (1 - tau) * target).
    """

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box, *, sample: Callable,
                 target: Callable, actor_loss: Callable, temperature_loss: Callable, soft_update: Callable,
                 config: SACConfig = SACConfig(), seed: int = 0):
        torch.manual_seed(seed)
        obs_dim, self.act_dim = observation_space.shape[0], action_space.shape[0]
        self.config = config
        self.sample_fn, self.target_fn, self.actor_loss_fn = sample, target, actor_loss
        self.temperature_loss_fn, self.soft_update = temperature_loss, soft_update
        self.actor = SquashedGaussianActor(obs_dim, action_space, config.hidden)
        self.critic = TwinCritic(obs_dim, self.act_dim, config.hidden)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)  # no target actor in SAC
        alpha0 = config.init_alpha if config.fixed_alpha is None else config.fixed_alpha
        self.log_alpha = torch.tensor(float(np.log(alpha0)), requires_grad=config.fixed_alpha is None)
        self.target_entropy = float(-self.act_dim if config.target_entropy is None else config.target_entropy)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=config.alpha_lr)
        self.low = torch.as_tensor(action_space.low, dtype=torch.float32)
        self.high = torch.as_tensor(action_space.high, dtype=torch.float32)
        self.generator = torch.Generator().manual_seed(seed)  # eps of act() and of the updates

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp())

    def _eps(self, shape) -> torch.Tensor:
        return torch.randn(shape, generator=self.generator)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """a ~ pi(. | s) by the reparameterisation and log pi(a | s): (B, act_dim), (B,)."""
        mean, log_std = self.actor(obs)
        return self.sample_fn(mean, log_std, self._eps(mean.shape), self.low, self.high)

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int) -> np.ndarray:
        action, _ = self.sample(as_tensor(obs)[None])  # (1, act_dim): exploration is the policy's own noise
        return action[0].numpy()

    @torch.no_grad()
    def policy(self, obs: np.ndarray) -> np.ndarray:
        return self.actor.squashed_mean(as_tensor(obs)[None])[0].numpy()

    def episode_start(self) -> None:
        pass

    def update(self, batch: Batch) -> dict[str, float]:
        # a ~ pi(.|s) with gradient into the actor, and a' ~ pi(.|s') from the ONLINE actor for the target, in
        # one pass over the 2B observations (SAC has no target actor; the per-call overhead dominates here)
        n = len(batch.reward)
        both_action, both_log_prob = self.sample(torch.cat([batch.obs, batch.next_obs]))  # (2B, act_dim), (2B,)
        action, log_prob = both_action[:n], both_log_prob[:n]  # (B, act_dim), (B,)
        next_action, next_log_prob = both_action[n:].detach(), both_log_prob[n:].detach()
        logs = {"entropy": -log_prob.detach().mean().item()}  # the policy's entropy, estimated on replayed states

        if self.config.fixed_alpha is None:
            # retain_graph: the actor's step below reuses this sample (and a temperature loss that forgot to
            # detach log_prob must not crash the agent: the checks catch that mistake, the loop survives it)
            temperature_loss = self.temperature_loss_fn(self.log_alpha, log_prob, self.target_entropy)
            self.alpha_opt.zero_grad(set_to_none=True)
            temperature_loss.backward(retain_graph=True)
            self.alpha_opt.step()
            logs["temperature_loss"] = temperature_loss.item()
        alpha = self.log_alpha.exp()  # 0-dim, requires grad when tuned: the losses below must detach it
        logs["alpha"] = alpha.detach().item()

        y = self.target_fn(batch, next_action, next_log_prob, self.critic_target, alpha, self.config.gamma)
        q1, q2 = self.critic(batch.obs, batch.action)
        critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        logs["critic_loss"] = critic_loss.item()

        self.critic.requires_grad_(False)  # the actor's step must leave the critics alone
        actor_loss = self.actor_loss_fn(batch, action, log_prob, self.critic, alpha)
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        self.critic.requires_grad_(True)
        logs["actor_loss"] = actor_loss.item()

        self.soft_update(self.critic_target, self.critic, self.config.tau)
        return logs


def train_sac(env_id: str, *, sample: Callable, target: Callable, actor_loss: Callable, temperature_loss: Callable,
              soft_update: Callable, config: SACConfig = SACConfig(), loop: OffPolicyConfig = OffPolicyConfig(),
              seed: int = 0, **run_kwargs) -> RunResult:
    """SAC on ``env_id`` with the student's functions; ``run_kwargs`` go to :func:`course.replay.run_off_policy`
    (``callback``, ``show_progress``, ``desc``, ``env_kwargs``)."""
    make_agent = functools.partial(SACAgent, sample=sample, target=target, actor_loss=actor_loss,
                                   temperature_loss=temperature_loss, soft_update=soft_update, config=config, seed=seed)
    return train(run_off_policy, env_id, make_agent, loop, seed=seed, name="SAC", **run_kwargs)
