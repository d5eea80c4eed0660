"""Batches with known answers, real episode batches and learning runs for the notebook 04 checks (public:
ships with the checks).

:func:`hand_batch` is a flat batch of three episodes small enough to work out by hand (the check messages
show the numbers). :func:`real_batch` collects N x T steps of CartPole-v1 or Pendulum-v1 with the course's
untrained REINFORCE agent (its critic scaled so that values are of the order of returns), with a short time
limit, through :func:`course.reinforce.episode_batch`: worker after worker, so that episodes ending by
termination (the pole fell) and by truncation (the time limit, the batch's end) follow each other in one
flat batch. Pendulum never terminates: its batches get terminations set by hand.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache, partial
from typing import NamedTuple

import torch

from course.envs import spaces
from course.reinforce import (REINFORCE_LOOP, EpisodeBatch, ReinforceAgent, ReinforceConfig, episode_batch,
                              train_reinforce)
from course.rollout import EnvState, Rollout, RolloutBuffer, collect, make_vector_env
from grader.checks import Hint
from grader.suites import common
from grader.suites.common import as_loss, cloned, majority_learns  # noqa: F401  (as_loss: the tests import it from here)

CARTPOLE, PENDULUM = "CartPole-v1", "Pendulum-v1"
TIME_LIMIT = {CARTPOLE: 23, PENDULUM: 15}  # short: truncations inside every batch


class Case(NamedTuple):
    """The four (B,) tensors reward_to_go takes."""

    rewards: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    next_values: torch.Tensor

    def clone(self) -> Case:
        return cloned(self)


def hand_batch() -> Case:
    """Three episodes, end to end: rewards 1, 2, 3 then terminated; 1, 2 then truncated (a time limit) with
    V(next) = 10; 4, 5 cut by the batch's end with V(next) = 20. next_values elsewhere are 7 (never read)."""
    f = lambda xs: torch.tensor(xs, dtype=torch.float32)  # noqa: E731
    return Case(rewards=f([1, 2, 3, 1, 2, 4, 5]), terminated=f([0, 0, 1, 0, 0, 0, 0]),
                truncated=f([0, 0, 0, 0, 1, 0, 1]), next_values=f([7, 7, 99, 7, 10, 7, 20]))


HAND_GAMMA = 0.5
HAND_EXPECTED = [2.75, 3.5, 3.0, 4.5, 7.0, 11.5, 15.0]


def _agent(env_id: str, seed: int) -> ReinforceAgent:
    agent = ReinforceAgent(*spaces(env_id), reward_to_go=None, loss=None, advantages=None,
                           config=ReinforceConfig(baseline=False), seed=seed)
    with torch.no_grad():
        agent.net.critic[-1].weight.mul_(30.0)  # values of the order of the returns
        agent.net.critic[-1].bias.fill_(5.0)
    return agent


@cache
def _batch(env_id: str, n_steps: int, n_envs: int, seed: int) -> tuple[EpisodeBatch, Rollout]:
    agent = _agent(env_id, seed)
    envs = make_vector_env(env_id, n_envs, seed, max_episode_steps=TIME_LIMIT[env_id])
    state = EnvState(envs.reset()[0])
    buffer = RolloutBuffer(n_steps, n_envs, envs.single_observation_space.shape[0], envs.single_action_space.shape)
    rollout = collect(envs, state, buffer, agent.act, agent.value, agent.to_env)
    envs.close()
    rollout = Rollout(*(x.clone() for x in rollout))
    return episode_batch(rollout), rollout


def real_batch(env_id: str = CARTPOLE, n_steps: int = 40, n_envs: int = 4, seed: int = 0) -> EpisodeBatch:
    """A fresh copy of a real episode batch (B = n_envs * n_steps)."""
    batch = EpisodeBatch(*(x.clone() for x in _batch(env_id, n_steps, n_envs, seed)[0]))
    if env_id == CARTPOLE:
        assert batch.terminated.sum() >= 3 and batch.truncated.sum() >= 3, "the check's batch needs both ends"
    return batch


def case_of(batch: EpisodeBatch) -> Case:
    return Case(batch.rewards, batch.terminated, batch.truncated, batch.next_values).clone()


def with_terminations(case: Case, every: int = 6) -> Case:
    """``case`` with ``terminated`` set at every ``every``-th step that is not truncated (Pendulum never
    terminates; these stand in for a task that does)."""
    t = torch.arange(len(case.rewards))
    terminated = ((t % every == 4) & (case.truncated == 0)).float()
    return case._replace(terminated=terminated)


