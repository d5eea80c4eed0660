"""Notebook 07 -- TD3: reference solutions."""

import torch
import torch.nn.functional as F

from course.replay import Batch
# TD3 keeps DDPG's actor loss and soft update: the grader's TD3 learning checks train with these
# (``reference.ddpg_actor_loss``), as the student process refuses ``import solutions`` once the student's code is in.
from solutions.nb06_ddpg import ddpg_actor_loss, soft_update  # noqa: F401


def td3_target(batch: Batch, target_actor: torch.nn.Module, target_critic: torch.nn.Module, gamma: float,
               eps: torch.Tensor, noise_std: torch.Tensor, noise_clip: torch.Tensor,
               action_low: torch.Tensor, action_high: torch.Tensor) -> torch.Tensor:
    """TD3's critic target, with target policy smoothing and clipped double Q-learning:

        noise = clip(noise_std * eps, -noise_clip, noise_clip)             per dimension
        a'    = clip(mu'(s') + noise, action_low, action_high)              per dimension
        y     = r + gamma * (1 - terminated) * min(Q'_1(s', a'), Q'_2(s', a'))

    ``eps`` is standard normal noise drawn for you, so that a target can be
    reproduced exactly. Only ``batch.terminated`` stops the bootstrap; no gradient
    flows through y.

    Args:
        target_critic: (obs, action) -> (q1 (B,), q2 (B,)), the two target critics.
        eps: (B, act_dim) standard normal noise.
        noise_std, noise_clip, action_low, action_high: (act_dim,) tensors, in action units.

    Returns:
        y: (B,) float32 tensor that does not require grad.
    """
    with torch.no_grad():
        noise = torch.clamp(noise_std * eps, -noise_clip, noise_clip)
        next_action = torch.clamp(target_actor(batch.next_obs) + noise, action_low, action_high)
        q1, q2 = target_critic(batch.next_obs, next_action)
        return batch.reward + gamma * (1.0 - batch.terminated) * torch.min(q1, q2)


def twin_critic_loss(critic: torch.nn.Module, batch: Batch, y: torch.Tensor) -> torch.Tensor:
    """Both critics regress on the same target y (mean squared errors, summed):

        L = mean_i (Q_1(s_i, a_i) - y_i)^2 + mean_i (Q_2(s_i, a_i) - y_i)^2

    Args:
        critic: (obs, action) -> (q1 (B,), q2 (B,)).

    Returns:
        loss: a scalar tensor whose gradient reaches both critics.
    """
    q1, q2 = critic(batch.obs, batch.action)
    return F.mse_loss(q1, y) + F.mse_loss(q2, y)


def update_actor_now(n_critic_updates: int, policy_delay: int) -> bool:
    """TD3's delayed policy updates: should the actor and the target networks be updated now?

    ``n_critic_updates`` counts the critic updates done so far, the one just done
    included (1, 2, 3, ...). The actor and targets are updated once every
    ``policy_delay`` critic updates, after the d-th, 2d-th, ... one
    (``policy_delay = 1`` is DDPG: every time).
    """
    return n_critic_updates % policy_delay == 0
