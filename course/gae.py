"""Generalised advantage estimation (Schulman et al. 2016), the course's own copy for the notebooks
after 09.

Notebook 09 asks for GAE as its Exercise 2; notebook 10 (PPO) needs advantages too, and every
notebook is graded on its own, so PPO's agent uses this implementation and never the student's
notebook-09 answer. It computes the same numbers as notebook 09's specification (tests/course/test_gae.py
compares them), in the same backward recursion over a ``(T, N)`` rollout::

    delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t)
    A_t     = delta_t + gamma lam (1 - terminated_t)(1 - truncated_t) A_{t+1},   A_T = 0
    R_t     = A_t + V(s_t)

Only ``terminated`` zeroes the bootstrap; both flags stop the sum (the next row is another episode).
"""

from __future__ import annotations

import torch

# What this module answers (grader/authoring/release.py: it ships once these notebooks are closed): GAE itself,
# and with lam = 1 the bootstrapped reward-to-go.
ANSWERS = {"04_reinforce": ("reward_to_go",), "09_a2c_gae": ("gae_advantages",)}


@torch.no_grad()
def gae(rewards: torch.Tensor, values: torch.Tensor, next_values: torch.Tensor, terminated: torch.Tensor,
        truncated: torch.Tensor, gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """GAE(gamma, lam) advantages and the critic's targets of a rollout.

    Args:
        rewards, values, next_values, terminated, truncated: (T, N) float32; ``next_values[t]`` is V of
            the real next observation of step t (course.rollout), also where the episode ended.

    Returns:
        (advantages, returns): (T, N) float32 each, no gradient; returns = advantages + values.
    """
    deltas = rewards + gamma * (1.0 - terminated) * next_values - values  # (T, N)
    carry = gamma * lam * (1.0 - terminated) * (1.0 - truncated)  # (T, N): 0 at every episode end
    advantages = torch.empty_like(deltas)
    running = torch.zeros_like(deltas[0])  # (N,) A_{t+1}
    for t in range(deltas.shape[0] - 1, -1, -1):
        running = deltas[t] + carry[t] * running
        advantages[t] = running
    return advantages, advantages + values
