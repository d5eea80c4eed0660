"""Deep Q-learning: one training loop for DQN and Double DQN.

The loop owns the plumbing (environment, replay buffer, networks, optimiser,
target-network copies, evaluation); the student supplies the holes:

* ``epsilon(step, eps_start, eps_end, decay_steps) -> float`` -- the exploration schedule;
* ``target(target_net, batch, gamma) -> y (B,)`` for DQN, or
  ``target(online_net, target_net, batch, gamma) -> y (B,)`` for Double DQN
  (``config.double=True``);
* ``loss(q_net, batch, y) -> scalar`` -- the regression of Q(s, a) on y.

Every ``train_every`` environment steps the loop samples a mini-batch, computes
``y`` and the loss, and takes one gradient step on the online network; every
``target_update_every`` steps it copies the online weights into the target
network (a hard update). Evaluation runs the greedy policy on a separate,
separately seeded environment, and its time is kept off the training clock.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch

from course.envs import make_env
from course.networks import QNetwork, as_tensor
from course.progress import progress
from course.replay import ReplayBuffer

EVAL_SEED_OFFSET = 10_000  # evaluation environments are seeded with seed + this


@dataclass(frozen=True)
class DQNConfig:
    """Hyper-parameters of the course DQN, tuned to solve CartPole-v1 quickly on a CPU."""

    total_steps: int = 20_000  # environment steps
    buffer_size: int = 1_000  # replay capacity: recent experience only (see notebook 03's experiment)
    batch_size: int = 64
    lr: float = 1e-3  # Adam
    gamma: float = 0.99
    hidden: tuple[int, ...] = (128, 128)
    learning_starts: int = 1_000  # random actions and no updates before this step
    train_every: int = 1  # env steps between training rounds
    gradient_steps: int = 1  # gradient steps per training round
    target_update_every: int = 100  # env steps between hard copies into the target network
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay_steps: int = 10_000
    double: bool = False  # call target(online, target_net, batch, gamma) instead
    max_grad_norm: float | None = None  # clip the gradient's norm (costs ~0.3 ms per step)
    eval_every: int = 500  # env steps between evaluations
    eval_episodes: int = 5
    stop_at: float | None = None  # stop once a mean evaluation return reaches this value


@dataclass
class DQNResult:
    q_net: QNetwork
    episode_returns: np.ndarray  # undiscounted return of each training episode
    episode_ends: np.ndarray  # environment step at which each training episode ended
    eval_steps: np.ndarray  # environment step of each evaluation
    eval_returns: np.ndarray  # mean greedy return at each evaluation
    train_seconds: float  # wall time of training, evaluations excluded
    solved_step: int | None = None  # first evaluation step whose return reached config.stop_at
    solved_seconds: float | None = None  # training wall time until then
    losses: list[float] = field(default_factory=list)  # one per gradient step
    eval_clock: list[float] = field(default_factory=list)  # training seconds at each evaluation

    def returns_on_grid(self, grid: np.ndarray) -> np.ndarray:
        """Training-episode returns as a step function of environment steps, read at ``grid``
        (the return of the last episode finished by then; 0 before the first one)."""
        idx = np.searchsorted(self.episode_ends, grid, side="right") - 1
        return np.where(idx >= 0, self.episode_returns[np.maximum(idx, 0)], 0.0)


def train_dqn(env_id: str, target: Callable, loss: Callable, epsilon: Callable,
              config: DQNConfig = DQNConfig(), *, seed: int = 0, show_progress: bool = True,
              desc: str | None = None) -> DQNResult:
    """Train a Q-network on ``env_id`` with the student's ``target``, ``loss`` and ``epsilon``."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    env = make_env(env_id, seed=seed)
    eval_env = make_env(env_id, seed=seed + EVAL_SEED_OFFSET)
    obs_dim, n_actions = env.observation_space.shape[0], env.action_space.n
    q_net = QNetwork(obs_dim, n_actions, config.hidden)
    target_net = copy.deepcopy(q_net).requires_grad_(False)
    optimizer = torch.optim.Adam(q_net.parameters(), lr=config.lr, fused=True)  # fused: 3x cheaper on a CPU
    buffer = ReplayBuffer(config.buffer_size, obs_dim, seed=seed)

    returns, ends, eval_steps, eval_returns, eval_clock, losses = [], [], [], [], [], []
    solved_step = solved_seconds = None
    train_seconds, ep_return = 0.0, 0.0
    obs, _ = env.reset()
    steps = range(1, config.total_steps + 1)
    if show_progress:
        steps = progress(steps, desc=desc or ("Double DQN" if config.double else "DQN"))
    clock = time.perf_counter()
    for step in steps:
        eps = float(epsilon(step, config.eps_start, config.eps_end, config.eps_decay_steps))
        if step <= config.learning_starts or rng.random() < eps:
            action = int(rng.integers(n_actions))
        else:
            action = greedy_action(q_net, obs)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, reward, next_obs, terminated, truncated)
        ep_return += reward
        obs = next_obs
        if terminated or truncated:
            returns.append(ep_return)
            ends.append(step)
            ep_return = 0.0
            obs, _ = env.reset()

        if step > config.learning_starts and step % config.train_every == 0:
            for _ in range(config.gradient_steps):
                batch = buffer.sample(config.batch_size)
                y = target(q_net, target_net, batch, config.gamma) if config.double \
                    else target(target_net, batch, config.gamma)
                value = loss(q_net, batch, y)
                optimizer.zero_grad(set_to_none=True)
                value.backward()
                if config.max_grad_norm is not None:
                    torch.nn.utils.clip_grad_norm_(q_net.parameters(), config.max_grad_norm)
                optimizer.step()
                losses.append(value.item())
        if step % config.target_update_every == 0:
            target_net.load_state_dict(q_net.state_dict())  # hard update

        if step % config.eval_every == 0 or step == config.total_steps:
            train_seconds += time.perf_counter() - clock
            score = evaluate(q_net, eval_env, config.eval_episodes)
            eval_steps.append(step)
            eval_returns.append(score)
            eval_clock.append(train_seconds)
            if show_progress:
                steps.set_postfix(eval_return=f"{score:.0f}", eps=f"{eps:.2f}")
            clock = time.perf_counter()
            if config.stop_at is not None and score >= config.stop_at and solved_step is None:
                solved_step, solved_seconds = step, train_seconds
                break
    else:
        train_seconds += time.perf_counter() - clock
    env.close()
    eval_env.close()
    return DQNResult(q_net, np.array(returns), np.array(ends, dtype=np.int64), np.array(eval_steps),
                     np.array(eval_returns), train_seconds, solved_step, solved_seconds, losses, eval_clock)


@torch.no_grad()
def greedy_action(q_net: QNetwork, obs: np.ndarray) -> int:
    return int(q_net(as_tensor(obs)).argmax())


def evaluate(q_net: QNetwork, env, n_episodes: int) -> float:
    """Mean undiscounted return of the greedy policy over ``n_episodes`` episodes."""
    total = 0.0
    for _ in range(n_episodes):
        obs, _ = env.reset()
        done = False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(greedy_action(q_net, obs))
            total += reward
            done = terminated or truncated
    return total / n_episodes
