"""Notebook 09 -- A2C and GAE: reference solutions."""

import torch


def n_step_advantages(rewards: torch.Tensor, values: torch.Tensor, next_values: torch.Tensor,
                      terminated: torch.Tensor, truncated: torch.Tensor, gamma: float, n: int) -> torch.Tensor:
    """The n-step advantage of every step of a (T, N) rollout:

        A^(n)_t = r_t + gamma r_{t+1} + ... + gamma^(k-1) r_{t+k-1} + gamma^k V(s_{t+k}) - V(s_t)

    with k = n, or fewer steps where the window reaches the end of the episode or
    of the rollout first: it stops after the step at which the episode ended
    (terminated or truncated) or after the rollout's last row, whichever comes
    first. At the step it stops at, it bootstraps from ``next_values`` (the value
    of that step's real next observation), times (1 - terminated): a terminal
    state is worth 0, a truncated episode's last observation keeps its value.
    Column i is environment i: columns never mix. No gradient flows through the
    result.

    Args:
        rewards, values, next_values, terminated, truncated: (T, N) float32 tensors;
            values[t] = V(s_t), next_values[t] = V(s_{t+1}) of the real next observation.
        n: the number of steps, >= 1.

    Returns:
        advantages: (T, N) float32 tensor.
    """
    T = rewards.shape[0]
    rewards, values, next_values = rewards.detach(), values.detach(), next_values.detach()
    ended = torch.maximum(terminated, truncated)
    advantages = torch.empty_like(rewards)
    for t in range(T):
        total = torch.zeros_like(rewards[0])  # (N,) the discounted rewards so far
        discount = torch.ones_like(rewards[0])  # (N,) gamma^j, 0 once the window has stopped
        bootstrap = torch.zeros_like(rewards[0])  # (N,) gamma^k V(s_{t+k}) where it stopped
        for j in range(min(n, T - t)):
            u = t + j
            total = total + discount * rewards[u]
            last = torch.full_like(ended[u], float(j == n - 1 or u == T - 1))
            stop = torch.maximum(ended[u], last) * (discount > 0)  # (N,) the window stops at u
            bootstrap = bootstrap + stop * gamma * discount * (1 - terminated[u]) * next_values[u]
            discount = discount * gamma * (1 - stop)
        advantages[t] = total + bootstrap - values[t]
    return advantages


def gae_advantages(rewards: torch.Tensor, values: torch.Tensor, next_values: torch.Tensor,
                   terminated: torch.Tensor, truncated: torch.Tensor, gamma: float,
                   lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a (T, N) rollout, and the critic's targets:

        delta_t = r_t + gamma * (1 - terminated_t) * V(s_{t+1}) - V(s_t)
        A_t     = delta_t + gamma * lam * (1 - terminated_t) * (1 - truncated_t) * A_{t+1}
        R_t     = A_t + V(s_t)

    backwards from the last row, where A_{T} = 0 (the rollout's end: its delta
    already bootstraps from next_values). ``next_values[t]`` is V of the real next
    observation of step t, also where the episode ended there. Only ``terminated``
    zeroes V(s_{t+1}) in delta; the sum over later deltas stops at every episode
    end, terminated or truncated (the next row is another episode). Columns never
    mix. No gradient flows through either result.

    Args:
        rewards, values, next_values, terminated, truncated: (T, N) float32 tensors.

    Returns:
        advantages: (T, N) float32 tensor;
        returns: (T, N) float32 tensor, advantages + values (the critic's regression target).
    """
    with torch.no_grad():
        deltas = rewards + gamma * (1.0 - terminated) * next_values - values  # (T, N)
        carry = gamma * lam * (1.0 - terminated) * (1.0 - truncated)  # (T, N): 0 at every episode end
        advantages = torch.zeros_like(deltas)
        running = torch.zeros_like(deltas[0])  # (N,) A_{t+1}
        for t in reversed(range(deltas.shape[0])):
            running = deltas[t] + carry[t] * running
            advantages[t] = running
        return advantages, advantages + values


def a2c_loss(log_probs: torch.Tensor, values: torch.Tensor, entropy: torch.Tensor, advantages: torch.Tensor,
             returns: torch.Tensor, value_coef: float, entropy_coef: float) -> torch.Tensor:
    """The advantage actor-critic loss, to be minimised, on a batch of B steps:

        L = -mean_i(A_i * log pi(a_i | s_i)) + value_coef * mean_i((R_i - V(s_i))^2)
            - entropy_coef * mean_i(H[pi(. | s_i)])

    The advantages A and the returns R are fixed numbers (they were computed from
    the critic, so they may carry a gradient: none may flow through them). The
    entropy term is subtracted: minimising L raises the entropy.

    Args:
        log_probs: (B,) log pi_theta(a_i | s_i), with gradient into the actor.
        values: (B,) V_phi(s_i), with gradient into the critic.
        entropy: (B,) the policy's entropy at s_i, with gradient into the actor.
        advantages, returns: (B,) tensors.

    Returns:
        loss: a scalar tensor.
    """
    advantages, returns = advantages.detach(), returns.detach()
    policy_loss = -(advantages * log_probs).mean()
    value_loss = ((returns - values) ** 2).mean()
    return policy_loss + value_coef * value_loss - entropy_coef * entropy.mean()
