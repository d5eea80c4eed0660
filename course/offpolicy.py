"""Off-policy actor-critic for continuous actions: one loop for DDPG, TD3 (and SAC).

:func:`run_off_policy` is the loop: act in the environment, store the
transition, sample mini-batches, let the agent update, evaluate the
deterministic policy now and then. What differs between algorithms lives in an
*agent* with three methods:

* ``act(obs, explore) -> action`` -- the action to take (with exploration noise
  when ``explore``), already inside the action box;
* ``update(batch) -> dict`` -- one gradient step from a :class:`~course.replay.Batch`;
* ``reset_noise()`` -- called at the start of every episode (OU noise restarts).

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
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np
import torch
import torch.nn.functional as F

from course.envs import get_sim_state, make_env
from course.networks import Actor, Critic, TwinCritic, as_tensor
from course.progress import progress
from course.replay import Batch, ReplayBuffer

EVAL_SEED_OFFSET = 10_000  # evaluation environments are seeded with seed + this


@dataclass(frozen=True)
class LoopConfig:
    """The training loop's budget and schedule (shared by DDPG, TD3 and SAC)."""

    total_steps: int = 15_000  # environment steps
    buffer_size: int = 200_000
    batch_size: int = 128
    learning_starts: int = 1_000  # uniformly random actions, no updates, before this step
    train_every: int = 1  # env steps between training rounds
    gradient_steps: int = 1  # agent updates per training round
    eval_every: int = 1_000
    eval_episodes: int = 5
    stop_at: float | None = None  # stop once a mean evaluation return reaches this value
    record_sim_state: bool = False  # keep each observation's simulator state in the buffer
    callback_every: int | None = None  # call callback(step, agent, buffer) every this many steps


@dataclass
class RunResult:
    agent: object
    episode_returns: np.ndarray  # undiscounted return of each training episode
    episode_ends: np.ndarray  # environment step at which each one ended
    eval_steps: np.ndarray
    eval_returns: np.ndarray  # mean deterministic-policy return at each evaluation
    train_seconds: float  # wall time of training, evaluations and callbacks excluded
    update_seconds: float  # the part of train_seconds spent inside agent.update
    solved_step: int | None = None
    solved_seconds: float | None = None
    buffer: ReplayBuffer | None = None
    logs: dict[str, list[float]] = field(default_factory=dict)  # what agent.update returned
    eval_clock: list[float] = field(default_factory=list)  # training seconds at each evaluation


def run_off_policy(env_id: str, agent, config: LoopConfig = LoopConfig(), *, seed: int = 0,
                   callback: Callable | None = None, show_progress: bool = True,
                   desc: str = "training", env_kwargs: dict | None = None) -> RunResult:
    """Train ``agent`` on ``env_id``; see the module docstring for the agent's interface."""
    env_kwargs = env_kwargs or {}
    env = make_env(env_id, seed=seed, **env_kwargs)
    eval_env = make_env(env_id, seed=seed + EVAL_SEED_OFFSET, **env_kwargs)
    obs_dim, act_shape = env.observation_space.shape[0], env.action_space.shape
    obs, _ = env.reset()
    sim_dim = get_sim_state(env).size if config.record_sim_state else None
    buffer = ReplayBuffer(config.buffer_size, obs_dim, act_shape, sim_state_dim=sim_dim, seed=seed)
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high

    returns, ends, eval_steps, eval_returns, eval_clock = [], [], [], [], []
    logs: dict[str, list[float]] = {}
    solved_step = solved_seconds = None
    train_seconds = update_seconds = ep_return = 0.0
    agent.reset_noise()
    steps = range(1, config.total_steps + 1)
    if show_progress:
        steps = progress(steps, desc=desc)
    clock = time.perf_counter()
    for step in steps:
        if step <= config.learning_starts:
            action = rng.uniform(low, high).astype(np.float32)
        else:
            action = agent.act(obs, explore=True)
        sim_state = get_sim_state(env) if config.record_sim_state else None
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, reward, next_obs, terminated, truncated, sim_state)
        ep_return += reward
        obs = next_obs
        if terminated or truncated:
            returns.append(ep_return)
            ends.append(step)
            ep_return = 0.0
            obs, _ = env.reset()
            agent.reset_noise()

        if step > config.learning_starts and step % config.train_every == 0:
            tick = time.perf_counter()
            for _ in range(config.gradient_steps):
                for key, value in agent.update(buffer.sample(config.batch_size)).items():
                    logs.setdefault(key, []).append(value)
            update_seconds += time.perf_counter() - tick

        pause = (step % config.eval_every == 0 or step == config.total_steps,
                 callback is not None and config.callback_every and step % config.callback_every == 0)
        if any(pause):
            train_seconds += time.perf_counter() - clock
            if pause[1]:
                callback(step, agent, buffer)
            if pause[0]:
                score = evaluate(agent, eval_env, config.eval_episodes)
                eval_steps.append(step)
                eval_returns.append(score)
                eval_clock.append(train_seconds)
                if show_progress:
                    steps.set_postfix(eval_return=f"{score:.0f}")
                if config.stop_at is not None and score >= config.stop_at and solved_step is None:
                    solved_step, solved_seconds = step, train_seconds
                    break
            clock = time.perf_counter()
    else:
        train_seconds += time.perf_counter() - clock
    env.close()
    eval_env.close()
    return RunResult(agent, np.array(returns), np.array(ends, dtype=np.int64), np.array(eval_steps),
                     np.array(eval_returns), train_seconds, update_seconds, solved_step, solved_seconds,
                     buffer, logs, eval_clock)