def episode_ends(case: Case) -> list[int]:
    """The steps at which an episode ended, the batch's last excluded."""
    ended = torch.maximum(case.terminated, case.truncated)[:-1]
    return [int(t) for t in ended.nonzero()]


def as_vector(x, n: int, what: str) -> torch.Tensor:
    """A returned (n,) float tensor, finite, as float32; otherwise a Hint that says what it is. (A float64
    tensor passes here: the dtype the docstring asks for is a check of its own, common.check_float32.)"""
    if not isinstance(x, torch.Tensor):
        raise Hint(f"{what}: returned {type(x).__name__}; expected a torch.Tensor of shape (B,) = ({n},)")
    if x.shape != (n,):
        raise Hint(f"{what}: shape {tuple(x.shape)}; expected (B,) = ({n},), one number per step")
    if not x.dtype.is_floating_point:
        raise Hint(f"{what}: dtype {x.dtype}; expected torch.float32, like the batch")
    if not torch.isfinite(x).all():
        raise Hint(f"{what} contains nan or inf")
    return x.float()


# Sums of many rewards: an absolute tolerance of 1e-4 (float32 rounding), the shared default otherwise.
assert_close = partial(common.assert_close, atol=1e-4)


def describe(actual: torch.Tensor, expected: torch.Tensor) -> str:
    """The first differing step, as the student would index it."""
    wrong = ((actual - expected).abs() > 1e-4 + 1e-5 * expected.abs()).nonzero()
    if not len(wrong):
        return "none differs"
    t = int(wrong[0])
    return f"step t = {t}: yours {actual[t].item():.4g}, expected {expected[t].item():.4g}"


# --------------------------------------------------------------------------- policies for the loss checks

class LossCase(NamedTuple):
    """A real batch's observations and actions, weights of the right scale, and the policy network."""

    net: torch.nn.Module
    obs: torch.Tensor  # (B, obs_dim)
    actions: torch.Tensor  # (B,) int64 or (B, act_dim)
    weights: torch.Tensor  # (B,)


def loss_case(env_id: str, seed: int, n_steps: int = 16) -> LossCase:
    batch = _batch(env_id, n_steps, 4, seed)[0]
    g = torch.Generator().manual_seed(seed)
    weights = 3.0 * torch.randn(len(batch.rewards), generator=g) + 1.0
    return LossCase(_agent(env_id, seed + 1).net, batch.obs, batch.actions, weights)


def estimator_by_hand(case: LossCase) -> list[torch.Tensor]:
    """The REINFORCE estimator ``1/B sum_i w_i grad log pi(a_i | s_i)``, one backward pass per sample, as
    one gradient per parameter of ``case.net``'s actor (and log-std)."""
    params = [p for name, p in case.net.named_parameters() if not name.startswith("critic")]
    total = [torch.zeros_like(p) for p in params]
    B = len(case.weights)
    for i in range(B):
        log_prob = case.net.dist(case.obs[i:i + 1]).log_prob(case.actions[i:i + 1])[0]
        grads = torch.autograd.grad(log_prob, params)
        for acc, g in zip(total, grads):
            acc += case.weights[i] * g / B
    return total


# --------------------------------------------------------------------------- learning runs

LEARN_STEPS = 100_000
LEARN_AT = 475.0


def require_cartpole_learning(reward_to_go, loss, advantages) -> None:
    """The learning checks: the course's REINFORCE with these three functions (defaults: 4 workers x 256
    steps a batch, the baseline on, a 2 x 32 network) must reach a mean evaluation return of 475 within
    100k steps on a majority of seeds 0-2; otherwise a :class:`Hint` with each seed's outcome.

    Budget measured with the reference solutions, ``train_reinforce("CartPole-v1", reward_to_go=...,
    loss=..., advantages=..., loop=replace(REINFORCE_LOOP, total_steps=200_000, stop_at=475.0), seed=s)`` for
    s = 0..9 (evaluations every 10,240 steps, 5 episodes), one process at a time under ``nice``: the first
    evaluation at 475 came at 50k, 41k, 41k, 50k, 41k, 50k, 50k, 60k, 50k and 71k steps (median 50k),
    8-15 CPU-seconds each on a 2-core machine at load 8-13. The checks use seeds 0-2 (41k-50k) and give
    them 100k steps, twice the median.
    """
    def train(seed):
        return train_reinforce(CARTPOLE, reward_to_go=reward_to_go, loss=loss, advantages=advantages,
                               loop=replace(REINFORCE_LOOP, total_steps=LEARN_STEPS, stop_at=LEARN_AT), seed=seed,
                               show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))
