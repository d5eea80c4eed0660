"""Realistic wrong answers, and correct ones written differently, for notebook 05 (the deterministic
policy gradient). Each bug names the checks that must catch it (see test_buggy_answers.py)."""

NOTEBOOK = "05_dpg"
PRELUDE = "import numpy as np\nimport torch\n\n"


def _dpg(slopes: str = "grad_a / obs.shape[0]", q: str = "critic(obs, a).sum()") -> str:
    """The reference DPG with one expression replaced."""
    return f"""
        def dpg_gradient(actor, critic, obs):
            params = list(actor.parameters())
            actions = actor(obs)
            a = actions.detach().requires_grad_(True)
            (grad_a,) = torch.autograd.grad({q}, a)
            grads = torch.autograd.grad(actions, params, grad_outputs={slopes})
            return [g.detach() for g in grads]
        """


def _gauss(log_prob: str = "torch.distributions.Normal(mean_r, sigma).log_prob(actions).sum(-1)",
           actions: str = "(mean.detach()[:, None, :] + sigma * eps).reshape(B * n_actions, m)",
           eps: str = "torch.randn(B, n_actions, m, generator=generator, dtype=mean.dtype)",
           total: str = "(q * log_prob).mean()") -> str:
    return f"""
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            params = list(actor.parameters())
            mean = actor(obs)
            B, m = mean.shape
            eps = {eps}
            actions = {actions}
            with torch.no_grad():
                q = critic(obs.repeat_interleave(n_actions, dim=0), actions)
            mean_r = mean.repeat_interleave(n_actions, dim=0)
            log_prob = {log_prob}
            grads = torch.autograd.grad({total}, params)
            return [g.detach() for g in grads]
        """


ALL = "ALL"  # in place of the checks that must fail: every check must, the exercise scores 0 (a non-answer)

# Wrong in a detail, right in the equation: caught by property checks only, so they may keep more than
# half of their exercise. Every other bug is a wrong equation and keeps at most half (test_buggy_answers.py).
DETAILS = {
    "draws from the global generator, not the one given",
}

BUGS = [
    # -------------------------------------------------- dpg_gradient
    ("dpg_gradient", "the gradient of the actor's loss -Q (descent direction), not of J",
     _dpg(slopes="-grad_a / obs.shape[0]"),
     {"test_hand_computed", "test_lqr_two_actions", "test_no_gradient_left_behind",
      "test_lqr_against_finite_differences_of_j", "test_networks_against_finite_differences"}),
    ("dpg_gradient", "a sum over the batch, not a mean", _dpg(slopes="grad_a"),
     {"test_hand_computed", "test_lqr_two_actions", "test_lqr_against_finite_differences_of_j"}),
    ("dpg_gradient", "the action slopes summed over action dimensions before the chain rule",
     _dpg(slopes="grad_a.sum(-1, keepdim=True).expand_as(grad_a) / obs.shape[0]"),
     {"test_lqr_two_actions", "test_lqr_against_finite_differences_of_j", "test_networks_against_finite_differences"}),
    ("dpg_gradient", "backward() on mean Q: right numbers, but the critic's .grad filled", """
        def dpg_gradient(actor, critic, obs):
            critic(obs, actor(obs)).mean().backward()
            return [p.grad.clone() for p in actor.parameters()]
        """, {"test_no_gradient_left_behind", "test_networks_untouched"}),
    ("dpg_gradient", "the critic evaluated at detached actions (no gradient reaches the actor)", """
        def dpg_gradient(actor, critic, obs):
            q = critic(obs, actor(obs).detach()).mean()
            return [torch.zeros_like(p) if g is None else g
                    for p, g in zip(actor.parameters(),
                                    torch.autograd.grad(q, list(actor.parameters()), allow_unused=True))]
        """, ALL),
    ("dpg_gradient", "dpg_gradient left empty (returns None)", """
        def dpg_gradient(actor, critic, obs):
            pass
        """, ALL),
    ("dpg_gradient", "dpg_gradient returns zeros", """
        def dpg_gradient(actor, critic, obs):
            return [torch.zeros_like(p) for p in actor.parameters()]
        """, ALL),
    # -------------------------------------------------- gaussian_pg_estimate
    ("gaussian_pg_estimate", "the score divided by sigma, not sigma^2",
     _gauss(log_prob="-((actions - mean_r) ** 2).sum(-1) / (2 * sigma)"),
     {"test_mean_matches_the_exact_gradient", "test_mean_on_hidden_lqrs"}),
    ("gaussian_pg_estimate", "log pi averaged over the action dimensions instead of summed",
     _gauss(log_prob="torch.distributions.Normal(mean_r, sigma).log_prob(actions).mean(-1)"),
     {"test_mean_matches_the_exact_gradient", "test_mean_on_hidden_lqrs", "test_networks_against_the_reference"}),
    ("gaussian_pg_estimate", "the sampled actions not detached (log pi then has no gradient)",
     _gauss(actions="(mean[:, None, :] + sigma * eps).reshape(B * n_actions, m)"),
     {"test_mean_matches_the_exact_gradient", "test_mean_on_hidden_lqrs"}),
    ("gaussian_pg_estimate", "the sign flipped (the surrogate loss's gradient)", _gauss(total="-(q * log_prob).mean()"),
     {"test_mean_matches_the_exact_gradient", "test_mean_on_hidden_lqrs", "test_networks_against_the_reference"}),
    ("gaussian_pg_estimate", "draws from the global generator, not the one given",
     _gauss(eps="torch.randn(B, n_actions, m, dtype=mean.dtype)"), {"test_uses_the_generator"}),
    ("gaussian_pg_estimate", "one action per state whatever n_actions says",
     _gauss(eps="torch.randn(B, 1, m, generator=generator, dtype=mean.dtype).expand(B, n_actions, m)"),
     {"test_uses_n_actions"}),
    ("gaussian_pg_estimate", "backward() on the surrogate: the critic's .grad filled", """
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            mean = actor(obs)
            B, m = mean.shape
            eps = torch.randn(B, n_actions, m, generator=generator, dtype=mean.dtype)
            actions = (mean.detach()[:, None, :] + sigma * eps).reshape(B * n_actions, m)
            q = critic(obs.repeat_interleave(n_actions, dim=0), actions)
            log_prob = torch.distributions.Normal(mean.repeat_interleave(n_actions, dim=0), sigma).log_prob(actions)
            (q * log_prob.sum(-1)).mean().backward()
            return [p.grad.clone() for p in actor.parameters()]
        """, {"test_no_gradient_left_behind"}),
    ("gaussian_pg_estimate", "the exact DPG instead of an estimate (no sampling)", """
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            params = list(actor.parameters())
            return [g.detach() for g in torch.autograd.grad(critic(obs, actor(obs)).mean(), params)]
        """, {"test_uses_the_generator", "test_no_gradient_left_behind", "test_uses_n_actions"}),
    ("gaussian_pg_estimate", "gaussian_pg_estimate left empty (returns None)", """
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            pass
        """, ALL),
    ("gaussian_pg_estimate", "gaussian_pg_estimate returns zeros", """
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            return [torch.zeros_like(p) for p in actor.parameters()]
        """, ALL),
]