def evaluate(agent, env: gym.Env, n_episodes: int) -> float:
    """Mean undiscounted return of the agent's deterministic policy (no exploration noise)."""
    total = 0.0
    for _ in range(n_episodes):
        obs, _ = env.reset()
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(agent.act(obs, explore=False))
            total += reward
            done = terminated or truncated
    return total / n_episodes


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
    theta: float = 0.15  # OU mean reversion
    dt: float = 1e-2  # OU time step


class _ActorCriticBase:
    """What DDPG and TD3 share: networks, targets, optimisers, acting, exploration."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Box, hidden,
                 actor_lr: float, critic_lr: float, critic_cls, seed: int):
        torch.manual_seed(seed)
        obs_dim, act_dim = observation_space.shape[0], action_space.shape[0]
        self.act_dim = act_dim
        self.actor = Actor(obs_dim, action_space, hidden)
        self.critic = critic_cls(obs_dim, act_dim, hidden)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=actor_lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=critic_lr, fused=True)
        self.low, self.high = action_space.low, action_space.high
        self.half_width = (self.high - self.low) / 2
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator().manual_seed(seed)

    @torch.no_grad()
    def policy(self, obs: np.ndarray) -> np.ndarray:
        return self.actor(as_tensor(obs)).numpy()

    def act(self, obs: np.ndarray, explore: bool) -> np.ndarray:
        action = self.policy(obs)
        if explore:
            action = action + self.half_width * self.exploration_noise()
        return np.clip(action, self.low, self.high).astype(np.float32)

    def exploration_noise(self) -> np.ndarray:
        raise NotImplementedError

    def reset_noise(self) -> None:
        pass

    def value_estimate(self, obs: torch.Tensor) -> torch.Tensor:
        """The critic's estimate of the current policy's value, Q(s, mu(s)), shape (B,)."""
        with torch.no_grad():
            q = self.critic(obs, self.actor(obs))
        return q[0] if isinstance(q, tuple) else q

    def _actor_step(self, actor_loss: Callable, batch: Batch, critic: torch.nn.Module) -> float:
        # the actor's step must leave the critic alone: freezing it also saves its gradient
        self.critic.requires_grad_(False)
        loss = actor_loss(batch, self.actor, critic)
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_opt.step()
        self.critic.requires_grad_(True)
        return loss.item()


class DDPGAgent(_ActorCriticBase):
    """DDPG built from the student's four functions."""

    def __init__(self, observation_space, action_space, *, ou_step: Callable, soft_update: Callable,
                 critic_target: Callable, actor_loss: Callable, config: DDPGConfig = DDPGConfig(),
                 seed: int = 0):
        super().__init__(observation_space, action_space, config.hidden, config.actor_lr, config.critic_lr,
                         Critic, seed)
        self.config = config
        self.ou_step, self.soft_update = ou_step, soft_update
        self.critic_target_fn, self.actor_loss = critic_target, actor_loss
        self.noise_state = np.zeros(self.act_dim)

    def reset_noise(self) -> None:
        self.noise_state = np.zeros(self.act_dim)

    def exploration_noise(self) -> np.ndarray:
        c = self.config
        if c.noise == "gaussian":
            return c.sigma * self.rng.standard_normal(self.act_dim)
        self.noise_state = np.asarray(self.ou_step(self.noise_state, c.theta, 0.0, c.sigma, c.dt, self.rng))
        return self.noise_state

    def update(self, batch: Batch) -> dict[str, float]:
        y = self.critic_target_fn(batch, self.actor_target, self.critic_target, self.config.gamma)
        critic_loss = F.mse_loss(self.critic(batch.obs, batch.action), y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        actor_loss = self._actor_step(self.actor_loss, batch, self.critic)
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


class TD3Agent(_ActorCriticBase):
    """TD3 built from the student's functions: its target, twin loss and delay rule, plus the
    DDPG actor loss and soft update."""

    def __init__(self, observation_space, action_space, *, target: Callable, critic_loss: Callable,
                 delay_rule: Callable, actor_loss: Callable, soft_update: Callable,
                 config: TD3Config = TD3Config(), seed: int = 0):
        super().__init__(observation_space, action_space, config.hidden, config.actor_lr, config.critic_lr,
                         TwinCritic, seed)
        self.config = config
        self.target_fn, self.critic_loss_fn, self.delay_rule = target, critic_loss, delay_rule
        self.actor_loss, self.soft_update = actor_loss, soft_update
        hw = torch.as_tensor(self.half_width, dtype=torch.float32)
        self.noise_std, self.noise_clip = config.policy_noise * hw, config.noise_clip * hw
        self.action_low = torch.as_tensor(self.low, dtype=torch.float32)
        self.action_high = torch.as_tensor(self.high, dtype=torch.float32)
        self.n_critic_updates = 0

    def exploration_noise(self) -> np.ndarray:
        return self.config.exploration_std * self.rng.standard_normal(self.act_dim)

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
            logs["actor_loss"] = self._actor_step(self.actor_loss, batch, self.critic.q1)
            self.soft_update(self.actor_target, self.actor, self.config.tau)
            self.soft_update(self.critic_target, self.critic, self.config.tau)
        return logs


def spaces(env_id: str, **env_kwargs) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    """``(observation_space, action_space)`` of an environment, without keeping it."""
    env = make_env(env_id, **env_kwargs)
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def train_ddpg(env_id: str, *, ou_step, soft_update, critic_target, actor_loss,
               config: DDPGConfig = DDPGConfig(), loop: LoopConfig = LoopConfig(), seed: int = 0,
               **run_kwargs) -> RunResult:
    """DDPG on ``env_id`` with the student's functions; ``run_kwargs`` go to :func:`run_off_policy`."""
    agent = DDPGAgent(*spaces(env_id), ou_step=ou_step, soft_update=soft_update, critic_target=critic_target,
                      actor_loss=actor_loss, config=config, seed=seed)
    return run_off_policy(env_id, agent, loop, seed=seed, **{"desc": "DDPG", **run_kwargs})


def train_td3(env_id: str, *, target, critic_loss, delay_rule, actor_loss, soft_update,
              config: TD3Config = TD3Config(), loop: LoopConfig = LoopConfig(), seed: int = 0,
              **run_kwargs) -> RunResult:
    """TD3 on ``env_id`` with the student's functions; ``run_kwargs`` go to :func:`run_off_policy`."""
    agent = TD3Agent(*spaces(env_id), target=target, critic_loss=critic_loss, delay_rule=delay_rule,
                     actor_loss=actor_loss, soft_update=soft_update, config=config, seed=seed)
    return run_off_policy(env_id, agent, loop, seed=seed, **{"desc": "TD3", **run_kwargs})
