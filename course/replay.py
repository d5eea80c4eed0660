"""Experience replay: a ring buffer of transitions, sampled uniformly, and the replay loop that fills it.

Off-policy deep RL (DQN, DDPG, TD3, SAC) trains on mini-batches drawn from the
agent's recent past rather than on the transition it has just seen: consecutive
transitions are strongly correlated, and stochastic gradient descent assumes
roughly independent samples. The buffer stores NumPy arrays (cheap to write
one row at a time) and hands out torch tensors (what the losses consume).

A :class:`Batch` keeps ``terminated`` and ``truncated`` apart, as Gymnasium
does. ``next_obs`` is always the real next observation, also when a time limit
cut the episode, so a truncated transition can still be bootstrapped.

The replay loop, :func:`run_off_policy`, trains an :class:`OffPolicyAgent` (DQN, DDPG,
TD3, SAC) from such a buffer, with the budget and schedule of an :class:`OffPolicyConfig`;
evaluations, the stop rule and the result are :mod:`course.loop`'s.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import gymnasium as gym
import numpy as np
import torch

from course.envs import get_sim_state, make_env
from course.loop import Action, EvalSchedule, Monitor, RunResult


class Batch(NamedTuple):
    """A mini-batch of ``B`` transitions (all float32 tensors except discrete actions)."""

    obs: torch.Tensor  # (B, obs_dim)
    action: torch.Tensor  # (B,) int64 for discrete actions, (B, act_dim) float32 for continuous ones
    reward: torch.Tensor  # (B,)
    next_obs: torch.Tensor  # (B, obs_dim)
    terminated: torch.Tensor  # (B,) 1.0 where next_obs is terminal: its value is 0
    truncated: torch.Tensor  # (B,) 1.0 where a time limit ended the episode: next_obs keeps its value


class ReplayBuffer:
    """Ring buffer of the last ``capacity`` transitions.

    ``action_shape=()`` stores discrete actions (int64); a tuple such as ``(6,)``
    stores continuous ones (float32). ``sim_state_dim`` optionally stores the
    simulator state that produced each ``obs`` (see :func:`course.envs.get_sim_state`),
    which experiments use to restart the environment from replayed states.
    """

    def __init__(self, capacity: int, obs_dim: int, action_shape: tuple[int, ...] = (), *,
                 sim_state_dim: int | None = None, seed: int = 0):
        self.capacity = int(capacity)
        self.obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros((capacity, obs_dim), dtype=np.float32)
        discrete = action_shape == ()
        self.action = np.zeros((capacity, *action_shape), dtype=np.int64 if discrete else np.float32)
        self.reward = np.zeros(capacity, dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.truncated = np.zeros(capacity, dtype=np.float32)
        self.sim_state = None if sim_state_dim is None else np.zeros((capacity, sim_state_dim))
        self.rng = np.random.default_rng(seed)
        self._next = 0  # where the next transition goes
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs, action, reward: float, next_obs, terminated: bool, truncated: bool,
            sim_state=None) -> None:
        i = self._next
        self.obs[i] = obs
        self.action[i] = action
        self.reward[i] = reward
        self.next_obs[i] = next_obs
        self.terminated[i] = terminated
        self.truncated[i] = truncated
        if self.sim_state is not None:
            self.sim_state[i] = sim_state
        self._next = (i + 1) % self.capacity  # overwrite the oldest transition once full
        self.size = min(self.size + 1, self.capacity)

    def sample_indices(self, batch_size: int) -> np.ndarray:
        """``batch_size`` indices drawn uniformly, with replacement, from what is stored."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        return self.rng.integers(0, self.size, size=batch_size)

    def sample(self, batch_size: int) -> Batch:
        return self.batch(self.sample_indices(batch_size))

    def batch(self, idx: np.ndarray) -> Batch:
        """The transitions at ``idx`` as a :class:`Batch` of tensors."""
        return Batch(torch.from_numpy(self.obs[idx]), torch.from_numpy(self.action[idx]),
                     torch.from_numpy(self.reward[idx]), torch.from_numpy(self.next_obs[idx]),
                     torch.from_numpy(self.terminated[idx]), torch.from_numpy(self.truncated[idx]))


