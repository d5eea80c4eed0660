"""Deep Q-learning: DQN and Double DQN as an agent of the replay loop (:func:`course.replay.run_off_policy`).

The course owns the plumbing (environment, replay buffer, networks, optimiser,
target-network copies, evaluation); the student supplies the holes:

* ``epsilon(step, eps_start, eps_end, decay_steps) -> float`` -- the exploration schedule;
* ``target(target_net, batch, gamma) -> y (B,)`` for DQN, or
  ``target(online_net, target_net, batch, gamma) -> y (B,)`` for Double DQN
  (``config.double=True``);
* ``loss(q_net, batch, y) -> scalar`` -- the regression of Q(s, a) on y.

Every ``train_every`` environment steps the loop samples a mini-batch; the agent
computes ``y`` and the loss and takes one gradient step on the online network,
and after every ``target_update_every`` gradient steps it copies the online
weights into the target network (a hard update; Mnih et al. 2015 count this
period C in parameter updates too). Evaluation runs the greedy policy. The loop's
budget and schedule are an :class:`~course.replay.OffPolicyConfig`, :data:`DQN_LOOP` by default.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch

from course.loop import RunResult, train
from course.networks import QNetwork, as_tensor
from course.replay import Batch, OffPolicyConfig, run_off_policy


@dataclass(frozen=True)
class DQNConfig:
    """Hyper-parameters of the course DQN, tuned to solve CartPole-v1 quickly on a CPU."""

    lr: float = 1e-3  # Adam
    gamma: float = 0.99
    hidden: tuple[int, ...] = (128, 128)
    target_update_every: int = 100  # gradient steps between hard copies into the target network
    eps_start: float = 1.0
    eps_end: float = 0.05
    eps_decay_steps: int = 10_000
    double: bool = False  # call target(online, target_net, batch, gamma) instead
    max_grad_norm: float | None = None  # clip the gradient's norm (costs ~0.3 ms per step)


# DQN's replay loop: a small buffer of recent experience only (see notebook 03's experiment)
DQN_LOOP = OffPolicyConfig(total_steps=20_000, buffer_size=1_000, batch_size=64, learning_starts=1_000,
                           eval_every=500)


class DQNAgent:
    """DQN (or Double DQN) built from the student's three functions; a :class:`course.replay.OffPolicyAgent`.
    ``rng`` draws the exploration (by default one seeded with ``seed``)."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.spaces.Discrete, *,
                 target: Callable, loss: Callable, epsilon: Callable, config: DQNConfig = DQNConfig(),
                 seed: int = 0, rng: np.random.Generator | None = None):
        torch.manual_seed(seed)
        self.config, self.n_actions = config, int(action_space.n)
        self.target_fn, self.loss_fn, self.epsilon_fn = target, loss, epsilon
        self.q_net = QNetwork(observation_space.shape[0], self.n_actions, config.hidden)
        self.target_net = copy.deepcopy(self.q_net).requires_grad_(False)
        # fused: 3x cheaper on a CPU
        self.optimizer = torch.optim.Adam(self.q_net.parameters(), lr=config.lr, fused=True)
        self.rng = np.random.default_rng(seed) if rng is None else rng  # exploration
        self.n_updates = 0

    def act(self, obs: np.ndarray, step: int) -> int:
        c = self.config
        eps = float(self.epsilon_fn(step, c.eps_start, c.eps_end, c.eps_decay_steps))
        if self.rng.random() < eps:
            return int(self.rng.integers(self.n_actions))
        return self.policy(obs)

    @torch.no_grad()
    def policy(self, obs: np.ndarray) -> int:
        return int(self.q_net(as_tensor(obs)).argmax())

    def update(self, batch: Batch) -> dict[str, float]:
        c = self.config
        y = self.target_fn(self.q_net, self.target_net, batch, c.gamma) if c.double \
            else self.target_fn(self.target_net, batch, c.gamma)
        loss = self.loss_fn(self.q_net, batch, y)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if c.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.q_net.parameters(), c.max_grad_norm)
        self.optimizer.step()
        self.n_updates += 1
        if self.n_updates % c.target_update_every == 0:
            self.target_net.load_state_dict(self.q_net.state_dict())  # hard update
        return {"loss": loss.item()}

    def episode_start(self) -> None:
        pass


def train_dqn(env_id: str, *, target: Callable, loss: Callable, epsilon: Callable, config: DQNConfig = DQNConfig(),
              loop: OffPolicyConfig = DQN_LOOP, seed: int = 0, **run_kwargs) -> RunResult:
    """Train a Q-network on ``env_id`` with the student's ``target``, ``loss`` and ``epsilon``;
    the trained network is ``result.agent.q_net``, the losses ``result.logs["loss"]``. ``run_kwargs``
    go to :func:`course.replay.run_off_policy` (``callback``, ``show_progress``, ``desc``, ``env_kwargs``)."""
    rng = np.random.default_rng(seed)  # one stream: the loop's warm-up actions, then the agent's exploration
    make_agent = functools.partial(DQNAgent, target=target, loss=loss, epsilon=epsilon, config=config, seed=seed,
                                   rng=rng)
    return train(run_off_policy, env_id, make_agent, loop, seed=seed, rng=rng,
                 name="Double DQN" if config.double else "DQN", **run_kwargs)
