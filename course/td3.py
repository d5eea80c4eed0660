"""TD3 (Fujimoto et al. 2018): DDPG with twin critics, target policy smoothing and delayed actor
updates, an agent of the replay loop (notebook 07).

:class:`TD3Agent` extends DDPG's base, :class:`course.ddpg.DeterministicActorCritic` (actor,
critics, targets, optimisers, exploring, the actor's step), with the student's three TD3 functions
(target, twin critic loss, delay rule) and DDPG's actor loss and soft update; exploration is
Gaussian noise in units of the action box's half-width. It trains in
:func:`course.replay.run_off_policy` (see :func:`train_td3`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from course.ddpg import ActorCriticConfig, DeterministicActorCritic
from course.loop import RunResult, train
from course.networks import TwinCritic
from course.replay import Batch, OffPolicyConfig, run_off_policy


@dataclass(frozen=True)
class TD3Config(ActorCriticConfig):
    """TD3's hyper-parameters (Fujimoto et al., 2018), with the shared ones of :class:`ActorCriticConfig`;
    noise in units of the action half-width."""

    exploration_std: float = 0.1  # Gaussian exploration noise
    policy_noise: float = 0.2  # target policy smoothing: std of the noise on the target action
    noise_clip: float = 0.5  # ... clipped to +-noise_clip
    policy_delay: int = 2  # critic updates per actor (and target) update


class TD3Agent(DeterministicActorCritic):
    """TD3 built from the student's functions: its target, twin loss and delay rule, plus the
    DDPG actor loss and soft update; a :class:`course.replay.OffPolicyAgent`."""

    def __init__(self, observation_space, action_space, *, target: Callable, critic_loss: Callable,
                 delay_rule: Callable, actor_loss: Callable, soft_update: Callable,
                 config: TD3Config = TD3Config(), seed: int = 0):
        super().__init__(observation_space, action_space, config, TwinCritic, seed)
        self.config = config
        self.target_fn, self.critic_loss_fn, self.delay_rule = target, critic_loss, delay_rule
        self.actor_loss, self.soft_update = actor_loss, soft_update
        hw = torch.as_tensor(self.half_width, dtype=torch.float32)
        self.noise_std, self.noise_clip = config.policy_noise * hw, config.noise_clip * hw
        self.action_low = torch.as_tensor(self.low, dtype=torch.float32)
        self.action_high = torch.as_tensor(self.high, dtype=torch.float32)
        self.n_critic_updates = 0

    def act(self, obs: np.ndarray, step: int) -> np.ndarray:
        return self.explore(self.config.exploration_std * self.rng.standard_normal(self.act_dim), obs)

    def update(self, batch: Batch) -> dict[str, float]:
        eps = torch.randn(batch.action.shape, generator=self.generator)
        y = self.target_fn(batch, self.actor_target, self.critic_target, self.config.gamma, eps,
                           self.noise_std, self.noise_clip, self.action_low, self.action_high)
        critic_loss = self.critic_loss_fn(self.critic, batch, y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self.n_critic_updates += 1
        logs = {"critic_loss": critic_loss.item()}
        if self.delay_rule(self.n_critic_updates, self.config.policy_delay):
            logs["actor_loss"] = self.actor_step(self.actor_loss, batch, self.critic.q1)
            self.soft_update(self.actor_target, self.actor, self.config.tau)
            self.soft_update(self.critic_target, self.critic, self.config.tau)
        return logs



def train_td3(env_id: str, *, target: Callable, critic_loss: Callable, delay_rule: Callable, actor_loss: Callable,
              soft_update: Callable, config: TD3Config = TD3Config(), loop: OffPolicyConfig = OffPolicyConfig(),
              seed: int = 0, **run_kwargs) -> RunResult:
    """TD3 on ``env_id`` with the student's functions; ``run_kwargs`` go to :func:`course.replay.run_off_policy`
    (``callback``, ``show_progress``, ``desc``, ``env_kwargs``)."""
    make_agent = functools.partial(TD3Agent, target=target, critic_loss=critic_loss, delay_rule=delay_rule,
                                   actor_loss=actor_loss, soft_update=soft_update, config=config, seed=seed)
    return train(run_off_policy, env_id, make_agent, loop, seed=seed, name="TD3", **run_kwargs)
