"""Notebook 08 -- SAC with automatic temperature tuning: reference solutions."""

import math

import torch
import torch.nn.functional as F

from course.replay import Batch
# SAC keeps DDPG's soft update for its target critics: the grader's SAC learning check trains with it
# (``reference.soft_update``), as the student process refuses ``import solutions`` once the student's code is in.
from solutions.nb06_ddpg import soft_update  # noqa: F401


def squashed_gaussian_sample(mean: torch.Tensor, log_std: torch.Tensor, eps: torch.Tensor,
                             action_low: torch.Tensor, action_high: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """A reparameterised sample of the squashed Gaussian policy and its log-density, per dimension j:

        u_j = mean_j + exp(log_std_j) * eps_j                   (a Gaussian sample, differentiable)
        a_j = center_j + half_width_j * tanh(u_j)               (squashed and scaled into the box)
        log pi(a | s) = sum_j [ log N(u_j; mean_j, std_j) - log(half_width_j) - log(1 - tanh(u_j)^2) ]

    with center = (high + low) / 2 and half_width = (high - low) / 2. The last term is the change of
    variables through tanh; compute it in the stable form log(1 - tanh(u)^2) = 2 (log 2 - u -
    softplus(-2u)), which stays finite where tanh(u) rounds to +-1. ``eps`` is standard normal noise
    drawn for you; the gradient must reach mean and log_std through both results.

    Args:
        mean, log_std, eps: (B, act_dim) float32 tensors.
        action_low, action_high: (act_dim,) float32 tensors, the action box.

    Returns:
        action: (B, act_dim) float32 tensor inside [action_low, action_high];
        log_prob: (B,) float32 tensor, log pi(a | s) summed over the action dimensions.
    """
    std = log_std.exp()
    u = mean + std * eps  # (B, act_dim)
    center, half_width = (action_high + action_low) / 2, (action_high - action_low) / 2
    action = center + half_width * torch.tanh(u)
    gaussian = -0.5 * eps ** 2 - log_std - 0.5 * math.log(2 * math.pi)  # log N(u; mean, std), (u - mean) / std = eps
    log_det = torch.log(half_width) + 2 * (math.log(2) - u - F.softplus(-2 * u))  # log |da/du|, (B, act_dim)
    return action, (gaussian - log_det).sum(dim=-1)


def soft_target(batch: Batch, next_action: torch.Tensor, next_log_prob: torch.Tensor,
                critic_target: torch.nn.Module, alpha: torch.Tensor, gamma: float) -> torch.Tensor:
    """SAC's critic target, the soft Bellman backup with clipped double Q:

        y = r + gamma * (1 - terminated) * ( min(Q'_1(s', a'), Q'_2(s', a')) - alpha * log pi(a' | s') )

    where a' ~ pi(. | s') was sampled from the current (online) policy at the next observations and
    ``next_log_prob`` is its log-density: SAC has no target actor. Only ``batch.terminated`` stops the
    bootstrap. No gradient flows through y (alpha included: it has its own loss).

    Args:
        batch: B replayed transitions (course.replay.Batch); this uses batch.reward (B,),
            batch.next_obs (B, obs_dim) and batch.terminated (B,), 1.0 where next_obs is terminal,
            all float32.
        next_action: (B, act_dim); next_log_prob: (B,).
        critic_target: (obs, action) -> (q1 (B,), q2 (B,)), the two target critics.
        alpha: 0-dim tensor, the temperature (it may require grad).
        gamma: the discount factor.

    Returns:
        y: (B,) float32 tensor that does not require grad.
    """
    with torch.no_grad():
        q1, q2 = critic_target(batch.next_obs, next_action)
        soft_value = torch.min(q1, q2) - alpha * next_log_prob  # (B,) V'(s') = min Q' - alpha log pi
        return batch.reward + gamma * (1.0 - batch.terminated) * soft_value


def sac_actor_loss(batch: Batch, action: torch.Tensor, log_prob: torch.Tensor, critic: torch.nn.Module,
                   alpha: torch.Tensor) -> torch.Tensor:
    """The actor's loss, the KL to the Boltzmann policy exp(Q / alpha) / Z up to terms without theta:

        L(theta) = mean_i ( alpha * log pi(a_i | s_i) - min(Q_1(s_i, a_i), Q_2(s_i, a_i)) )

    where a_i ~ pi(. | s_i) is a fresh reparameterised sample at the batch's observations (``action``,
    ``log_prob``: both carry gradient into the actor), not the stored batch.action. alpha is a constant
    here (detach it).

    Args:
        batch: B replayed transitions (course.replay.Batch); only batch.obs (B, obs_dim) float32 is
            used: the states at which ``action`` was sampled.
        action: (B, act_dim); log_prob: (B,).
        critic: (obs, action) -> (q1 (B,), q2 (B,)), the online critics.
        alpha: 0-dim tensor (it may require grad).

    Returns:
        loss: a scalar tensor whose gradient reaches the actor through action and log_prob.
    """
    q1, q2 = critic(batch.obs, action)
    return (alpha.detach() * log_prob - torch.min(q1, q2)).mean()


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """The temperature's loss, the dual of the constraint "entropy >= target_entropy", on log alpha:

        L(log alpha) = - mean_i  log_alpha * (log pi(a_i | s_i) + target_entropy)

    so that gradient descent raises alpha when the policy's entropy -E[log pi] is below the target and
    lowers it when above. log pi is a constant here (detach it: this loss must not move the policy).
    This is Stable-Baselines3's form. CleanRL's form, with alpha = exp(log_alpha) in place of
    log_alpha, that is -mean_i exp(log_alpha) * (log pi(a_i | s_i) + target_entropy), is accepted
    too: its gradient on log_alpha has the same sign and is alpha times this one.

    Args:
        log_alpha: 0-dim tensor that requires grad.
        log_prob: (B,), log pi(a_i | s_i) of fresh samples (it may carry gradient into the actor).
        target_entropy: the target entropy in nats, -dim(A) by default.

    Returns:
        loss: a scalar tensor whose gradient reaches log_alpha only.
    """
    return -(log_alpha * (log_prob.detach() + target_entropy)).mean()
