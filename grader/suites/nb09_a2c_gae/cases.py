"""Rollouts with known answers, real rollouts and learning runs for the notebook 09 checks (public: ships
with the checks).

:func:`hand_rollout` is a 2-column rollout whose numbers are small enough to work out by hand (the
check messages show them). :func:`real_rollout` collects T x N steps of CartPole-v1 with a course
:class:`~course.a2c.A2CAgent` (untrained, its critic scaled up so that values are of the order of
returns), with a short time limit, so that terminations (the pole falls) and truncations (the limit)
both occur, at different steps in different columns. Pendulum never terminates: its rollouts get
terminations set by hand (:func:`with_terminations`), as the DDPG checks do.
"""

from __future__ import annotations

from dataclasses import replace
from functools import cache, partial
from typing import NamedTuple

import numpy as np
import torch

from course.a2c import A2C_LOOP, A2CAgent, A2CConfig, train_a2c
from course.envs import spaces
from course.rollout import EnvState, Rollout, RolloutBuffer, collect, make_vector_env
from grader.checks import Hint
from grader.suites import common
from grader.suites.common import as_loss, cloned, majority_learns  # noqa: F401  (as_loss: the tests import it from here)

CARTPOLE, PENDULUM = "CartPole-v1", "Pendulum-v1"
TIME_LIMIT = {CARTPOLE: 23, PENDULUM: 15}  # short: truncations inside every rollout


class Case(NamedTuple):
    """The five (T, N) tensors an advantage function takes."""

    rewards: torch.Tensor
    values: torch.Tensor
    next_values: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor

    def clone(self) -> Case:
        return cloned(self)


def hand_rollout() -> Case:
    """Column 0: rewards 1, 2, 3 then terminated, then a new episode (1, 2). Column 1: rewards 1, 2, cut by
    a time limit (truncated) at step 1 and again at step 3. V(k-th state of an episode) = 10 + k in column 0,
    110 + k in column 1; the final states are worth 13 (terminal: its value must not count) and 112."""
    f = lambda rows: torch.tensor(rows, dtype=torch.float32).T  # noqa: E731 -- (N, T) literal -> (T, N)
    return Case(rewards=f([[1, 2, 3, 1, 2], [1, 2, 1, 2, 1]]),
                values=f([[10, 11, 12, 10, 11], [110, 111, 110, 111, 110]]),
                next_values=f([[11, 12, 13, 11, 12], [111, 112, 111, 112, 111]]),
                terminated=f([[0, 0, 1, 0, 0], [0, 0, 0, 0, 0]]),
                truncated=f([[0, 0, 0, 0, 0], [0, 1, 0, 1, 0]]))


@cache
def _rollout(env_id: str, n_steps: int, n_envs: int, seed: int) -> Rollout:
    torch.manual_seed(seed)
    agent = A2CAgent(*spaces(env_id), advantages=None, loss=None, config=A2CConfig(hidden=(32, 32)), seed=seed)
    with torch.no_grad():
        agent.net.critic[-1].weight.mul_(30.0)  # values of the order of CartPole's returns
        agent.net.critic[-1].bias.fill_(5.0)
    envs = make_vector_env(env_id, n_envs, seed, max_episode_steps=TIME_LIMIT[env_id])
    state = EnvState(envs.reset()[0])
    buffer = RolloutBuffer(n_steps, n_envs, envs.single_observation_space.shape[0], envs.single_action_space.shape)
    rollout = collect(envs, state, buffer, agent.act, agent.value, agent.to_env)
    envs.close()
    return Rollout(*(x.clone() for x in rollout))


def real_rollout(env_id: str = CARTPOLE, n_steps: int = 40, n_envs: int = 8, seed: int = 0) -> Case:
    """The advantage inputs of a real rollout (a fresh copy)."""
    r = _rollout(env_id, n_steps, n_envs, seed)
    case = Case(r.rewards, r.values, r.next_values, r.terminated, r.truncated).clone()
    if env_id == CARTPOLE:
        assert case.terminated.sum() >= 3 and case.truncated.sum() >= 3, "the check's rollout needs both ends"
    return case


def with_terminations(case: Case, every: int = 5) -> Case:
    """``case`` with ``terminated`` set at every ``every``-th step of each column that is not truncated, at a
    different step per column (Pendulum never terminates; these stand in for a task that does)."""
    T, N = case.rewards.shape
    t = torch.arange(T)[:, None] + torch.arange(N)[None, :]  # (T, N)
    terminated = ((t % every == 3) & (case.truncated == 0)).float()
    return case._replace(terminated=terminated)


