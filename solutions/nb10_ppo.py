"""Notebook 10 -- PPO, the clipped surrogate: reference solutions."""

import torch


def probability_ratio(new_log_probs: torch.Tensor, old_log_probs: torch.Tensor) -> torch.Tensor:
    """The probability ratio of each sampled action under the new and the old policy,

        rho_i = pi_theta(a_i | s_i) / pi_theta_old(a_i | s_i) = exp(log pi_theta(a_i | s_i) - log pi_theta_old(a_i | s_i))

    computed from log-probabilities (the probabilities themselves underflow for
    unlikely actions and for continuous actions are densities). The old
    log-probabilities were stored when the rollout was collected: they are
    fixed numbers, so no gradient may flow into them; the gradient flows into
    the new ones.

    Args:
        new_log_probs: (B,) log pi_theta(a_i | s_i), with gradient into the policy being optimised.
        old_log_probs: (B,) log pi_theta_old(a_i | s_i) of the policy that collected the data.

    Returns:
        rho: (B,) float32 tensor.
    """
    return torch.exp(new_log_probs - old_log_probs.detach())


def clipped_surrogate_loss(rho: torch.Tensor, advantages: torch.Tensor, clip_eps: float) -> torch.Tensor:
    """PPO-CLIP's policy loss, to be minimised: minus the clipped surrogate objective,

        L = -mean_i min(rho_i * A_i, clip(rho_i, 1 - clip_eps, 1 + clip_eps) * A_i)

    The ratio is clipped, not the advantage, and the minimum of the two terms
    is taken: the objective is a pessimistic bound, so it stops rewarding a
    move of rho beyond 1 + clip_eps when A > 0 and below 1 - clip_eps when
    A < 0 (the gradient there is exactly 0), and never stops a move back. The
    advantages are fixed weights: no gradient may flow into them.
    ``clip_eps = float("inf")`` means no clipping at all.

    Args:
        rho: (B,) probability ratios, with gradient.
        advantages: (B,) advantage estimates.
        clip_eps: epsilon > 0 (PPO's default 0.2), or inf.

    Returns:
        loss: a scalar tensor.
    """
    advantages = advantages.detach()
    unclipped = rho * advantages
    clipped = torch.clamp(rho, 1.0 - clip_eps, 1.0 + clip_eps) * advantages
    return -torch.min(unclipped, clipped).mean()


def ppo_diagnostics(new_log_probs: torch.Tensor, old_log_probs: torch.Tensor,
                    clip_eps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """How far the new policy has moved from the old one, on the sampled actions:

        approx_kl     = mean_i((rho_i - 1) - log rho_i),   log rho_i = new_log_probs_i - old_log_probs_i
        clip_fraction = mean_i(1 if |rho_i - 1| > clip_eps else 0)

    approx_kl estimates KL(pi_theta_old || pi_theta) from samples of the old
    policy without bias, and each of its terms is >= 0 (Schulman's "k3"
    estimator, used by SB3 and CleanRL for early stopping). clip_fraction is
    the share of samples whose ratio lies outside [1 - clip_eps, 1 + clip_eps].
    Both are numbers to watch, not losses: no gradient flows through them.

    Args:
        new_log_probs, old_log_probs: (B,) log-probabilities of the sampled actions.
        clip_eps: epsilon of the clip (inf: no sample counts as clipped).

    Returns:
        (approx_kl, clip_fraction): two scalar float32 tensors.
    """
    with torch.no_grad():
        log_rho = new_log_probs - old_log_probs
        rho = torch.exp(log_rho)
        approx_kl = ((rho - 1.0) - log_rho).mean()
        clip_fraction = ((rho - 1.0).abs() > clip_eps).float().mean()
    return approx_kl, clip_fraction
