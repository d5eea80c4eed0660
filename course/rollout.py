"""Rollouts: T steps of N environments stepped together, and the rollout loop that collects them.

An on-policy learner (A2C, PPO) does not replay old experience: it collects a
fresh batch with its current policy, learns from it and throws it away. The
batch is a :class:`Rollout`, a grid of ``(T, N)`` steps: row ``t`` holds what
each of the N environments did at its ``t``-th step of this rollout.

Three details decide whether the advantages computed from it are right:

* ``terminated`` and ``truncated`` are kept apart. A terminal next state is worth
  0; a time limit cuts an episode whose future is still worth ``V(s')``
  (CleanRL's PPO merges them, ``next_done = np.logical_or(terminations,
  truncations)``, and so bootstraps a time-limited CartPole episode from 0; this
  course does not).
* ``next_values[t, i]`` is the critic's value of the *real* next observation of
  step ``(t, i)``. Inside an episode that is ``values[t + 1, i]``; on the last
  row it is the value of the observation the next rollout starts from; and
  where the episode ended at ``(t, i)`` it is the value of that episode's final
  observation, not of the first observation of the next episode (which is what
  the vector environment hands back there).
* Every stored step is a real transition. Gymnasium 1.x vector environments
  reset a finished sub-environment on the *next* step by default
  (``AutoresetMode.NEXT_STEP``): that step ignores the action, returns the new
  episode's first observation with reward 0, and would have to be masked out of
  every loss. :func:`make_vector_env` asks for ``AutoresetMode.SAME_STEP``
  instead: the step that ends an episode already returns the next episode's
  first observation, with the real final one in ``info["final_obs"]``
  (Gymnasium 1.4, ``gymnasium.vector.AutoresetMode``). So no step is wasted, and
  no mask is needed.

Shapes: ``obs (T, N, obs_dim)``; actions ``(T, N)`` int64 (discrete) or
``(T, N, act_dim)`` float32 (continuous); everything else ``(T, N)`` float32.

The rollout loop, :func:`run_on_policy`, steps N environments together
(:func:`make_vector_env`) for T steps with an :class:`OnPolicyAgent`'s current
stochastic policy, hands the ``(T, N)`` :class:`Rollout` to ``agent.update`` and
throws it away; then it collects the next one. Steps count environment
interactions: one iteration is ``N * T`` of them, with N, T and the budget in an
:class:`OnPolicyConfig`. Evaluations of ``agent.policy`` (the most likely action,
no sampling) and the stop rule are :class:`course.loop.Monitor`'s, as in the
replay loop, and the result is the same :class:`course.loop.RunResult`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import gymnasium as gym
import numpy as np
import torch

from course.envs import make_env
from course.loop import EvalSchedule, Monitor, RunResult


class Rollout(NamedTuple):
    """``T`` steps of ``N`` environments, as torch tensors (float32 unless said otherwise)."""

    obs: torch.Tensor  # (T, N, obs_dim) s_t, the observation the action was chosen in
    actions: torch.Tensor  # (T, N) int64, or (T, N, act_dim): a_t as sampled (before any clip to the box)
    log_probs: torch.Tensor  # (T, N) log pi_theta(a_t | s_t) at collection time
    values: torch.Tensor  # (T, N) V_phi(s_t) at collection time
    rewards: torch.Tensor  # (T, N) r_t, the reward of step t
    terminated: torch.Tensor  # (T, N) 1.0 where s_{t+1} is terminal: its value is 0
    truncated: torch.Tensor  # (T, N) 1.0 where a time limit ended the episode at step t: s_{t+1} keeps its value
    next_values: torch.Tensor  # (T, N) V_phi of the real next observation s_{t+1} (see the module docstring)

    def flat(self) -> Rollout:
        """The same steps as one batch of ``T * N`` (PPO's minibatches index into it)."""
        return Rollout(*(x.reshape(-1, *x.shape[2:]) for x in self))  # (T, N, ...) -> (T * N, ...)


def make_vector_env(env_id: str, n_envs: int, seed: int, **env_kwargs) -> gym.vector.SyncVectorEnv:
    """``n_envs`` copies of ``env_id`` stepped one after the other in this process, reset in the same
    step an episode ends (``AutoresetMode.SAME_STEP``: see the module docstring). Environment ``i``'s
    first reset is seeded with ``seed + i``, its action space with ``seed + i`` too.

    Sync, not Async: on a laptop's few cores, one process per CartPole costs far more in
    inter-process traffic than the physics it runs (4-8x slower here).
    """
    def factory(i: int) -> Callable[[], gym.Env]:
        return lambda: make_env(env_id, seed=seed + i, **env_kwargs)

    return gym.vector.SyncVectorEnv([factory(i) for i in range(n_envs)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


class RolloutBuffer:
    """Preallocated ``(T, N)`` storage that :func:`collect` fills row by row and hands out as a
    :class:`Rollout`. Also keeps, per step, the episode step count of each environment (``phase``,
    0 at an episode's first step), which the notebooks use to measure how alike the N rows are."""

    def __init__(self, n_steps: int, n_envs: int, obs_dim: int, action_shape: tuple[int, ...] = ()):
        T, N = n_steps, n_envs
        self.obs = torch.zeros(T, N, obs_dim)
        discrete = action_shape == ()
        self.actions = torch.zeros(T, N, *action_shape, dtype=torch.int64 if discrete else torch.float32)
        self.log_probs, self.values, self.rewards = torch.zeros(T, N), torch.zeros(T, N), torch.zeros(T, N)
        self.terminated, self.truncated, self.next_values = torch.zeros(T, N), torch.zeros(T, N), torch.zeros(T, N)
        self.phase = np.zeros((T, N), dtype=np.int64)
        self.final_obs: list[tuple[int, int, np.ndarray]] = []  # (t, i, s_{t+1}) of the episodes that ended

    def rollout(self) -> Rollout:
        return Rollout(self.obs, self.actions, self.log_probs, self.values, self.rewards, self.terminated,
                       self.truncated, self.next_values)


# act(obs (N, obs_dim)) -> (actions, log_probs (N,), values (N,)) and value(obs (M, obs_dim)) -> (M,), no grad
ActFn = Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor, torch.Tensor]]
ValueFn = Callable[[torch.Tensor], torch.Tensor]


class EnvState:
    """What carries over from one rollout to the next: the current observations and each
    environment's step count within its episode."""

    def __init__(self, obs: np.ndarray):
        self.obs = obs  # (N, obs_dim)
        self.phase = np.zeros(len(obs), dtype=np.int64)


@torch.no_grad()
def collect(envs: gym.vector.VectorEnv, state: EnvState, buffer: RolloutBuffer, act: ActFn, value: ValueFn,
            to_env: Callable[[torch.Tensor], np.ndarray],
            on_step: Callable[[np.ndarray, np.ndarray], None] | None = None) -> Rollout:
    """Step ``envs`` ``T`` times with ``act``'s actions and fill ``buffer``; returns its :class:`Rollout`.

    ``to_env`` turns the sampled actions into what the environments accept (a clip to the box for
    continuous actions); the rollout keeps the sampled ones, whose log-probabilities it stores.
    ``on_step(rewards (N,), ended (N,))`` sees every step (the episode log).
    """
    T = buffer.obs.shape[0]
    buffer.final_obs.clear()
    for t in range(T):
        obs = torch.as_tensor(state.obs, dtype=torch.float32)  # (N, obs_dim); HalfCheetah's are float64
        actions, log_probs, values = act(obs)
        next_obs, rewards, terminated, truncated, info = envs.step(to_env(actions))
        buffer.obs[t], buffer.actions[t], buffer.log_probs[t], buffer.values[t] = obs, actions, log_probs, values
        buffer.rewards[t] = torch.as_tensor(rewards, dtype=torch.float32)
        buffer.terminated[t] = torch.as_tensor(terminated, dtype=torch.float32)
        buffer.truncated[t] = torch.as_tensor(truncated, dtype=torch.float32)
        buffer.phase[t] = state.phase
        ended = terminated | truncated
        for i in np.flatnonzero(ended):  # SAME_STEP: next_obs[i] already starts the next episode
            buffer.final_obs.append((t, int(i), info["final_obs"][i]))
        state.phase = np.where(ended, 0, state.phase + 1)
        if on_step is not None:
            on_step(rewards, ended)
        state.obs = next_obs
    # V(s_{t+1}): the next row's value inside an episode, then the last row and the ended episodes
    buffer.next_values[:-1] = buffer.values[1:]
    buffer.next_values[-1] = value(torch.as_tensor(state.obs, dtype=torch.float32))
    if buffer.final_obs:
        rows, cols, finals = zip(*buffer.final_obs)
        final = torch.as_tensor(np.stack(finals), dtype=torch.float32)  # (E, obs_dim)
        buffer.next_values[list(rows), list(cols)] = value(final)
    return buffer.rollout()


def stagger(envs: gym.vector.SyncVectorEnv, state: EnvState, max_steps: int, rng: np.random.Generator) -> None:
    """Desynchronise the environments before training: environment ``i`` first plays
    ``k_i ~ Uniform{0, ..., max_steps - 1}`` uniformly random actions (not training data, not counted
    as training steps), so that the N workers are at different points of their episodes (seed 003's
    quiz: workers that all start together see the same phase of the episode at the same time).

    It steps the sub-environments of the :class:`~gymnasium.vector.SyncVectorEnv` one by one (and
    resets one whose episode ends, as SAME_STEP autoreset would), then updates ``state``."""
    if max_steps <= 1:
        return
    for i, k in enumerate(rng.integers(0, max_steps, size=envs.num_envs)):
        env = envs.envs[i]
        for _ in range(int(k)):
            obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
            state.phase[i] += 1
            if terminated or truncated:
                obs, _ = env.reset()
                state.phase[i] = 0
            state.obs[i] = obs


# --------------------------------------------------------------------------- the rollout loop

@dataclass(frozen=True)
class OnPolicyConfig:
    """The rollout loop's budget and schedule (shared by REINFORCE, A2C and PPO; each has its defaults)."""

    n_envs: int = 16  # N, the workers stepped together
    n_steps: int = 8  # T, steps per worker per rollout
    total_steps: int = 100_000  # environment interactions (N * T per rollout)
    stagger: int = 0  # > 1: each worker first plays Uniform{0..stagger-1} random steps (:func:`stagger`)
    eval_every: int = 5_000  # environment steps between evaluations
    eval_episodes: int = 5
    stop_at: float | None = None  # stop once a mean evaluation return reaches this value


class OnPolicyAgent(Protocol):
    """What an agent of the rollout loop implements (REINFORCE, A2C and PPO, through
    :class:`course.actor_critic.ActorCriticAgent`)."""

    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(N, obs_dim) -> sampled actions, their log-probabilities (N,), the values V(s) (N,)."""

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """(M, obs_dim) -> V(s), (M,)."""

    def to_env(self, actions: torch.Tensor) -> np.ndarray:
        """Sampled actions as the vector environment takes them (clipped to the box)."""

    def policy(self, obs: np.ndarray):
        """One observation -> the action evaluation plays (the most likely one)."""

    def update(self, rollout: Rollout) -> dict[str, float]:
        """Learn from one rollout; returns the numbers to log."""


def run_on_policy(env_id: str, agent: OnPolicyAgent, loop: OnPolicyConfig = OnPolicyConfig(), *, seed: int = 0,
                  callback: Callable[[int, OnPolicyAgent, Rollout, RolloutBuffer], None] | None = None,
                  show_progress: bool = True, desc: str = "training", env_kwargs: dict | None = None) -> RunResult:
    """Train ``agent`` on ``loop.n_envs`` copies of ``env_id``: collect ``loop.n_steps`` steps of each
    (after ``loop.stagger``: :func:`stagger`), update, repeat, for ``total_steps // (n_envs * n_steps)``
    updates. ``callback(step, agent, rollout, buffer)`` sees each rollout before the update, off the
    clock (the buffer also has each step's ``phase``). Evaluations and the stop rule as in
    :func:`course.replay.run_off_policy`."""
    n_envs, n_steps, total_steps = loop.n_envs, loop.n_steps, loop.total_steps
    schedule = EvalSchedule(loop.eval_every, loop.eval_episodes, loop.stop_at)
    envs = make_vector_env(env_id, n_envs, seed, **(env_kwargs or {}))
    obs, _ = envs.reset()  # each sub-environment's first reset is seeded (make_vector_env)
    state = EnvState(obs)
    stagger(envs, state, loop.stagger, np.random.default_rng(seed))
    single = envs.single_action_space
    buffer = RolloutBuffer(n_steps, n_envs, envs.single_observation_space.shape[0], single.shape)
    per_iteration = n_envs * n_steps
    monitor = Monitor(env_id, agent.policy, schedule, total_steps, seed=seed, n_envs=n_envs,
                      show_progress=show_progress, desc=desc, env_kwargs=env_kwargs)
    done_steps = 0

    def on_step(rewards, ended):
        nonlocal done_steps
        done_steps += n_envs
        monitor.episodes.record(rewards, ended, done_steps)

    for step in monitor.steps(total_steps // per_iteration, per_iteration):
        rollout = collect(envs, state, buffer, agent.act, agent.value, agent.to_env, on_step)
        if callback is not None:
            with monitor.paused():
                callback(step, agent, rollout, buffer)
        with monitor.updating():
            monitor.log(agent.update(rollout))
        if monitor.evaluate_if_due(step):
            break
    envs.close()
    return monitor.result(agent)
