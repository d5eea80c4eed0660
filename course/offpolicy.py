"""Off-policy actor-critic agents for continuous actions: DDPG and TD3 (SAC comes next).

Each agent implements :class:`course.loop.Agent` and trains in the replay loop,
:func:`course.loop.run_off_policy`: ``act(obs, step)`` is the deterministic
policy plus exploration noise, clipped into the action box; ``policy(obs)`` is
the policy alone (what evaluation runs); ``update(batch)`` is one gradient step;
``episode_start()`` restarts the OU noise.

:class:`DDPGAgent` and :class:`TD3Agent` are built from the student's
functions (see :func:`train_ddpg` and :func:`train_td3`); the networks,
optimisers and the order of the steps are the course's.

Actions: the networks work in the environment's units. Exploration noise is
drawn in units of the action box's half-width, per dimension, so that the same
``sigma`` means the same thing for Pendulum's torque in [-2, 2] and
HalfCheetah's six joints in [-1, 1].
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from course.envs import spaces
from course.loop import LoopConfig, RunResult, run_off_policy
from course.networks import Actor, Critic, TwinCritic, as_tensor
from course.replay import Batch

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


def _deterministic_actor_critic(agent, observation_space: gym.spaces.Box, action_space: gym.spaces.Box,
                                config: ActorCriticConfig, critic_cls: type, seed: int) -> None:
    """Give ``agent`` what DDPG and TD3 share: a deterministic actor, a critic (single or twin),
    their target copies and Adam optimisers, the action box, and its random streams."""
    torch.manual_seed(seed)
    obs_dim, agent.act_dim = observation_space.shape[0], action_space.shape[0]
    agent.actor = Actor(obs_dim, action_space, config.hidden)
    agent.critic = critic_cls(obs_dim, agent.act_dim, config.hidden)
    agent.actor_target = copy.deepcopy(agent.actor).requires_grad_(False)
    agent.critic_target = copy.deepcopy(agent.critic).requires_grad_(False)
    agent.actor_opt = torch.optim.Adam(agent.actor.parameters(), lr=config.actor_lr, fused=True)
    agent.critic_opt = torch.optim.Adam(agent.critic.parameters(), lr=config.critic_lr, fused=True)
    agent.low, agent.high = action_space.low, action_space.high
    agent.half_width = (agent.high - agent.low) / 2
    agent.rng = np.random.default_rng(seed)  # exploration noise
    agent.generator = torch.Generator().manual_seed(seed)  # noise inside updates


@torch.no_grad()
def _deterministic_policy(actor: Actor, obs: np.ndarray) -> np.ndarray:
    return actor(as_tensor(obs)).numpy()


def _explore(agent, noise: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """mu(s) + half_width * noise, clipped into the action box."""
    action = _deterministic_policy(agent.actor, obs) + agent.half_width * noise
    return np.clip(action, agent.low, agent.high).astype(np.float32)


def _actor_step(actor_loss: Callable, batch: Batch, actor: Actor, critic: torch.nn.Module,
                optimizer: torch.optim.Optimizer) -> float:
    # the actor's step must leave the critic alone: freezing it also saves its gradient
    critic.requires_grad_(False)
    loss = actor_loss(batch, actor, critic)
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()
    critic.requires_grad_(True)
    return loss.item()


def value_estimate(agent, obs: torch.Tensor) -> torch.Tensor:
    """A deterministic-actor agent's estimate of its policy's value, Q(s, mu(s)), (B,); the
    first critic's for twin critics."""
    with torch.no_grad():
        q = agent.critic(obs, agent.actor(obs))
    return q[0] if isinstance(q, tuple) else q


class DDPGAgent:
    """DDPG built from the student's four functions; a :class:`course.loop.Agent`."""

    def __init__(self, observation_space, action_space, *, ou_step: Callable, soft_update: Callable,
                 critic_target: Callable, actor_loss: Callable, config: DDPGConfig = DDPGConfig(),
                 seed: int = 0):
        _deterministic_actor_critic(self, observation_space, action_space, config, Critic, seed)
        self.config = config
        self.ou_step, self.soft_update = ou_step, soft_update
        self.critic_target_fn, self.actor_loss = critic_target, actor_loss
        self.noise_state = np.zeros(self.act_dim)

    def act(self, obs: np.ndarray, step: int) -> np.ndarray:
        c = self.config
        if c.noise == "gaussian":
            return _explore(self, c.sigma * self.rng.standard_normal(self.act_dim), obs)
        self.noise_state = np.asarray(self.ou_step(self.noise_state, c.kappa, 0.0, c.sigma, c.dt, self.rng))
        return _explore(self, self.noise_state, obs)

    def policy(self, obs: np.ndarray) -> np.ndarray:
        return _deterministic_policy(self.actor, obs)

    def episode_start(self) -> None:
        self.noise_state = np.zeros(self.act_dim)  # OU noise restarts from its mean

    def update(self, batch: Batch) -> dict[str, float]:
        y = self.critic_target_fn(batch, self.actor_target, self.critic_target, self.config.gamma)
        critic_loss = F.mse_loss(self.critic(batch.obs, batch.action), y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        actor_loss = _actor_step(self.actor_loss, batch, self.actor, self.critic, self.actor_opt)
        self.soft_update(self.actor_target, self.actor, self.config.tau)
        self.soft_update(self.critic_target, self.critic, self.config.tau)
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss}


