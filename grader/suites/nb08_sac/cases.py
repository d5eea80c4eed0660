"""Networks, policy samples and learning runs for the notebook 08 (SAC) checks (public: ships with the checks).

Transitions are notebook 06's (:mod:`grader.suites.continuous`): real Pendulum-v1 and HalfCheetah-v5
random-action episodes with short time limits (truncated rows in every batch), ``terminated`` rows set by
hand, and :data:`BOX`, six action dimensions with different asymmetric bounds. The policy is the course's
:class:`course.sac.SquashedGaussianActor`, seeded; ``policy_case`` gives its (mean, log_std) on a batch's
observations with noise eps, as :class:`course.sac.SACAgent` hands them to the sampler.

:func:`squash_reference` is the squashed Gaussian written with torch's own distributions
(``TransformedDistribution`` of a diagonal Normal through ``TanhTransform`` and ``AffineTransform``): an
answer is compared with a second, independent derivation, not with a copy of itself.
"""

from __future__ import annotations

from typing import NamedTuple

import gymnasium as gym
import torch
from torch import distributions as D

from course.sac import SACConfig, SquashedGaussianActor, train_sac
from grader.checks import Hint
from grader.suites.common import majority_learns
from grader.suites.continuous import HIDDEN, pendulum_loop


class PolicyCase(NamedTuple):
    mean: torch.Tensor  # (B, act_dim)
    log_std: torch.Tensor  # (B, act_dim)
    eps: torch.Tensor  # (B, act_dim)
    low: torch.Tensor  # (act_dim,)
    high: torch.Tensor  # (act_dim,)

    def args(self, grad: bool = False) -> tuple:
        """Fresh copies; with ``grad`` mean and log_std are leaves that require grad."""
        m, s = self.mean.clone().requires_grad_(grad), self.log_std.clone().requires_grad_(grad)
        return m, s, self.eps.clone(), self.low.clone(), self.high.clone()


def sac_actor(obs_dim: int, space: gym.spaces.Box, seed: int) -> SquashedGaussianActor:
    torch.manual_seed(seed)
    return SquashedGaussianActor(obs_dim, space, HIDDEN)


def policy_case(obs: torch.Tensor, space: gym.spaces.Box, seed: int, mean_scale: float = 1.0) -> PolicyCase:
    """The course actor's (mean, log_std) at ``obs`` (``mean_scale`` multiplies the mean: large values push
    tanh into saturation), and standard normal eps."""
    with torch.no_grad():
        mean, log_std = sac_actor(obs.shape[1], space, seed)(obs)
    eps = torch.randn(mean.shape, generator=torch.Generator().manual_seed(seed + 100))
    return PolicyCase(mean * mean_scale, log_std, eps, torch.as_tensor(space.low), torch.as_tensor(space.high))


def squash_reference(case: PolicyCase) -> tuple[torch.Tensor, torch.Tensor]:
    """(action, log_prob) from torch's distributions: u = mean + std * eps pushed through tanh and the affine
    map onto the box; the density by TransformedDistribution (its TanhTransform uses the stable log-det)."""
    mean, log_std, eps, low, high = case.args()
    tanh = D.TanhTransform(cache_size=1)
    affine = D.AffineTransform((high + low) / 2, (high - low) / 2, event_dim=1, cache_size=1)
    dist = D.TransformedDistribution(D.Independent(D.Normal(mean, log_std.exp()), 1), [tanh, affine])
    action = affine(tanh(mean + log_std.exp() * eps))
    return action.detach(), dist.log_prob(action).detach()


def as_sample(out, case: PolicyCase) -> tuple[torch.Tensor, torch.Tensor]:
    """A returned (action (B, act_dim), log_prob (B,)) pair of finite float32 tensors; otherwise a Hint."""
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise Hint(f"returned {type(out).__name__}; expected a pair (action, log_prob)")
    action, log_prob = out
    B, act_dim = case.mean.shape
    for name, x, shape in (("action", action, (B, act_dim)), ("log_prob", log_prob, (B,))):
        if not isinstance(x, torch.Tensor):
            raise Hint(f"{name}: returned {type(x).__name__}; expected a torch.Tensor of shape {shape}")
        if tuple(x.shape) != shape:
            extra = (" (log pi(a | s) is one number per row: sum over the action dimensions, never over the "
                     "batch)") if name == "log_prob" else ""
            raise Hint(f"{name}: shape {tuple(x.shape)}; expected {shape}{extra}")
        if x.dtype != torch.float32:
            raise Hint(f"{name}: dtype {x.dtype}; expected torch.float32")
        if not torch.isfinite(x).all():
            raise Hint(f"{name} contains nan or inf")
    return action, log_prob


def scalar(loss, what: str = "the loss") -> torch.Tensor:
    if not isinstance(loss, torch.Tensor) or loss.dim() != 0:
        shape = tuple(loss.shape) if isinstance(loss, torch.Tensor) else type(loss).__name__
        raise Hint(f"{what}: returned {shape}; expected a scalar tensor (a mean over the batch)")
    if not torch.isfinite(loss):
        raise Hint(f"{what} is nan or inf")
    return loss


def grad_of(t: torch.Tensor) -> torch.Tensor:
    return torch.zeros_like(t) if t.grad is None else t.grad


# --------------------------------------------------------------------------- learning runs

def require_pendulum_learning(reference, total_steps: int, **functions) -> None:
    """The course's SAC with the reference functions, ``functions`` replacing some of them, must reach a
    mean evaluation return of -250 within ``total_steps`` on a majority of seeds 0-2; else a Hint."""
    fns = dict(sample=reference.squashed_gaussian_sample, target=reference.soft_target,
               actor_loss=reference.sac_actor_loss, temperature_loss=reference.temperature_loss,
               soft_update=reference.soft_update)
    fns.update(functions)

    def train(seed):
        return train_sac("Pendulum-v1", **fns, config=SACConfig(), loop=pendulum_loop(total_steps), seed=seed,
                         show_progress=False)

    wins, lines = majority_learns(train, seeds=(0, 1, 2))
    if wins < 2:
        raise Hint("; ".join(lines))
