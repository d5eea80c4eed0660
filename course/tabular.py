"""Tabular TD control: one loop for Q-learning and SARSA.

The loop runs episodes in a Gymnasium environment with discrete states and
actions; the student supplies the two holes:

* ``act(q_values (A,), epsilon, rng) -> action`` -- epsilon-greedy selection;
* ``update(Q (S, A), transition, alpha, gamma) -> td_error`` for Q-learning, or
  ``update(Q, transition, next_action, alpha, gamma) -> td_error`` for SARSA;
  both change ``Q[s, a]`` in place.

Pitfall flagged once, here: Gymnasium returns ``terminated`` (the MDP reached a
terminal state: the future is worth 0) and ``truncated`` (a time limit cut the
episode: the future is worth what it always was). A :class:`Transition` carries
both, and only ``terminated`` may stop the bootstrap.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import gymnasium as gym
import numpy as np

from course.loop import evaluate
from course.progress import progress


class Transition(NamedTuple):
    """One environment step ``(s, a, r, s')`` with both episode-end flags."""

    state: int
    action: int
    reward: float
    next_state: int
    terminated: bool  # s' is terminal: do not bootstrap
    truncated: bool  # the episode was cut by a time limit: s' still has a value


Act = Callable[[np.ndarray, float, np.random.Generator], int]


@dataclass(frozen=True)
class TDConfig:
    """Hyper-parameters of tabular TD control (defaults: Sutton & Barto 2018, Example 6.6)."""

    n_episodes: int = 500  # training episodes
    alpha: float = 0.5  # step size; Example 6.6 (cliff walking) uses 0.5
    gamma: float = 1.0  # discount; the cliff is an undiscounted episodic task
    epsilon: float = 0.1  # exploration rate of the behaviour policy, constant
    epsilon_decay_to: float | None = None  # if set, epsilon decays linearly to this value


@dataclass(frozen=True)
class TDResult:
    Q: np.ndarray  # (S, A) final action values
    returns: np.ndarray  # (n_episodes,) undiscounted return of each training episode
    lengths: np.ndarray  # (n_episodes,) steps per training episode


def run_td_control(env: gym.Env, update: Callable, act: Act, config: TDConfig = TDConfig(), *,
                   sarsa: bool = False, seed: int = 0, show_progress: bool = True) -> TDResult:
    """Train a Q-table with the student's ``update`` and ``act``.

    ``sarsa=False`` calls ``update(Q, t, alpha, gamma)`` (off-policy Q-learning);
    ``sarsa=True`` first picks the next action with ``act`` and calls
    ``update(Q, t, next_action, alpha, gamma)`` (on-policy SARSA), then takes
    that very action, as SARSA requires.
    """
    rng = np.random.default_rng(seed)
    n_states, n_actions = env.observation_space.n, env.action_space.n
    Q = np.zeros((n_states, n_actions))
    returns = np.zeros(config.n_episodes)
    lengths = np.zeros(config.n_episodes, dtype=np.int64)
    episodes = range(config.n_episodes)
    if show_progress:
        episodes = progress(episodes, desc="SARSA" if sarsa else "Q-learning")
    for episode in episodes:
        epsilon = _epsilon_at(config, episode)
        s, _ = env.reset(seed=seed if episode == 0 else None)
        a = int(act(Q[s], epsilon, rng))
        done = False
        while not done:
            s2, r, terminated, truncated, _ = env.step(a)
            t = Transition(int(s), a, float(r), int(s2), bool(terminated), bool(truncated))
            if sarsa:
                a2 = int(act(Q[s2], epsilon, rng))
                update(Q, t, a2, config.alpha, config.gamma)
            else:
                update(Q, t, config.alpha, config.gamma)
                a2 = int(act(Q[s2], epsilon, rng))
            returns[episode] += r
            lengths[episode] += 1
            s, a = s2, a2
            done = terminated or truncated  # either ends the *episode*; only one ends the bootstrap
    return TDResult(Q, returns, lengths)


def _epsilon_at(config: TDConfig, episode: int) -> float:
    if config.epsilon_decay_to is None:
        return config.epsilon
    frac = episode / max(1, config.n_episodes - 1)
    return config.epsilon + frac * (config.epsilon_decay_to - config.epsilon)


def greedy_return(env: gym.Env, Q: np.ndarray, n_episodes: int = 1, seed: int = 0) -> float:
    """Mean undiscounted return of the greedy policy argmax_a Q(s, a) over ``n_episodes``
    episodes, the first reset seeded with ``seed`` (:func:`course.loop.evaluate`)."""
    return evaluate(lambda s: int(np.argmax(Q[s])), env, n_episodes, seed=seed)


def greedy_path(env: gym.Env, Q: np.ndarray, seed: int = 0) -> list[int]:
    """The states visited by the greedy policy in one episode (start included)."""
    s, _ = env.reset(seed=seed)
    path, done = [int(s)], False
    while not done:
        s, _, terminated, truncated, _ = env.step(int(np.argmax(Q[s])))
        path.append(int(s))
        done = terminated or truncated
    return path
