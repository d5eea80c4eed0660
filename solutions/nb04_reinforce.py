"""Notebook 04 -- REINFORCE, the stochastic policy gradient: reference solutions."""

import torch


def reward_to_go(rewards: torch.Tensor, terminated: torch.Tensor, truncated: torch.Tensor,
                 next_values: torch.Tensor, gamma: float) -> torch.Tensor:
    """The discounted reward-to-go of every step of a flat batch of B steps that holds several
    episodes one after the other:

        G_t = r_t + gamma * G_{t+1}                  inside an episode
        G_t = r_t                                    where the episode terminated at t
        G_t = r_t + gamma * next_values[t]           where the episode was truncated at t

    computed backwards from the last step. Every episode in the batch ends (the last step is
    terminated or truncated), and the sum never runs from one episode into the next: the step
    after an episode's end is the first step of another episode. A truncated episode (a time limit,
    or the end of the batch) still had a future: it bootstraps from ``next_values[t]``, the value
    estimate of its real next observation. No gradient flows through the result.

    Args:
        rewards, terminated, truncated, next_values: (B,) float32 tensors; terminated[t] and
            truncated[t] are 1.0 at the last step of an episode that ended that way, else 0.0.
            Both can be 1.0 at the same step (Gymnasium reports both when a pole falls on the
            time limit's last step): then terminated wins, G_t = r_t.
        gamma: the discount factor.

    Returns:
        returns: (B,) float32 tensor, G_t for every step.
    """
    r, term, trunc, nv = (x.detach().tolist() for x in (rewards, terminated, truncated, next_values))
    returns = [0.0] * len(r)
    following = 0.0  # G_{t+1} within the episode
    for t in reversed(range(len(r))):
        if term[t]:
            following = 0.0  # a terminal state: nothing follows
        elif trunc[t]:
            following = nv[t]  # cut with a future: bootstrap from the value estimate
        returns[t] = r[t] + gamma * following
        following = returns[t]
    returns = torch.tensor(returns, dtype=torch.float32)
    return returns


def reinforce_loss(log_probs: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """The policy-gradient surrogate loss, to be minimised, on a batch of B steps:

        L = -mean_i(weights_i * log pi(a_i | s_i))

    Its gradient is minus the REINFORCE estimator, -1/B sum_i weights_i grad log pi(a_i | s_i),
    so a gradient-descent step on L ascends J. The weights (returns-to-go or advantages) are fixed
    numbers: no gradient may flow through them. The same loss serves a categorical and a Gaussian
    policy: for a Gaussian, log pi(a | s) is already summed over the action's dimensions.

    Args:
        log_probs: (B,) log pi_theta(a_i | s_i), with gradient into the policy.
        weights: (B,) the weight of each step.

    Returns:
        loss: a scalar tensor.
    """
    return -(weights.detach() * log_probs).mean()


def normalized_advantages(returns: torch.Tensor, baseline: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """Advantages with a baseline, standardised over the batch:

        A_i = G_i - b(s_i),     weights_i = (A_i - mean(A)) / (std(A) + eps)

    with the standard deviation over the batch (either convention, dividing by B or by B - 1, is fine).
    The baseline does not depend on the action, so subtracting it leaves the gradient's expectation
    unchanged; it is a fixed number here (a critic's output: no gradient may flow into it through
    the weights).

    Args:
        returns: (B,) float32 tensor, G_i.
        baseline: (B,) float32 tensor, b(s_i) (may require grad).
        eps: keeps the division finite when every advantage is the same.

    Returns:
        weights: (B,) float32 tensor, mean 0 and standard deviation 1 (unless all A_i are equal).
    """
    advantages = (returns - baseline).detach()
    return (advantages - advantages.mean()) / (advantages.std() + eps)