def episode_ends(case: Case) -> list[tuple[int, int]]:
    """(t, i) of every step at which an episode ended, the last row excluded."""
    ended = torch.maximum(case.terminated, case.truncated)[:-1]
    return [tuple(map(int, ix)) for ix in ended.nonzero()]


# --------------------------------------------------------------------------- results

def as_grid(x, case: Case, what: str) -> torch.Tensor:
    """A returned (T, N) float tensor, finite, as float32; otherwise a Hint that says what it is. (A float64
    tensor passes here: the dtype the docstring asks for is a check of its own, common.check_float32.)"""
    if not isinstance(x, torch.Tensor):
        raise Hint(f"{what}: returned {type(x).__name__}; expected a torch.Tensor of shape (T, N)")
    if x.shape != case.rewards.shape:
        raise Hint(f"{what}: shape {tuple(x.shape)}; expected (T, N) = {tuple(case.rewards.shape)}, one number "
                   "per step of each environment")
    if not x.dtype.is_floating_point:
        raise Hint(f"{what}: dtype {x.dtype}; expected torch.float32, like the rollout")
    if not torch.isfinite(x).all():
        raise Hint(f"{what} contains nan or inf")
    return x.float()


def as_pair(out, case: Case) -> tuple[torch.Tensor, torch.Tensor]:
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise Hint(f"returned {type(out).__name__}; expected a pair (advantages, returns)")
    return as_grid(out[0], case, "advantages"), as_grid(out[1], case, "returns")


# Sums of many rewards: an absolute tolerance of 1e-4 (float32 rounding), the shared default otherwise.
assert_close = partial(common.assert_close, atol=1e-4)


def describe(actual: torch.Tensor, expected: torch.Tensor) -> str:
    """The first differing entry, as the student would index it."""
    wrong = ((actual - expected).abs() > 1e-4 + 1e-5 * expected.abs()).nonzero()
    if not len(wrong):
        return "none differs"
    t, i = map(int, wrong[0])
    return f"step t = {t} of column i = {i}: yours {actual[t, i].item():.4g}, expected {expected[t, i].item():.4g}"


# --------------------------------------------------------------------------- learning runs

def require_cartpole_learning(advantages, loss) -> None:
    """The learning checks: the course's A2C with these two functions (defaults: 16 workers, 8 steps,
    GAE 0.95) must reach a mean evaluation return of 475 within 60k steps on a majority of seeds 0-2;
    otherwise a :class:`Hint` with each seed's outcome.

    Budget measured with the reference solutions, ``train_a2c("CartPole-v1", advantages=gae_advantages,
    loss=a2c_loss, loop=replace(A2C_LOOP, total_steps=100_000, stop_at=475.0), seed=s)`` for s = 0..9
    (evaluations every 5000 steps, 5 episodes): the first evaluation at 475 came at 20k, 25k, 10k, 10k,
    15k, 85k, 65k, 35k, 30k and 20k steps (median 22.5k), 2-11 s of training each on a loaded 2-core
    machine. The checks use seeds 0-2 (10k-25k) and give them 60k steps.
    """
    def train(seed):
        return train_a2c(CARTPOLE, advantages=advantages, loss=loss,
                         loop=replace(A2C_LOOP, total_steps=60_000, stop_at=475.0), seed=seed, show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))


# --------------------------------------------------------------------------- loss inputs

def actor_critic(env_id: str, seed: int) -> torch.nn.Module:
    """The course's actor-critic for ``env_id`` (categorical for CartPole, Gaussian for Pendulum), seeded."""
    agent = A2CAgent(*spaces(env_id), advantages=None, loss=None, config=A2CConfig(hidden=(32, 32)), seed=seed)
    return agent.net


class LossCase(NamedTuple):
    """A flattened real rollout (B = T * N steps) and advantages and returns of the right scale."""

    obs: torch.Tensor  # (B, obs_dim)
    actions: torch.Tensor  # (B,) int64 or (B, act_dim)
    advantages: torch.Tensor  # (B,)
    returns: torch.Tensor  # (B,)


def loss_case(env_id: str, seed: int) -> LossCase:
    r = _rollout(env_id, 16, 8, seed).flat()
    g = torch.Generator().manual_seed(seed)
    advantages = 3.0 * torch.randn(len(r.rewards), generator=g)
    return LossCase(r.obs.clone(), r.actions.clone(), advantages, r.values + advantages)


def loss_inputs(net: torch.nn.Module, case: LossCase):
    """(log_probs, values, entropy), each (B,), with gradient into ``net``: what A2CAgent.update passes."""
    dist = net.dist(case.obs)
    return dist.log_prob(case.actions), net.value(case.obs), dist.entropy()


