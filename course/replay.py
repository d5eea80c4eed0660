"""Experience replay: a fixed-size ring buffer of transitions, sampled uniformly.

Off-policy deep RL (DQN, DDPG, TD3, SAC) trains on mini-batches drawn from the
agent's recent past rather than on the transition it has just seen: consecutive
transitions are strongly correlated, and stochastic gradient descent assumes
roughly independent samples. The buffer stores NumPy arrays (cheap to write
one row at a time) and hands out torch tensors (what the losses consume).

A :class:`Batch` keeps ``terminated`` and ``truncated`` apart, as Gymnasium
does. ``next_obs`` is always the real next observation, also when a time limit
cut the episode, so a truncated transition can still be bootstrapped.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch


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