# --------------------------------------------------------------------------- the replay loop

class OffPolicyAgent(Protocol):
    """What an agent of the replay loop implements (DQN, DDPG, TD3 and SAC).

    The loop owns the environment, the replay buffer, the warm-up of random
    actions and the schedule; the agent owns its networks and optimisers.
    """

    def act(self, obs: np.ndarray, step: int) -> Action:
        """The behaviour policy's action at environment step ``step`` (1-based), exploration
        included (epsilon-greedy, noise, sampling), inside the action space."""

    def policy(self, obs: np.ndarray) -> Action:
        """The action of the policy being learned, without exploration: what evaluation runs."""

    def update(self, batch: Batch) -> dict[str, float]:
        """One gradient step from a mini-batch; returns the numbers to log (losses, ...)."""

    def episode_start(self) -> None:
        """Called when a training episode starts (OU noise restarts here)."""


@dataclass(frozen=True)
class OffPolicyConfig:
    """The replay loop's budget and schedule (shared by DQN, DDPG, TD3 and SAC)."""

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


def random_action(space: gym.Space, rng: np.random.Generator) -> Action:
    """A uniformly random action (the warm-up's), drawn from the loop's ``rng``."""
    if isinstance(space, gym.spaces.Discrete):
        return int(rng.integers(space.n))
    return rng.uniform(space.low, space.high).astype(np.float32)


def run_off_policy(env_id: str, agent: OffPolicyAgent, loop: OffPolicyConfig = OffPolicyConfig(), *, seed: int = 0,
                   callback: Callable | None = None, show_progress: bool = True, desc: str = "training",
                   env_kwargs: dict | None = None, rng: np.random.Generator | None = None) -> RunResult:
    """Train ``agent`` on ``env_id`` from a replay buffer.

    Every step: a random action during the warm-up (``learning_starts`` steps, drawn
    from ``rng``, by default one seeded with ``seed``), then ``agent.act``; the
    transition goes into the buffer; every ``train_every`` steps ``gradient_steps``
    calls of ``agent.update`` on uniformly sampled mini-batches; evaluations of
    ``agent.policy`` every ``eval_every`` steps, off the clock.
    """
    env = make_env(env_id, seed=seed, **(env_kwargs or {}))
    obs_dim = env.observation_space.shape[0]
    obs, _ = env.reset()
    sim_dim = get_sim_state(env).size if loop.record_sim_state else None
    buffer = ReplayBuffer(loop.buffer_size, obs_dim, env.action_space.shape, sim_state_dim=sim_dim, seed=seed)
    rng = np.random.default_rng(seed) if rng is None else rng
    schedule = EvalSchedule(loop.eval_every, loop.eval_episodes, loop.stop_at)
    monitor = Monitor(env_id, agent.policy, schedule, loop.total_steps, seed=seed, show_progress=show_progress,
                      desc=desc, env_kwargs=env_kwargs)
    agent.episode_start()
    for step in monitor.steps(loop.total_steps):
        if step <= loop.learning_starts:
            action = random_action(env.action_space, rng)
        else:
            action = agent.act(obs, step)
        sim_state = get_sim_state(env) if loop.record_sim_state else None
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, reward, next_obs, terminated, truncated, sim_state)
        obs = next_obs  # the real next observation is stored above, also when the episode ends here
        if monitor.episodes.record(reward, terminated or truncated, step):
            obs, _ = env.reset()
            agent.episode_start()

        if step > loop.learning_starts and step % loop.train_every == 0:
            with monitor.updating():
                for _ in range(loop.gradient_steps):
                    monitor.log(agent.update(buffer.sample(loop.batch_size)))

        if callback is not None and loop.callback_every and step % loop.callback_every == 0:
            with monitor.paused():
                callback(step, agent, buffer)
        if monitor.evaluate_if_due(step):
            break
    env.close()
    return monitor.result(agent, buffer)
