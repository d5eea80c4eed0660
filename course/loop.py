"""The loop layer: what every training loop of the course shares.

Each algorithm is an *agent*; a loop steps environments, asks the agent for
actions and lets it learn. Two loops stand on this module: the replay loop
(:func:`course.replay.run_off_policy`: DQN, DDPG, TD3, SAC) and the rollout loop
(:func:`course.rollout.run_on_policy`: REINFORCE, A2C, PPO). Both report a
:class:`RunResult` and share:

===============================  ==========================================================
:func:`evaluate`                  mean return of a policy; the one evaluation loop
:func:`eval_seed`                 the one evaluation-seed rule: ``seed + EVAL_SEED_OFFSET``
:class:`EpisodeLog`               returns and end steps of the training episodes, N envs wide
:class:`EvalSchedule`             when to evaluate, how long, and when to stop
:class:`Monitor`                  the training clock, evaluation pauses, the stop rule, logs
:class:`RunResult`                one result type: curves, clocks, logs, the trained agent
:func:`train`                     a trainer's common part: the agent for the task's spaces, then its loop
===============================  ==========================================================

Every trainer (``train_dqn``, ``train_ddpg``, ...) takes the same arguments: the
environment id, the student's functions as keywords, ``config`` (the agent's
hyper-parameters), ``loop`` (the loop's budget and schedule:
:class:`course.replay.OffPolicyConfig` or :class:`course.rollout.OnPolicyConfig`),
``seed``, and what the loop takes besides (``callback``, ``show_progress``,
``desc``, ``env_kwargs``).

Time: ``train_seconds`` is wall time of training with evaluations (and
experiment callbacks) kept off the clock, and ``update_seconds`` the part of it
spent learning, so that benchmarks compare training time only. Steps count
environment interactions: with N environments stepped together, one loop
iteration is N steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from course.envs import make_env, spaces
from course.progress import progress

if TYPE_CHECKING:  # the tabular notebooks evaluate without importing torch
    from course.replay import ReplayBuffer

EVAL_SEED_OFFSET = 10_000  # evaluation environments are seeded with seed + this

Action = Any  # an int for a discrete action space, a float32 array (act_dim,) for a box
Policy = Callable[[np.ndarray], Action]  # observation (obs_dim,) -> action, no exploration


def eval_seed(seed: int) -> int:
    """The seed of a run's evaluation environment: apart from its training environment's."""
    return seed + EVAL_SEED_OFFSET


# --------------------------------------------------------------------------- evaluation

def evaluate(policy: Policy, env: gym.Env | str, episodes: int, seed: int | None = None) -> float:
    """Mean undiscounted return of ``policy`` over ``episodes`` whole episodes.

    ``env`` is an environment (kept open: a run evaluates on the same one again and
    again, its episodes continuing one random stream) or an id (made here, seeded
    with ``seed``, and closed). ``seed``, if given, seeds the first reset.
    """
    own = isinstance(env, str)
    if own:
        env = make_env(env, seed=seed)
    try:
        total = 0.0
        for i in range(episodes):
            obs, _ = env.reset(seed=seed if i == 0 and not own else None)
            done = False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(policy(obs))
                total += float(reward)
                done = terminated or truncated
        return total / episodes
    finally:
        if own:
            env.close()


# --------------------------------------------------------------------------- bookkeeping

class EpisodeLog:
    """Undiscounted returns of the training episodes of ``n_envs`` environments, and the
    environment step at which each one ended (the step that reached the end)."""

    def __init__(self, n_envs: int = 1):
        self.running = np.zeros(n_envs)  # return so far of each environment's current episode
        self.returns: list[float] = []
        self.ends: list[int] = []

    def record(self, reward, ended, step: int) -> bool:
        """Add one step's ``reward`` (scalar or (n_envs,)); ``ended`` (same shape) marks the
        episodes that ended with it. Returns whether any did."""
        self.running += reward
        finished = np.flatnonzero(ended)
        for i in finished:
            self.returns.append(float(self.running[i]))
            self.ends.append(step)
            self.running[i] = 0.0
        return finished.size > 0


@dataclass(frozen=True)
class EvalSchedule:
    eval_every: int  # environment steps between evaluations
    eval_episodes: int
    stop_at: float | None  # stop once a mean evaluation return reaches this value


class Monitor:
    """The part of a loop that is not acting or learning: the training clock, the episode
    log, evaluation pauses on a separately seeded environment, the stop rule, the logs and
    the progress bar. A loop calls :meth:`steps`, :meth:`updating`, :meth:`paused` and
    :meth:`evaluate_if_due`, and finally :meth:`result`."""

    def __init__(self, env_id: str, policy: Policy, schedule: EvalSchedule, total_steps: int, *, seed: int,
                 n_envs: int = 1, show_progress: bool = True, desc: str = "training",
                 env_kwargs: dict | None = None):
        self.policy, self.schedule, self.total_steps = policy, schedule, total_steps
        self.eval_env = make_env(env_id, seed=eval_seed(seed), **(env_kwargs or {}))
        self.episodes = EpisodeLog(n_envs)
        self.logs: dict[str, list[float]] = {}
        self.eval_steps: list[int] = []
        self.eval_returns: list[float] = []
        self.eval_clock: list[float] = []
        self.solved_step: int | None = None
        self.solved_seconds: float | None = None
        self.train_seconds = self.update_seconds = 0.0
        self.show_progress, self.desc = show_progress, desc
        self._bar = None
        self._next_eval = schedule.eval_every
        self._last_step = total_steps  # the step the loop ends at (see steps())
        self._clock = time.perf_counter()

    def steps(self, iterations: int, per_iteration: int = 1) -> Iterator[int]:
        """Loop iterations with a progress bar; yields the environment step reached after each
        (``per_iteration`` steps each: the number of environments stepped together). The last one
        is the end of training, for :meth:`evaluate_if_due`, also where ``total_steps`` is not a
        multiple of ``per_iteration`` (the loop stops short of it, at ``iterations * per_iteration``)."""
        self._last_step = iterations * per_iteration
        self._bar = progress(range(1, iterations + 1), desc=self.desc) if self.show_progress else None
        self._clock = time.perf_counter()
        for i in self._bar if self._bar is not None else range(1, iterations + 1):
            yield i * per_iteration
        self.train_seconds += time.perf_counter() - self._clock
        self._clock = time.perf_counter()

    def log(self, values: dict[str, float]) -> None:
        for key, value in values.items():
            self.logs.setdefault(key, []).append(value)

    @contextmanager
    def updating(self):
        """Time spent learning (a subset of the training time)."""
        tick = time.perf_counter()
        yield
        self.update_seconds += time.perf_counter() - tick

    @contextmanager
    def paused(self):
        """Off the training clock (evaluations, experiment callbacks)."""
        self.train_seconds += time.perf_counter() - self._clock
        yield
        self._clock = time.perf_counter()

    def evaluate_if_due(self, step: int) -> bool:
        """Evaluate when ``step`` reached the next multiple of ``eval_every`` or the end of
        training (so the final policy is always evaluated); returns True when the run should stop
        (the stop rule fired)."""
        if step < self._next_eval and step < min(self.total_steps, self._last_step):
            return False
        while self._next_eval <= step:
            self._next_eval += self.schedule.eval_every
        with self.paused():
            score = evaluate(self.policy, self.eval_env, self.schedule.eval_episodes)
            self.eval_steps.append(step)
            self.eval_returns.append(score)
            self.eval_clock.append(self.train_seconds)
            if self._bar is not None:
                self._bar.set_postfix(eval_return=f"{score:.0f}")
        stop_at = self.schedule.stop_at
        if stop_at is not None and score >= stop_at and self.solved_step is None:
            self.solved_step, self.solved_seconds = step, self.train_seconds
            return True
        return False

    def result(self, agent: object, buffer: ReplayBuffer | None = None) -> RunResult:
        self.eval_env.close()
        if self._bar is not None:
            self._bar.close()
        return RunResult(agent, np.array(self.episodes.returns), np.array(self.episodes.ends, dtype=np.int64),
                         np.array(self.eval_steps, dtype=np.int64), np.array(self.eval_returns),
                         self.train_seconds, self.update_seconds, self.solved_step, self.solved_seconds,
                         buffer, self.logs, self.eval_clock)


@dataclass
class RunResult:
    """What every loop returns."""

    agent: object  # the trained agent
    episode_returns: np.ndarray  # (E,) undiscounted return of each training episode, in the order they ended
    episode_ends: np.ndarray  # (E,) int64 environment step at which each one ended
    eval_steps: np.ndarray  # (K,) int64 environment step of each evaluation
    eval_returns: np.ndarray  # (K,) mean return of the policy without exploration at each
    train_seconds: float  # wall time of training, evaluations and callbacks excluded
    update_seconds: float  # the part of train_seconds spent learning
    solved_step: int | None = None  # the evaluation step whose return first reached stop_at
    solved_seconds: float | None = None  # training seconds until then
    buffer: ReplayBuffer | None = None  # the replay buffer (off-policy loops)
    logs: dict[str, list[float]] = field(default_factory=dict)  # what the learning steps returned
    eval_clock: list[float] = field(default_factory=list)  # training seconds at each evaluation

    def returns_on_grid(self, grid: np.ndarray) -> np.ndarray:
        """Training-episode returns as a step function of environment steps, read at ``grid``
        (the return of the last episode finished by then; 0 before the first one)."""
        idx = np.searchsorted(self.episode_ends, grid, side="right") - 1
        return np.where(idx >= 0, self.episode_returns[np.maximum(idx, 0)], 0.0)

    def first_step_above(self, level: float) -> int | None:
        """The first evaluation step whose return reached ``level`` (None if none did)."""
        hits = np.flatnonzero(self.eval_returns >= level)
        return int(self.eval_steps[hits[0]]) if hits.size else None

    def seconds_to(self, level: float) -> float | None:
        """Training seconds until the first evaluation at or above ``level`` (None if none)."""
        hits = np.flatnonzero(self.eval_returns >= level)
        return float(self.eval_clock[hits[0]]) if hits.size else None


def train(run_loop: Callable[..., RunResult], env_id: str, make_agent: Callable[[gym.Space, gym.Space], object],
          loop: object, *, seed: int, name: str, **run_kwargs) -> RunResult:
    """What every trainer does once its agent's arguments are bound: ``make_agent(observation_space,
    action_space)`` for ``env_id`` (made with the run's ``env_kwargs``), then ``run_loop(env_id, agent, loop,
    seed=seed, **run_kwargs)``, with ``desc=name`` unless ``run_kwargs`` has a ``desc``."""
    agent = make_agent(*spaces(env_id, **(run_kwargs.get("env_kwargs") or {})))
    return run_loop(env_id, agent, loop, seed=seed, **{"desc": name, **run_kwargs})
