"""What the course's tests share: one torch thread, and a tiny environment whose numbers are known by hand."""

import gymnasium as gym
import numpy as np
import pytest
import torch

from course.rollout import EnvState, RolloutBuffer, collect


@pytest.fixture(autouse=True)
def one_thread():
    # Small networks, batches of a few observations: extra torch threads only add overhead (and wait on a
    # busy machine).
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


class Counter(gym.Env):
    """obs = (k, column): k steps into the episode. Reward k + 1 (1, 2, 3, ...). Terminates when k
    reaches ``term_at`` (None: never; a TimeLimit around it truncates instead)."""

    observation_space = gym.spaces.Box(-1e3, 1e3, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, column: int, term_at: int | None):
        self.column, self.term_at, self.k = column, term_at, 0

    def _obs(self):
        return np.array([self.k, self.column], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.k = 0
        return self._obs(), {}

    def step(self, action):
        reward = float(self.k + 1)
        self.k += 1
        return self._obs(), reward, self.term_at is not None and self.k >= self.term_at, False, {}


def hand_critic(obs: torch.Tensor) -> torch.Tensor:
    """The hand-made critic: V(k, column) = 10 + k + 100 * column."""
    return 10 + obs[:, 0] + 100 * obs[:, 1]


@pytest.fixture
def counter_rollout():
    """``make(value=hand_critic, T=5) -> (rollout, buffer)``: T steps of two Counter workers stepped together
    (column 0 terminates after 3 steps; column 1 is cut by a 2-step time limit), action 0 with
    log-probability 0, the values and next values from ``value``."""
    made = []

    def make(value=hand_critic, T: int = 5):
        envs = gym.vector.SyncVectorEnv([lambda: Counter(0, term_at=3),
                                         lambda: gym.wrappers.TimeLimit(Counter(1, term_at=None), 2)],
                                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)
        made.append(envs)
        state = EnvState(envs.reset(seed=0)[0])
        buffer = RolloutBuffer(T, 2, obs_dim=2)
        act = lambda obs: (torch.zeros(len(obs), dtype=torch.int64), torch.zeros(len(obs)), value(obs))  # noqa: E731
        return collect(envs, state, buffer, act, value, lambda a: a.numpy()), buffer

    yield make
    for envs in made:
        envs.close()
