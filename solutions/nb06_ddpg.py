"""Notebook 06 -- DDPG: reference solutions."""

import numpy as np
import torch
import torch.nn.functional as F

from course.replay import Batch


def ou_noise_step(x: np.ndarray, kappa: float, x_bar: float, sigma: float, dt: float,
                  rng: np.random.Generator) -> np.ndarray:
    """One Euler-Maruyama step of the Ornstein-Uhlenbeck process, per action dimension:

        x' = x + kappa * (x_bar - x) * dt + sigma * sqrt(dt) * z,    z ~ N(0, I)

    The process is pulled back towards its mean ``x_bar`` at rate ``kappa``, so successive
    noise values are correlated in time (useful for exploring with inertia).
    Draw z from ``rng`` (``rng.standard_normal``), one value per dimension.

    Args:
        x: (act_dim,) float, the current noise.

    Returns:
        x_next: (act_dim,) float; ``x`` itself is left unchanged.
    """
    return x + kappa * (x_bar - x) * dt + sigma * np.sqrt(dt) * rng.standard_normal(x.shape)


def soft_update(target: torch.nn.Module, online: torch.nn.Module, tau: float) -> None:
    """Move every parameter of ``target`` a fraction ``tau`` towards ``online``, in place:

        theta_target <- tau * theta_online + (1 - tau) * theta_target

    ``online`` is left untouched and no gradient is recorded (``torch.no_grad()``).
    """
    with torch.no_grad():
        for p_target, p in zip(target.parameters(), online.parameters()):
            p_target.mul_(1.0 - tau).add_(p, alpha=tau)


def ddpg_critic_target(batch: Batch, target_actor: torch.nn.Module, target_critic: torch.nn.Module,
                       gamma: float) -> torch.Tensor:
    """DDPG's regression target for the critic:

        y = r + gamma * (1 - terminated) * Q'(s', mu'(s'))

    with the *target* actor mu' and the *target* critic Q'. Only
    ``batch.terminated`` stops the bootstrap (a time-limit truncation does not),
    and no gradient flows through y.

    Args:
        target_actor: (B, obs_dim) -> (B, act_dim) actions inside the action box.
        target_critic: (obs (B, obs_dim), action (B, act_dim)) -> (B,) values.

    Returns:
        y: (B,) float32 tensor that does not require grad.
    """
    with torch.no_grad():
        next_q = target_critic(batch.next_obs, target_actor(batch.next_obs))
        return batch.reward + gamma * (1.0 - batch.terminated) * next_q


def ddpg_actor_loss(batch: Batch, actor: torch.nn.Module, critic: torch.nn.Module) -> torch.Tensor:
    """The deterministic policy-gradient loss: minus the critic's value of the actor's actions,

        L(theta) = - mean_i Q(s_i, mu_theta(s_i))

    on the batch's observations (the batch's stored actions play no part). Its
    gradient is the chain rule grad_a Q(s, a)|_{a = mu(s)} * grad_theta mu(s).

    Returns:
        loss: a scalar tensor whose gradient reaches the actor's parameters.
    """
    return -critic(batch.obs, actor(batch.obs)).mean()
