"""Notebook 03 -- deep Q-networks: reference solutions."""

import numpy as np
import torch
import torch.nn.functional as F

from course.replay import Batch


def linear_epsilon(step: int, eps_start: float, eps_end: float, decay_steps: int) -> float:
    """The exploration rate at environment step ``step`` (0, 1, 2, ...): annealed linearly.

    epsilon falls in a straight line from ``eps_start`` at step 0 to ``eps_end``
    at step ``decay_steps``, and stays at ``eps_end`` afterwards.

    Returns:
        epsilon: a float between eps_end and eps_start.
    """
    fraction = min(step / decay_steps, 1.0)
    return eps_start + fraction * (eps_end - eps_start)


def dqn_target(target_net: torch.nn.Module, batch: Batch, gamma: float) -> torch.Tensor:
    """The DQN regression target for each transition of the batch:

        y = r + gamma * (1 - terminated) * max_a' Q_target(s', a')

    Only ``batch.terminated`` stops the bootstrap; a transition cut by the time
    limit (``batch.truncated``) still has a future worth max_a' Q_target(s', a').
    The target is a constant for the loss: no gradient may flow through it
    (compute it under ``torch.no_grad()``).

    Args:
        target_net: maps (B, obs_dim) observations to (B, A) action values.
        batch: a :class:`course.replay.Batch`; reward, terminated and truncated are (B,) float32.
        gamma: the discount factor.

    Returns:
        y: (B,) float32 tensor that does not require grad.
    """
    with torch.no_grad():
        next_value = target_net(batch.next_obs).max(dim=1).values
        return batch.reward + gamma * (1.0 - batch.terminated) * next_value


def double_dqn_target(online_net: torch.nn.Module, target_net: torch.nn.Module, batch: Batch,
                      gamma: float) -> torch.Tensor:
    """The Double DQN target (van Hasselt et al., 2016):

        a* = argmax_a' Q_online(s', a')                        (select with the online network)
        y  = r + gamma * (1 - terminated) * Q_target(s', a*)   (evaluate with the target network)

    Same rules as :func:`dqn_target`: only ``terminated`` stops the bootstrap,
    and no gradient flows through y.

    Returns:
        y: (B,) float32 tensor that does not require grad.
    """
    with torch.no_grad():
        best = online_net(batch.next_obs).argmax(dim=1, keepdim=True)
        next_value = target_net(batch.next_obs).gather(1, best).squeeze(1)
        return batch.reward + gamma * (1.0 - batch.terminated) * next_value


def dqn_loss(q_net: torch.nn.Module, batch: Batch, y: torch.Tensor) -> torch.Tensor:
    """The Huber loss between Q(s, a) of the actions taken and the targets y, averaged over the batch.

        huber(x) = x^2 / 2 if |x| <= 1 else |x| - 1/2,   x = Q(s_i, a_i) - y_i

    ``batch.action`` is a (B,) int64 tensor; pick each row's Q-value of its own
    action (``q_net(batch.obs)`` is (B, A)).

    Returns:
        loss: a scalar tensor through which the gradient reaches q_net's parameters.
    """
    q_taken = q_net(batch.obs).gather(1, batch.action.unsqueeze(1)).squeeze(1)
    return F.smooth_l1_loss(q_taken, y)


def prioritized_sampling(td_errors: np.ndarray, alpha: float, beta: float,
                         eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Sampling probabilities and importance weights of prioritized replay (Schaul et al., 2016).

        priority  p_i = |delta_i| + eps
        P(i)      = p_i^alpha / sum_k p_k^alpha
        w_i       = (N * P(i))^(-beta) / max_k (N * P(k))^(-beta)

    alpha = 0 is uniform sampling; beta = 1 fully corrects the bias that
    non-uniform sampling puts into the expected update. Weights are normalised
    by their maximum, so that they only ever scale updates down.

    Args:
        td_errors: (N,) TD errors of the N stored transitions.

    Returns:
        probs: (N,) sampling probabilities (summing to 1).
        weights: (N,) importance weights in (0, 1].
    """
    priorities = (np.abs(td_errors) + eps) ** alpha
    probs = priorities / priorities.sum()
    weights = (len(td_errors) * probs) ** (-beta)
    return probs, weights / weights.max()
