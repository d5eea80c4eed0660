"""Log-probabilities, ratios and advantages of real rollouts, and the learning run, for the notebook 10
checks (public: ships with the checks).

:func:`policy_pair` collects a rollout of CartPole-v1 (categorical policy), Pendulum-v1 or
HalfCheetah-v5 (Gaussian policy, log-probabilities summed over the action's dimensions) with an
untrained course actor-critic, the "old" policy, and makes a "new" one by moving the old policy's
output layer and log-std at random, so that the ratios of the recorded actions spread well inside
and well outside [1 - eps, 1 + eps] for eps = 0.2. Advantages are the course's GAE of the rollout,
standardised, so they take both signs.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from functools import cache
from typing import NamedTuple

import torch

from course.a2c import A2CAgent, A2CConfig
from course.envs import spaces
from course.gae import gae
from course.ppo import PPO_LOOP, train_ppo
from course.rollout import EnvState, RolloutBuffer, collect, make_vector_env
from grader.checks import Hint
from grader.suites.common import as_loss, majority_learns  # noqa: F401  (as_loss: the tests import it from here)

CARTPOLE, PENDULUM, HALFCHEETAH = "CartPole-v1", "Pendulum-v1", "HalfCheetah-v5"
EPS = 0.2


class PolicyPair(NamedTuple):
    """A flattened rollout of B steps and the log-probabilities of its actions under two policies."""

    new_log_probs: torch.Tensor  # (B,) log pi_theta(a_i | s_i), the moved policy
    old_log_probs: torch.Tensor  # (B,) log pi_theta_old(a_i | s_i), the policy that collected the rollout
    advantages: torch.Tensor  # (B,) GAE of the rollout, standardised (both signs)


@cache
def _pair(env_id: str, seed: int, n_steps: int, n_envs: int, spread: float) -> PolicyPair:
    agent = A2CAgent(*spaces(env_id), advantages=None, loss=None, config=A2CConfig(hidden=(32, 32)), seed=seed)
    envs = make_vector_env(env_id, n_envs, seed, max_episode_steps=40)
    state = EnvState(envs.reset()[0])
    buffer = RolloutBuffer(n_steps, n_envs, envs.single_observation_space.shape[0], envs.single_action_space.shape)
    rollout = collect(envs, state, buffer, agent.act, agent.value, agent.to_env)
    envs.close()
    flat = rollout.flat()
    moved = copy.deepcopy(agent.net)
    g = torch.Generator().manual_seed(seed + 100)
    with torch.no_grad():
        last = moved.actor[-1]
        last.weight.add_(spread * torch.randn(last.weight.shape, generator=g))
        if hasattr(moved, "log_std"):
            moved.log_std.add_(0.05 * torch.randn(moved.log_std.shape, generator=g))
        new = moved.dist(flat.obs).log_prob(flat.actions)  # (B,)
    advantages = gae(rollout.rewards, rollout.values, rollout.next_values, rollout.terminated, rollout.truncated,
                     0.99, 0.95)[0].reshape(-1)
    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    return PolicyPair(new.float(), flat.log_probs.clone(), advantages)


def policy_pair(env_id: str = CARTPOLE, seed: int = 0) -> PolicyPair:
    """A fresh copy of the (cached) pair for ``env_id``: 16 x 8 steps, or 8 x 8 for HalfCheetah."""
    spread = {CARTPOLE: 1.5, PENDULUM: 0.3, HALFCHEETAH: 0.05}[env_id]
    n_envs = 8 if env_id == HALFCHEETAH else 16
    pair = _pair(env_id, seed, 8, n_envs, spread)
    pair = PolicyPair(*(x.clone() for x in pair))
    rho = (pair.new_log_probs - pair.old_log_probs).exp()
    inside = ((rho - 1).abs() < EPS).float().mean()
    assert 0.05 < inside < 0.95, f"the check's ratios should fall both inside and outside the clip range ({inside:.2f})"
    return pair


def regions(rho: torch.Tensor, advantages: torch.Tensor, eps: float) -> dict[str, torch.Tensor]:
    """Boolean masks (B,): where the clipped objective is flat in rho (``zero``: rho > 1 + eps with A > 0, or
    rho < 1 - eps with A < 0) and where it is rho * A (``active``: the rest)."""
    zero = ((rho > 1 + eps) & (advantages > 0)) | ((rho < 1 - eps) & (advantages < 0))
    return {"zero": zero, "active": ~zero}


# --------------------------------------------------------------------------- results

def as_vector(x, like: torch.Tensor, what: str) -> torch.Tensor:
    """A returned (B,) float tensor, finite, as float32; otherwise a Hint that says what it is. (A float64
    tensor passes here: the dtype the docstring asks for is a check of its own, common.check_float32.)"""
    if not isinstance(x, torch.Tensor):
        raise Hint(f"{what}: returned {type(x).__name__}; expected a torch.Tensor of shape (B,)")
    if x.shape != like.shape:
        raise Hint(f"{what}: shape {tuple(x.shape)}; expected {tuple(like.shape)}, one number per sample")
    if not x.dtype.is_floating_point:
        raise Hint(f"{what}: dtype {x.dtype}; expected a float tensor")
    if not torch.isfinite(x).all():
        raise Hint(f"{what} contains nan or inf")
    return x.float()


def as_scalar(x, what: str) -> float:
    """A returned scalar (0-d tensor or number), finite, as a float."""
    if isinstance(x, torch.Tensor) and x.numel() == 1:
        x = x.reshape(()).item()
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise Hint(f"{what}: returned {type(x).__name__}; expected a scalar tensor")
    if not torch.isfinite(torch.tensor(float(x))):
        raise Hint(f"{what} is nan or inf")
    return float(x)


def as_diagnostics(out) -> tuple[float, float]:
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise Hint(f"returned {type(out).__name__}; expected a pair (approx_kl, clip_fraction)")
    return as_scalar(out[0], "approx_kl"), as_scalar(out[1], "clip_fraction")


def surrogate_grad(fn, rho: torch.Tensor, advantages: torch.Tensor, eps: float, grad_advantages: bool = False):
    """(loss, dL/drho (B,), dL/dA (B,)) of ``fn(rho, advantages, eps)``, with rho (and, if asked, A) leaves."""
    rho = rho.detach().clone().requires_grad_(True)
    advantages = advantages.detach().clone().requires_grad_(grad_advantages)
    loss = as_loss(fn(rho, advantages, eps))
    loss.backward()
    zero = torch.zeros_like(rho)
    return (loss.detach(), zero if rho.grad is None else rho.grad.clone(),
            zero if advantages.grad is None else advantages.grad.clone())


def _clip_log_ratio(rho, a, eps):
    clipped = torch.exp(torch.clamp(torch.log(rho), -eps, eps)) * a
    return -torch.min(rho * a, clipped).mean()


# Classic wrong surrogates, each with what it does wrong: an answer whose loss and gradient both match one of
# them is told its mistake by name (the checks would otherwise say only that it differs).
SURROGATE_MISTAKES = {
    "the log-ratio clipped to [-eps, eps] (exp(clamp(log rho, -eps, eps))): PPO clips rho itself to "
    "[1 - eps, 1 + eps], and exp(+-eps) is not 1 +- eps": _clip_log_ratio,
    "a one-sided clip (rho capped at 1 + eps only): clip rho to [1 - eps, 1 + eps], both bounds":
        lambda rho, a, eps: -torch.min(rho * a, torch.clamp(rho, max=1 + eps) * a).mean(),
    "a one-sided clip (rho floored at 1 - eps only): clip rho to [1 - eps, 1 + eps], both bounds":
        lambda rho, a, eps: -torch.min(rho * a, torch.clamp(rho, min=1 - eps) * a).mean(),
    "the min taken after the mean (min of the two batch means): take the min per sample, then the mean":
        lambda rho, a, eps: -torch.min((rho * a).mean(), (torch.clamp(rho, 1 - eps, 1 + eps) * a).mean()),
    "the clipped term alone, without the min: the min with the unclipped rho A is what makes the bound "
    "pessimistic (a move back is never stopped)":
        lambda rho, a, eps: -(torch.clamp(rho, 1 - eps, 1 + eps) * a).mean(),
}


def name_surrogate_mistake(loss: torch.Tensor, grad: torch.Tensor, rho: torch.Tensor, advantages: torch.Tensor,
                           eps: float) -> None:
    """A Hint naming the classic mistake whose loss and gradient into rho are those of the submission's, if any."""
    for what, fn in SURROGATE_MISTAKES.items():
        their_loss, their_grad, _ = surrogate_grad(fn, rho, advantages, eps)
        if torch.isclose(loss, their_loss, rtol=1e-5, atol=1e-6) and torch.allclose(grad, their_grad, rtol=1e-4,
                                                                                   atol=1e-7):
            raise Hint(f"your loss and its gradient are those of {what}")


# --------------------------------------------------------------------------- learning runs

def require_cartpole_learning(ratio, surrogate) -> None:
    """The learning check: the course's PPO (``PPOConfig()``, ``PPO_LOOP``: RL-Zoo's CartPole settings, 8 workers x
    32 steps, 20 epochs) with these functions must reach a mean evaluation return of 475 (5 episodes, every 5000 steps)
    within 60k steps on a majority of seeds 0-2; otherwise a :class:`Hint` with each seed's outcome.

    Budget measured with the reference solutions on seeds 0-9 (tests/course/test_ppo.py's docstring has the
    command and the numbers): the first evaluation at 475 came at 5k-40k steps, median 20k; seeds 0, 1 and 2
    at 20k, 40k and 15k. 60k steps leave a margin of 20k beyond the slowest of them."""
    def train(seed):
        return train_ppo(CARTPOLE, ratio=ratio, surrogate=surrogate,
                         loop=replace(PPO_LOOP, total_steps=LEARNING_BUDGET, stop_at=475.0), seed=seed,
                         show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 2, 1))  # the quicker two first: a pass usually needs only them
    if wins < 2:
        raise Hint("; ".join(lines))


LEARNING_BUDGET = 60_000  # environment steps (see require_cartpole_learning)
