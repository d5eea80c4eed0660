"""Problems with known answers for the notebook 05 checks (public: ships with the checks).

:func:`lqr_case` is a linear-quadratic problem (course/lqr.py) with a stabilising gain theta, its exact
critic Q^theta and a batch of states (:func:`course.lqr.sigma_points`) on which an average of a
quadratic function is its exact expectation under the discounted state distribution, so that the
deterministic policy gradient on that batch IS grad_theta J (closed form, checked against finite
differences in tests/course/test_lqr.py). :func:`network_case` puts the course's Actor and Critic on
real Pendulum or HalfCheetah states, in float64 so that finite differences are accurate.
"""

from __future__ import annotations

import copy
from typing import NamedTuple

import numpy as np
import torch

from course.lqr import LQR, exact_critic, linear_actor, random_lqr, sigma_points
from grader.checks import Hint
from grader.suites.continuous import action_space, actor, critic, real_batch


class Case(NamedTuple):
    lqr: LQR | None
    theta: np.ndarray | None
    actor: torch.nn.Module
    critic: torch.nn.Module
    obs: torch.Tensor  # (B, n) float64


def lqr_case(n: int, m: int, seed: int, sigma: float = 0.0) -> Case:
    """A random n-state, m-action LQR, a stabilising gain near 0 and the sigma points of its state moment."""
    rng = np.random.default_rng(seed)
    lqr = random_lqr(n, m, rng)
    theta = 0.3 * rng.standard_normal((m, n))
    while not lqr.is_stable(theta):
        theta *= 0.5
    obs = torch.as_tensor(sigma_points(lqr.state_moment(theta, sigma)))
    return Case(lqr, theta, linear_actor(theta), exact_critic(lqr, theta, sigma), obs)


def network_case(env_id: str, seed: int, n_states: int = 32) -> Case:
    """The course's Actor and Critic (float64) on n_states real states of ``env_id``."""
    obs = real_batch(env_id, seed).obs[:n_states].double()
    space = action_space(env_id)
    mu = actor(obs.shape[1], space, seed).double()
    q = critic(obs.shape[1], space.shape[0], seed + 1).double()
    return Case(None, None, mu, q, obs)


def fresh(case: Case) -> Case:
    return case._replace(actor=copy.deepcopy(case.actor), critic=copy.deepcopy(case.critic), obs=case.obs.clone())


def as_gradient(out, actor: torch.nn.Module) -> list[torch.Tensor]:
    """The returned gradient as a list of finite tensors, one per actor parameter, of its shape; else a Hint."""
    params = list(actor.parameters())
    if isinstance(out, torch.Tensor) and len(params) == 1:
        out = [out]
    if not isinstance(out, (list, tuple)):
        raise Hint(f"returned {type(out).__name__}; expected a list with one tensor per parameter of the actor "
                   f"({len(params)} here)")
    if len(out) != len(params):
        raise Hint(f"returned {len(out)} tensors; the actor has {len(params)} parameters (one gradient each, in "
                   "the order of actor.parameters())")
    grads = []
    for k, (g, p) in enumerate(zip(out, params)):
        if not isinstance(g, torch.Tensor):
            raise Hint(f"entry {k}: {type(g).__name__}; expected a tensor")
        if g.shape != p.shape:
            raise Hint(f"entry {k}: shape {tuple(g.shape)}; the parameter has shape {tuple(p.shape)} (for a linear "
                       "actor, (m, n): one row per action dimension)")
        if not torch.isfinite(g).all():
            raise Hint(f"entry {k} contains nan or inf")
        grads.append(g.detach().to(p.dtype))
    return grads


def flat(grads) -> torch.Tensor:
    return torch.cat([g.reshape(-1) for g in grads])


def mean_q(case: Case) -> float:
    with torch.no_grad():
        return float(case.critic(case.obs, case.actor(case.obs)).mean())


def directional_fd(case: Case, direction: list[torch.Tensor], eps: float = 1e-5) -> float:
    """d/dt of mean_i Q(s_i, mu_{theta + t v}(s_i)) at t = 0, by central differences (float64)."""
    values = []
    for sign in (1.0, -1.0):
        mu = copy.deepcopy(case.actor)
        with torch.no_grad():
            for p, v in zip(mu.parameters(), direction):
                p.add_(sign * eps * v)
        values.append(mean_q(case._replace(actor=mu)))
    return (values[0] - values[1]) / (2 * eps)


def lqr_fd_gradient(lqr: LQR, theta: np.ndarray, sigma: float = 0.0, eps: float = 1e-6) -> np.ndarray:
    """grad_theta J by central differences of the closed-form J, (m, n)."""
    g = np.zeros_like(theta)
    for idx in np.ndindex(theta.shape):
        d = np.zeros_like(theta)
        d[idx] = eps
        g[idx] = (lqr.J(theta + d, sigma) - lqr.J(theta - d, sigma)) / (2 * eps)
    return g


def no_gradient_left(case: Case) -> None:
    """A Hint if a call left gradients in the actor's or the critic's parameters."""
    for who, net in (("critic", case.critic), ("actor", case.actor)):
        if any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters()):
            raise Hint(f"the {who}'s parameters have a .grad after your call: backward() fills the .grad of every "
                       "parameter on the way, the critic's too, and an agent's optimiser would later step with "
                       "them. Return the gradient instead: torch.autograd.grad(output, list(actor.parameters()), "
                       "...) computes it and fills no .grad")


def describe(mine: torch.Tensor, expected, what: str = "gradient") -> str:
    expected = torch.as_tensor(expected, dtype=mine.dtype)
    return (f"your {what} {np.round(mine.numpy(), 4).tolist()}, expected {np.round(expected.numpy(), 4).tolist()} "
            f"(ratio {np.round((mine / expected).numpy(), 3).tolist()})")


def repeated_estimates(fn, case: Case, sigma: float, n_actions: int, seeds) -> torch.Tensor:
    """(R, P) flat estimates, one per seed: fn(actor, critic, obs, sigma, n_actions, Generator(seed))."""
    from grader.checks import calls

    outs = calls(fn, [(case.actor, case.critic, case.obs, sigma, n_actions, torch.Generator().manual_seed(s))
                      for s in seeds])
    return torch.stack([flat(as_gradient(o, case.actor)) for o in outs])


def within_five_sigma(estimates: torch.Tensor, expected: torch.Tensor, extra_var: torch.Tensor | None = None) -> str:
    """'' if every entry of the mean of R estimates is within 5 standard errors of ``expected``; else
    what is off. ``extra_var``: the variance of ``expected`` itself (another estimate's mean)."""
    R = estimates.shape[0]
    mean, var = estimates.mean(0), estimates.var(0) / R
    if extra_var is not None:
        var = var + extra_var
    z = (mean - expected).abs() / var.clamp_min(1e-30).sqrt()
    if (z <= 5).all():
        return ""
    k = int(z.argmax())
    return (f"entry {k}: the mean of {R} estimates is {mean[k].item():.4g} +- {var[k].sqrt().item():.2g} "
            f"(one standard error), the exact gradient {expected[k].item():.4g}: {z[k].item():.0f} standard "
            f"errors away")