CORRECT = [
    ("dpg_gradient", """
        def dpg_gradient(actor, critic, obs):
            # autograd applies the chain rule through mean_i Q(s_i, mu(s_i)); autograd.grad fills no .grad
            params = list(actor.parameters())
            return [g.detach() for g in torch.autograd.grad(critic(obs, actor(obs)).mean(), params)]
        """),
    ("dpg_gradient", """
        def dpg_gradient(actor, critic, obs):
            # backward, then leave every .grad as it was (None)
            critic(obs, actor(obs)).mean().backward()
            out = [p.grad.detach().clone() for p in actor.parameters()]
            for net in (actor, critic):
                for p in net.parameters():
                    p.grad = None
            return out
        """),
    ("gaussian_pg_estimate", """
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            # the score written out: grad log pi = ((a - mu) / sigma^2)^T grad mu, as weights on mu(s)
            mean = actor(obs)
            B, m = mean.shape
            total = None
            for j in range(n_actions):
                eps = torch.randn(B, m, generator=generator, dtype=mean.dtype)
                a = mean.detach() + sigma * eps
                with torch.no_grad():
                    weight = critic(obs, a)[:, None] * (a - mean) / sigma ** 2
                term = (weight * mean).sum()
                total = term if total is None else total + term
            grads = torch.autograd.grad(total / (B * n_actions), list(actor.parameters()))
            return [g.detach() for g in grads]
        """),
]

# -------------------------------------------------- the estimator asked for; gradients that keep a graph
BUGS += [
    ("gaussian_pg_estimate", "the pathwise (reparameterisation) gradient of Q(s, mu + sigma eps), not the score function", """
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            params = list(actor.parameters())
            mean = actor(obs)
            B, m = mean.shape
            eps = torch.randn(B, n_actions, m, generator=generator, dtype=mean.dtype)
            actions = (mean[:, None, :] + sigma * eps).reshape(B * n_actions, m)
            q = critic(obs.repeat_interleave(n_actions, dim=0), actions)
            return [g.detach() for g in torch.autograd.grad(q.mean(), params)]
        """, {"test_score_function_spread"}),
    ("dpg_gradient", "the gradient returned with its graph (create_graph=True, no detach)", """
        def dpg_gradient(actor, critic, obs):
            params = list(actor.parameters())
            return list(torch.autograd.grad(critic(obs, actor(obs)).mean(), params, create_graph=True))
        """, {"test_returns_no_graph"}),
    ("gaussian_pg_estimate", "the estimate returned with its graph (create_graph=True, no detach)",
     _gauss().replace("grads = torch.autograd.grad((q * log_prob).mean(), params)",
                      "grads = torch.autograd.grad((q * log_prob).mean(), params, create_graph=True)")
             .replace("return [g.detach() for g in grads]", "return list(grads)"),
     {"test_returns_no_graph"}),
]
CORRECT += [
    ("gaussian_pg_estimate", """
        def gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator):
            # the score's closed form, (a - mu) / sigma^2 = eps / sigma, as fixed weights on mu: states expanded
            # to match the action samples state by state
            mean = actor(obs)
            B, m = mean.shape
            eps = torch.randn(B, n_actions, m, generator=generator, dtype=mean.dtype)
            with torch.no_grad():
                a = mean[:, None, :] + sigma * eps
                s = obs[:, None, :].expand(B, n_actions, obs.shape[1]).reshape(B * n_actions, -1)
                q = critic(s, a.reshape(B * n_actions, m)).view(B, n_actions)
                w = (q[..., None] * eps / sigma).mean(1)
            return [g.detach() for g in torch.autograd.grad((w * mean).sum() / B, list(actor.parameters()))]
        """),
]
BUGS += [
    ("gaussian_pg_estimate", "the states tiled for the critic where the actions are interleaved state by state",
     _gauss().replace("q = critic(obs.repeat_interleave(n_actions, dim=0), actions)", "q = critic(obs.repeat(n_actions, 1), actions)"),
     {"test_mean_matches_the_exact_gradient", "test_mean_on_hidden_lqrs"}),
]
MUST_SAY = {"the states tiled for the critic where the actions are interleaved state by state": "states tiled"}