@dataclass(frozen=True)
class TD3Config(ActorCriticConfig):
    """TD3's hyper-parameters (Fujimoto et al., 2018), with the shared ones of :class:`ActorCriticConfig`;
    noise in units of the action half-width."""

    exploration_std: float = 0.1  # Gaussian exploration noise
    policy_noise: float = 0.2  # target policy smoothing: std of the noise on the target action
    noise_clip: float = 0.5  # ... clipped to +-noise_clip
    policy_delay: int = 2  # critic updates per actor (and target) update


class TD3Agent:
    """TD3 built from the student's functions: its target, twin loss and delay rule, plus the
    DDPG actor loss and soft update; a :class:`course.loop.Agent`."""

    def __init__(self, observation_space, action_space, *, target: Callable, critic_loss: Callable,
                 delay_rule: Callable, actor_loss: Callable, soft_update: Callable,
                 config: TD3Config = TD3Config(), seed: int = 0):
        _deterministic_actor_critic(self, observation_space, action_space, config, TwinCritic, seed)
        self.config = config
        self.target_fn, self.critic_loss_fn, self.delay_rule = target, critic_loss, delay_rule
        self.actor_loss, self.soft_update = actor_loss, soft_update
        hw = torch.as_tensor(self.half_width, dtype=torch.float32)
        self.noise_std, self.noise_clip = config.policy_noise * hw, config.noise_clip * hw
        self.action_low = torch.as_tensor(self.low, dtype=torch.float32)
        self.action_high = torch.as_tensor(self.high, dtype=torch.float32)
        self.n_critic_updates = 0

    def act(self, obs: np.ndarray, step: int) -> np.ndarray:
        return _explore(self, self.config.exploration_std * self.rng.standard_normal(self.act_dim), obs)

    def policy(self, obs: np.ndarray) -> np.ndarray:
        return _deterministic_policy(self.actor, obs)

    def episode_start(self) -> None:
        pass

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
            logs["actor_loss"] = _actor_step(self.actor_loss, batch, self.actor, self.critic.q1, self.actor_opt)
            self.soft_update(self.actor_target, self.actor, self.config.tau)
            self.soft_update(self.critic_target, self.critic, self.config.tau)
        return logs


def train_ddpg(env_id: str, *, ou_step, soft_update, critic_target, actor_loss,
               config: DDPGConfig = DDPGConfig(), loop: LoopConfig = LoopConfig(), seed: int = 0,
               **run_kwargs) -> RunResult:
    """DDPG on ``env_id`` with the student's functions; ``run_kwargs`` go to :func:`course.loop.run_off_policy`."""
    agent = DDPGAgent(*spaces(env_id, **(run_kwargs.get("env_kwargs") or {})), ou_step=ou_step, soft_update=soft_update, critic_target=critic_target,
                      actor_loss=actor_loss, config=config, seed=seed)
    return run_off_policy(env_id, agent, loop, seed=seed, **{"desc": "DDPG", **run_kwargs})


def train_td3(env_id: str, *, target, critic_loss, delay_rule, actor_loss, soft_update,
              config: TD3Config = TD3Config(), loop: LoopConfig = LoopConfig(), seed: int = 0,
              **run_kwargs) -> RunResult:
    """TD3 on ``env_id`` with the student's functions; ``run_kwargs`` go to :func:`course.loop.run_off_policy`."""
    agent = TD3Agent(*spaces(env_id, **(run_kwargs.get("env_kwargs") or {})), target=target, critic_loss=critic_loss, delay_rule=delay_rule,
                     actor_loss=actor_loss, soft_update=soft_update, config=config, seed=seed)
    return run_off_policy(env_id, agent, loop, seed=seed, **{"desc": "TD3", **run_kwargs})
