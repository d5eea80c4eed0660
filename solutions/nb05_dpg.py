"""Notebook 05 -- the deterministic policy gradient: reference solutions."""

import torch


def dpg_gradient(actor: torch.nn.Module, critic: torch.nn.Module, obs: torch.Tensor) -> list[torch.Tensor]:
    """The deterministic policy gradient of the actor mu_theta, from the critic Q, on a batch of B states:

        g = (1 / B) sum_i  grad_a Q(s_i, a)|_{a = mu_theta(s_i)}  grad_theta mu_theta(s_i)

    by the chain rule, action dimension by action dimension: the critic's slope in action space at
    the actor's action, pushed back through the actor to its parameters. It is the gradient of
    (1 / B) sum_i Q(s_i, mu_theta(s_i)) with respect to theta, for ascent (no minus sign). The critic
    is only read: no gradient may be left in any parameter's ``.grad`` (the critic's or the actor's),
    and nothing is changed.

    Args:
        actor: (B, n) -> (B, m), the deterministic policy mu_theta.
        critic: (obs (B, n), action (B, m)) -> (B,), Q(s, a).
        obs: (B, n) states.

    Returns:
        one tensor per parameter of ``actor``, in the order of ``actor.parameters()``, each of that
        parameter's shape and dtype, without gradient history.
    """
    params = list(actor.parameters())
    # step 1-2: the actor's actions, and the critic's slope there (a leaf, so Q's graph stops at a)
    actions = actor(obs)  # (B, m), with gradient into theta
    a = actions.detach().requires_grad_(True)  # (B, m)
    (grad_a,) = torch.autograd.grad(critic(obs, a).sum(), a)  # (B, m): row i is grad_a Q(s_i, a) at a = mu(s_i)
    # step 3-5: push the (B, m) slopes back through the actor (a vector-Jacobian product), mean over i
    grads = torch.autograd.grad(actions, params, grad_outputs=grad_a / obs.shape[0])
    return [g.detach() for g in grads]


def gaussian_pg_estimate(actor: torch.nn.Module, critic: torch.nn.Module, obs: torch.Tensor, sigma: float,
                         n_actions: int, generator: torch.Generator) -> list[torch.Tensor]:
    """The score-function (stochastic) policy-gradient estimate for the Gaussian policy around the actor,
    pi(a | s) = N(mu_theta(s), sigma^2 I), with the critic in place of Q^pi:

        g = (1 / (B M)) sum_i sum_j  Q(s_i, a_ij) grad_theta log pi(a_ij | s_i),
        a_ij = mu_theta(s_i) + sigma eps_ij,  eps_ij ~ N(0, I_m) drawn with ``generator``,
        grad_theta log pi(a | s) = ((a - mu_theta(s)) / sigma^2)^T grad_theta mu_theta(s)

    (log pi sums over the m action dimensions). The sampled actions and their values Q(s_i, a_ij) are
    fixed numbers: the gradient reaches theta only through the log-probability's mean mu_theta(s_i).
    No gradient may be left in any parameter's ``.grad``, and nothing but ``generator`` is changed.

    Args:
        actor: (B, n) -> (B, m), the mean mu_theta.
        critic: (obs (B, n), action (B, m)) -> (B,), Q(s, a).
        obs: (B, n) states.
        sigma: the policy's standard deviation, > 0.
        n_actions: M, the actions sampled per state.
        generator: the torch.Generator to draw eps from.

    Returns:
        one tensor per parameter of ``actor``, in the order of ``actor.parameters()``, each of that
        parameter's shape and dtype, without gradient history.
    """
    params = list(actor.parameters())
    mean = actor(obs)  # (B, m), with gradient into theta
    B, m = mean.shape
    eps = torch.randn(B, n_actions, m, generator=generator, dtype=mean.dtype)  # (B, M, m)
    actions = (mean.detach()[:, None, :] + sigma * eps).reshape(B * n_actions, m)  # (B M, m), fixed samples
    with torch.no_grad():
        q = critic(obs.repeat_interleave(n_actions, dim=0), actions)  # (B M,) rows i*M .. i*M + M - 1: state i
    log_prob = torch.distributions.Normal(mean.repeat_interleave(n_actions, dim=0), sigma).log_prob(actions).sum(-1)
    grads = torch.autograd.grad((q * log_prob).mean(), params)  # mean over the B M samples
    return [g.detach() for g in grads]
