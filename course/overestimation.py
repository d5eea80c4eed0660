"""Overestimation bias of an actor-critic's value estimate (Fujimoto et al., 2018, Section 4.1, Fig. 1).

While an agent trains, a :class:`BiasProbe` (the training loop's callback) now
and then draws states ``s`` from the replay buffer and compares, on the same
states,

* the **estimate**: the critic's value of the current policy, ``Q(s, mu(s))``
  (:func:`course.ddpg.value_estimate`; for TD3 that is ``Q_1``), with
* the **true value**: the discounted return of the current deterministic
  policy (no exploration noise) started from ``s``, by Monte Carlo.

A replayed observation alone does not let us restart the environment there, so
the loop also stores the simulator state behind each observation
(``OffPolicyConfig(record_sim_state=True)``; see :func:`course.envs.get_sim_state`).
The probe restores it in one of ``n_states`` environments, and all of them are
rolled out in lockstep, one batched actor forward per time step. Pendulum and
the policy are deterministic, so one rollout per state is its exact value; in
MuJoCo it is exact up to the solver's warm start.

**Horizon.** The environments are stepped through ``env.unwrapped``, without
the time limit: the critic bootstraps through time-limit truncations, so it
estimates the infinite-horizon discounted value, and a rollout cut at the
episode's time limit would measure something else. Pendulum and HalfCheetah
never terminate, so a rollout is cut after ``horizon`` steps instead (and stops
earlier at ``terminated`` in an environment that can end). The missing tail is
at most ``gamma**horizon * max|r| / (1 - gamma)``: for Pendulum (``|r| <=
16.3``), gamma = 0.99 and 400 steps that is 0.018 * 1630 = 29, against values
of several hundred; in practice far less, because a policy that has learned to
balance collects rewards near 0 long before step 400. The truncation can only
raise Pendulum's measured true value (its rewards are never positive), so it
makes the measured bias smaller, never larger.

:func:`run_bias_experiment` trains several algorithms over several seeds with a
probe attached and returns the curves; :func:`plot_bias` draws them as in the
paper's figure (estimate solid, true value dashed).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import matplotlib.pyplot as plt
import numpy as np
import torch

from course.ddpg import value_estimate
from course.envs import make_env, set_sim_state
from course.loop import RunResult
from course.plotting import percentile_band
from course.replay import OffPolicyConfig
from course.seeds import run_seeds


def truncation_bound(gamma: float, horizon: int, max_abs_reward: float) -> float:
    """Largest possible size of the discounted return left out after ``horizon`` steps."""
    return gamma ** horizon * max_abs_reward / (1.0 - gamma)


# --------------------------------------------------------------------------- environment pools

class EnvPool:
    """``n`` copies of an environment, restored to given simulator states and stepped together.

    Any environment that :func:`course.envs.set_sim_state` supports works; each
    copy is stepped through ``env.unwrapped`` (no time limit).
    """

    def __init__(self, env_id: str, n: int, *, seed: int = 0, env_kwargs: dict | None = None):
        self.envs = [make_env(env_id, seed=seed + i, **(env_kwargs or {})) for i in range(n)]
        for env in self.envs:
            env.reset()  # MuJoCo needs its data initialised once; later we only restore states

    def __len__(self) -> int:
        return len(self.envs)

    def restore(self, sim_states: np.ndarray) -> np.ndarray:
        """Put copy ``i`` into ``sim_states[i]``; returns the observations, (n, obs_dim) float32."""
        return np.stack([set_sim_state(env, s) for env, s in zip(self.envs, sim_states)]).astype(np.float32)

    def step(self, actions: np.ndarray, active: np.ndarray):
        """Step the copies where ``active`` is True with ``actions`` (n, act_dim); the others
        are left alone (their reward is 0). Returns obs (n, obs_dim), rewards (n,), terminated (n,)."""
        obs = np.zeros((len(self), self.envs[0].observation_space.shape[0]), dtype=np.float32)
        rewards = np.zeros(len(self))
        terminated = np.zeros(len(self), dtype=bool)
        for i in np.flatnonzero(active):
            obs[i], rewards[i], terminated[i], _, _ = self.envs[i].unwrapped.step(actions[i])
        return obs, rewards, terminated

    def close(self) -> None:
        for env in self.envs:
            env.close()


class PendulumPool(EnvPool):
    """Pendulum's dynamics on all ``n`` states at once, in NumPy: the same equations as
    Gymnasium's ``PendulumEnv.step`` (and its constants, read from the environment),
    about 50 times faster than stepping ``n`` environments one by one.
    ``tests/course/test_overestimation.py`` checks it against the real environment."""

    def __init__(self, env_id: str = "Pendulum-v1", n: int = 1, *, seed: int = 0, env_kwargs: dict | None = None):
        inner = make_env(env_id, **(env_kwargs or {})).unwrapped
        self.n = n
        self.g, self.m, self.l, self.dt = inner.g, inner.m, inner.l, inner.dt
        self.max_speed, self.max_torque = inner.max_speed, inner.max_torque
        inner.close()
        self.state = np.zeros((n, 2))  # (n, 2): theta, theta_dot

    def __len__(self) -> int:
        return self.n

    def _obs(self) -> np.ndarray:
        th, thdot = self.state.T
        return np.stack([np.cos(th), np.sin(th), thdot], axis=1).astype(np.float32)  # (n, 3)

    def restore(self, sim_states: np.ndarray) -> np.ndarray:
        self.state = np.array(sim_states, dtype=np.float64).reshape(self.n, 2)
        return self._obs()

    def step(self, actions: np.ndarray, active: np.ndarray):
        th, thdot = self.state.T  # (n,) each
        u = np.clip(np.asarray(actions, dtype=np.float32), -self.max_torque, self.max_torque)[:, 0]  # (n,)
        th_normalized = ((th + np.pi) % (2 * np.pi)) - np.pi
        costs = th_normalized ** 2 + 0.1 * thdot ** 2 + 0.001 * u ** 2
        new_thdot = thdot + (3 * self.g / (2 * self.l) * np.sin(th) + 3.0 / (self.m * self.l ** 2) * u) * self.dt
        new_thdot = np.clip(new_thdot, -self.max_speed, self.max_speed)
        new_th = th + new_thdot * self.dt
        self.state = np.where(active[:, None], np.stack([new_th, new_thdot], axis=1), self.state)
        return self._obs(), np.where(active, -costs, 0.0), np.zeros(self.n, dtype=bool)

    def close(self) -> None:
        pass


def make_pool(env_id: str, n: int, *, seed: int = 0, env_kwargs: dict | None = None) -> EnvPool:
    """The fastest pool for ``env_id``: vectorised for Pendulum, ``n`` environments otherwise."""
    cls = PendulumPool if env_id.startswith("Pendulum") else EnvPool
    return cls(env_id, n, seed=seed, env_kwargs=env_kwargs)


def policy_returns(pool: EnvPool, policy: Callable[[np.ndarray], np.ndarray], sim_states: np.ndarray,
                   gamma: float, horizon: int) -> np.ndarray:
    """Discounted return of the deterministic ``policy`` from each of ``sim_states``, (n,) float64.

    ``policy`` maps a batch of observations (n, obs_dim) to actions (n, act_dim);
    it is called once per time step for all states together. A rollout stops at
    ``terminated`` or after ``horizon`` steps.
    """
    obs = pool.restore(sim_states)
    returns = np.zeros(len(pool))
    active = np.ones(len(pool), dtype=bool)
    discount = 1.0
    for _ in range(horizon):
        obs_next, rewards, terminated = pool.step(policy(obs), active)
        returns += discount * rewards  # inactive copies report 0
        active &= ~terminated
        if not active.any():
            break
        obs = np.where(active[:, None], obs_next, obs)
        discount *= gamma
    return returns


# --------------------------------------------------------------------------- the probe

class BiasProbe:
    """A training-loop callback that measures estimated vs. true value of the current policy.

    Use it as ``course.replay.run_off_policy(..., callback=probe)`` with
    ``OffPolicyConfig(record_sim_state=True, callback_every=k)``. Each call draws
    ``n_states`` distinct states from the buffer (all of it, not only the recent
    part), evaluates :func:`~course.ddpg.value_estimate` on their observations and rolls the
    agent's deterministic policy out from their simulator states.

    ``gamma=None`` uses the agent's own discount (``agent.config.gamma``): the
    estimate and the truth must be discounted alike.

    Attributes (one entry per call): ``steps`` (int), ``indices`` (the buffer
    rows probed), ``estimates`` and ``true_values`` ((n_states,) float64 arrays,
    per state), and their means
    ``mean_estimate`` / ``mean_true`` as arrays (n_calls,).
    """

    def __init__(self, env_id: str, *, n_states: int = 100, horizon: int = 400, gamma: float | None = None,
                 seed: int = 0, env_kwargs: dict | None = None):
        self.env_id, self.n_states, self.horizon, self.gamma = env_id, n_states, horizon, gamma
        self.pool = make_pool(env_id, n_states, seed=seed, env_kwargs=env_kwargs)
        self.rng = np.random.default_rng(seed)
        self.steps: list[int] = []
        self.indices: list[np.ndarray] = []
        self.estimates: list[np.ndarray] = []
        self.true_values: list[np.ndarray] = []

    def __call__(self, step: int, agent, buffer) -> None:
        if buffer.sim_state is None:
            raise ValueError("the buffer holds no simulator states: train with OffPolicyConfig(record_sim_state=True)")
        gamma = agent.config.gamma if self.gamma is None else self.gamma
        idx = self.rng.choice(len(buffer), size=self.n_states, replace=len(buffer) < self.n_states)
        estimate = value_estimate(agent, torch.from_numpy(buffer.obs[idx])).numpy().astype(np.float64)
        true = policy_returns(self.pool, agent.policy, buffer.sim_state[idx],
                              gamma, self.horizon)
        self.steps.append(int(step))
        self.indices.append(idx)
        self.estimates.append(estimate)
        self.true_values.append(true)

    @property
    def mean_estimate(self) -> np.ndarray:
        return np.array([e.mean() for e in self.estimates])

    @property
    def mean_true(self) -> np.ndarray:
        return np.array([t.mean() for t in self.true_values])

    def close(self) -> None:
        self.pool.close()


# --------------------------------------------------------------------------- the experiment

@dataclass
class BiasExperiment:
    """Estimated and true values over training, per algorithm: arrays (n_seeds, n_points)."""

    env_id: str
    seeds: list[int]
    steps: np.ndarray  # (n_points,) environment steps at which the probe measured
    estimate: dict[str, np.ndarray]  # name -> (n_seeds, n_points) mean Q(s, mu(s)) over the probed states
    true_value: dict[str, np.ndarray]  # name -> (n_seeds, n_points) mean Monte Carlo value of the same states
    runs: dict[str, list[RunResult]] = field(default_factory=dict)  # learning curves (buffers dropped)
    probes: dict[str, list[BiasProbe]] = field(default_factory=dict)  # per-state values

    def bias(self, name: str) -> np.ndarray:
        """Estimate minus true value, (n_seeds, n_points); positive means overestimation."""
        return self.estimate[name] - self.true_value[name]

    def mean_bias(self, name: str, from_step: int = 0) -> np.ndarray:
        """Per seed, the mean bias over the measurements at ``step >= from_step``, (n_seeds,)."""
        return self.bias(name)[:, self.steps >= from_step].mean(axis=1)


def run_bias_experiment(env_id: str, trainers: Mapping[str, Callable[..., RunResult]], seeds: Sequence[int], *,
                        loop: OffPolicyConfig = OffPolicyConfig(), measure_every: int = 1_000, n_states: int = 100,
                        horizon: int = 400, show_progress: bool = True, keep_buffers: bool = False,
                        env_kwargs: dict | None = None) -> BiasExperiment:
    """Train every algorithm of ``trainers`` on ``env_id`` for every seed, with a :class:`BiasProbe`.

    ``trainers`` maps a name to a function called as
    ``trainer(env_id, seed=..., loop=..., callback=..., show_progress=..., desc=...)``
    that returns a :class:`~course.loop.RunResult`: ``train_ddpg`` or
    ``train_td3`` with the student's functions bound, e.g.
    ``functools.partial(train_td3, target=td3_target, ...)``. ``loop`` is used
    with ``record_sim_state=True`` and ``callback_every=measure_every``.
    Replay buffers are dropped from the results unless ``keep_buffers``. The runs (one per
    algorithm and seed) share out the cores (:func:`course.seeds.run_seeds`: the same numbers as
    one after the other).
    """
    loop = dataclasses.replace(loop, record_sim_state=True, callback_every=measure_every)

    def one_run(task: tuple[str, int]) -> tuple[RunResult, BiasProbe]:
        name, seed = task
        probe = BiasProbe(env_id, n_states=n_states, horizon=horizon, seed=seed, env_kwargs=env_kwargs)
        result = trainers[name](env_id, seed=seed, loop=loop, callback=probe, show_progress=show_progress,
                                desc=f"{name} seed {seed}", **({"env_kwargs": env_kwargs} if env_kwargs else {}))
        probe.close()
        probe.pool = None  # closed: nothing to send back
        if not keep_buffers:
            result.buffer = None
        return result, probe

    tasks = [(name, seed) for name in trainers for seed in seeds]
    done = dict(zip(tasks, run_seeds(one_run, tasks, desc="runs", show_progress=show_progress)))
    estimate, true_value, runs, probes = {}, {}, {}, {}
    steps = None
    for name in trainers:
        runs[name] = [done[(name, seed)][0] for seed in seeds]
        probes[name] = [done[(name, seed)][1] for seed in seeds]
        for seed, probe in zip(seeds, probes[name]):
            if steps is None:
                steps = np.array(probe.steps)
            if not np.array_equal(probe.steps, steps):
                raise RuntimeError(f"{name} seed {seed} measured at other steps (did a run stop early?)")
        estimate[name] = np.stack([p.mean_estimate for p in probes[name]])
        true_value[name] = np.stack([p.mean_true for p in probes[name]])
    return BiasExperiment(env_id, list(seeds), steps, estimate, true_value, runs, probes)


def plot_bias(experiment: BiasExperiment, *, ax: plt.Axes | None = None, title: str | None = None) -> plt.Axes:
    """Fujimoto et al. (2018), Fig. 1: per algorithm, the estimate (solid) and the true value
    (dashed) over training, median across seeds with the 10-90 percentile band."""
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    x = experiment.steps
    for k, name in enumerate(experiment.estimate):
        color = f"C{k}"
        for values, style, what in [(experiment.estimate[name], "-", "estimate"),
                                    (experiment.true_value[name], "--", "true value")]:
            med, lo, hi = percentile_band(values)
            ax.plot(x, med, style, color=color, label=f"{name} {what}")
            ax.fill_between(x, lo, hi, color=color, alpha=0.15, linewidth=0)
    ax.set_xlabel("environment steps")
    ax.set_ylabel("average value of probed states")
    n = len(experiment.seeds)
    ax.set_title(title or f"{experiment.env_id}: estimated vs. true value (median of {n} seeds, 10-90%)")
    ax.legend(loc="best", fontsize=9)
    ax.grid(alpha=0.3)
    return ax


__all__ = ["BiasExperiment", "BiasProbe", "EnvPool", "PendulumPool", "make_pool", "plot_bias", "policy_returns",
           "run_bias_experiment", "truncation_bound"]
