"""DDPG (Lillicrap et al. 2016): a deterministic actor and its critic, an agent of the replay loop.

:class:`DDPGAgent` implements :class:`course.replay.OffPolicyAgent` and trains in the replay loop,
:func:`course.replay.run_off_policy`: ``act(obs, step)`` is the deterministic policy plus
exploration noise, clipped into the action box; ``policy(obs)`` is the policy alone (what
evaluation runs); ``update(batch)`` is one gradient step; ``episode_start()`` restarts the OU noise.
It is built from the student's functions (see :func:`train_ddpg`); the networks, optimisers and
the order of the steps are the course's.

What DDPG shares with TD3 (:mod:`course.td3`, notebook 07) is here too: the hyper-parameters of
:class:`ActorCriticConfig` and the base :class:`DeterministicActorCritic` (the actor, the critic,
their target copies and optimisers, exploring, the actor's step).

Actions: the networks work in the environment's units. Exploration noise is
drawn in units of the action box's half-width, per dimension, so that the same
``sigma`` means the same thing for Pendulum's torque in [-2, 2] and
HalfCheetah's six joints in [-1, 1].
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from course.loop import RunResult, train
from course.networks import Actor, Critic, as_tensor
from course.replay import Batch, OffPolicyConfig, run_off_policy

# --------------------------------------------------------------------------- agents

@dataclass(frozen=True)
class ActorCriticConfig:
    """What DDPG's and TD3's hyper-parameters share: networks sized for a CPU, and tau for short runs."""

    hidden: tuple[int, ...] = (128, 128)
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.99
    # Soft-update rate of the target networks. The papers' 0.001 (DDPG) and 0.005 (TD3) suit
    # million-step MuJoCo runs. With gamma = 0.99 a target closes a gap at about tau * (1 - gamma) per
    # update, so 0.005 spends a Pendulum budget of a few thousand updates catching up (notebook 07,
    # Section 4); 0.02 reaches -200 in about half the steps.
    tau: float = 0.02


@dataclass(frozen=True)
class DDPGConfig(ActorCriticConfig):
    """DDPG's hyper-parameters (Lillicrap et al., 2016), with the shared ones of :class:`ActorCriticConfig`."""

    noise: str = "ou"  # "ou" (Ornstein-Uhlenbeck, as in the paper) or "gaussian"
    sigma: float = 0.2  # noise scale, in units of the action box's half-width
    kappa: float = 0.15  # OU mean-reversion rate (the DDPG paper's theta; renamed: theta is the actor's weights)
    dt: float = 1e-2  # OU time step


@torch.no_grad()
def _deterministic_policy(actor: Actor, obs: np.ndarray) -> np.ndarray:
    return actor(as_tensor(obs)).numpy()


class DeterministicActorCritic:
    """What DDPG and TD3 share: a deterministic actor, a critic (``critic_cls``: single or twin), their
    target copies and Adam optimisers, the action box, and the agent's random streams. Subclasses add
    ``act`` (their exploration noise, through :meth:`explore`) and ``update``."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                 config: ActorCriticConfig, critic_cls: type, seed: int):
        torch.manual_seed(seed)
        obs_dim, self.act_dim = observation_space.shape[0], action_space.shape[0]
        self.actor = Actor(obs_dim, action_space, config.hidden)
        self.critic = critic_cls(obs_dim, self.act_dim, config.hidden)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=config.actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, fused=True)
        self.low, self.high = action_space.low, action_space.high
        self.half_width = (self.high - self.low) / 2
        self.rng = np.random.default_rng(seed)  # exploration noise
        self.generator = torch.Generator().manual_seed(seed)  # noise inside updates

    def policy(self, obs: np.ndarray) -> np.ndarray:
        return _deterministic_policy(self.actor, obs)

    def explore(self, noise: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """mu(s) + half_width * noise, clipped into the action box."""
        action = _deterministic_policy(self.actor, obs) + self.half_width * noise
        return np.clip(action, self.low, self.high).astype(np.float32)

    def episode_start(self) -> None:
        pass

    def actor_step(self, actor_loss: Callable, batch: Batch, critic: torch.nn.Module) -> float:
        """One step of the actor on ``actor_loss(batch, actor, critic)``, the critic frozen meanwhile
        (the actor's step must leave it alone; freezing it also saves its gradient)."""
        critic.requires_grad_(False)
        loss = actor_loss(batch, self.actor, critic)
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_opt.step()
        critic.requires_grad_(True)
        return loss.item()


def value_estimate(agent, obs: torch.Tensor) -> torch.Tensor:
    """A deterministic-actor agent's estimate of its policy's value, Q(s, mu(s)), (B,); the
    first critic's for twin critics."""
    with torch.no_grad():
        q = agent.critic(obs, agent.actor(obs))
    return q[0] if isinstance(q, tuple) else q


class DDPGAgent(DeterministicActorCritic):
    """DDPG built from the student's four functions; a :class:`course.replay.OffPolicyAgent`."""

    def __init__(self, observation_space, action_space, *, ou_step: Callable, soft_update: Callable,
                 critic_target: Callable, actor_loss: Callable, config: DDPGConfig = DDPGConfig(),
                 seed: int = 0):
        super().__init__(observation_space, action_space, config, Critic, seed)
        self.config = config
        self.ou_step, self.soft_update = ou_step, soft_update
        self.critic_target_fn, self.actor_loss = critic_target, actor_loss
        self.noise_state = np.zeros(self.act_dim)

    def act(self, obs: np.ndarray, step: int) -> np.ndarray:
        c = self.config
        if c.noise == "gaussian":
            return self.explore(c.sigma * self.rng.standard_normal(self.act_dim), obs)
        self.noise_state = np.asarray(self.ou_step(self.noise_state, c.kappa, 0.0, c.sigma, c.dt, self.rng))
        return self.explore(self.noise_state, obs)

    def episode_start(self) -> None:
        self.noise_state = np.zeros(self.act_dim)  # OU noise restarts from its mean

    def update(self, batch: Batch) -> dict[str, float]:
        y = self.critic_target_fn(batch, self.actor_target, self.critic_target, self.config.gamma)
        critic_loss = F.mse_loss(self.critic(batch.obs, batch.action), y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        actor_loss = self.actor_step(self.actor_loss, batch, self.critic)
        self.soft_update(self.actor_target, self.actor, self.config.tau)
        self.soft_update(self.critic_target, self.critic, self.config.tau)
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss}


def train_ddpg(env_id: str, *, ou_step: Callable, soft_update: Callable, critic_target: Callable,
               actor_loss: Callable, config: DDPGConfig = DDPGConfig(), loop: OffPolicyConfig = OffPolicyConfig(),
               seed: int = 0, **run_kwargs) -> RunResult:
    """DDPG on ``env_id`` with the student's functions; ``run_kwargs`` go to :func:`course.replay.run_off_policy`
    (``callback``, ``show_progress``, ``desc``, ``env_kwargs``)."""
    make_agent = functools.partial(DDPGAgent, ou_step=ou_step, soft_update=soft_update, critic_target=critic_target,
                                   actor_loss=actor_loss, config=config, seed=seed)
    return train(run_off_policy, env_id, make_agent, loop, seed=seed, name="DDPG", **run_kwargs)
