"""Checks for ``gaussian_pg_estimate(actor, critic, obs, sigma, n_actions, generator) -> [gradient per actor
parameter]``.

The estimate is random; its mean is checked against the exact gradient within 5 standard errors, measured
over estimates drawn with fixed seeds (seeds 0..R-1, so a check's verdict is the same on every run). On the
linear-quadratic problem with a quadratic critic, E_a[Q(s, a) grad log pi(a | s)] is exactly the DPG on
the same states (Stein's lemma: for a quadratic Q, E[eps Q(mu + sigma eps)] = sigma grad_a Q(mu)), so the
expected value is known for every sigma.
"""

import torch

from grader.checks import Hint, calls, check
from grader.suites.common import check_no_graph
from grader.suites.nb05_dpg.cases import (as_gradient, flat, fresh, lqr_case, network_case, no_gradient_left,
                                             repeated_estimates, within_five_sigma)
from grader.suites.continuous import CHEETAH, PENDULUM


def _exact(case, sigma: float = 0.0) -> torch.Tensor:
    return flat([torch.as_tensor(case.lqr.gradient(case.theta, sigma))])


@check(exercise="gaussian_pg_estimate", points=2, visibility="public",
       message="Draw the noise eps with the generator you are given (torch.randn(..., generator=generator)): "
               "two calls with generators seeded alike must return the same estimate, and generators seeded "
               "differently different ones. (torch.randn without generator= draws from the global generator, "
               "so the grader's fixed seeds would not fix your samples.)")
def test_uses_the_generator(submission):
    case = lqr_case(2, 1, seed=1)
    args = [(case.actor, case.critic, case.obs, 0.5, 8, torch.Generator().manual_seed(s)) for s in (3, 3, 4)]
    a, b, c = (flat(as_gradient(o, case.actor)) for o in calls(submission.gaussian_pg_estimate, args))
    assert torch.equal(a, b), "two generators with seed 3 gave different estimates"
    assert not torch.equal(a, c), ("generators with seeds 3 and 4 gave the same estimate: is the estimate random? "
                                   "(it samples n_actions actions per state)")


@check(exercise="gaussian_pg_estimate", points=4, visibility="public", timeout=15,
       message="On a linear-quadratic problem (3 states, 2 actions, the exact quadratic critic), the mean of 20 "
               "of your estimates (sigma = 0.5, 2000 actions per state) must lie within 5 standard errors of "
               "the exact gradient. grad_theta log pi(a | s) = ((a - mu(s)) / sigma^2)^T grad_theta mu(s): "
               "sigma squared (with sigma = 0.5, dividing by sigma once halves the estimate); log pi sums over "
               "the action dimensions (a mean over them divides by m); the samples a and Q(s, a) are fixed "
               "numbers (detach them: differentiated through a = mu + sigma eps, log pi(a | s) no longer "
               "depends on theta at all); and the sign is that of ascent on J.")
def test_mean_matches_the_exact_gradient(submission):
    case = lqr_case(3, 2, seed=0)
    estimates = repeated_estimates(submission.gaussian_pg_estimate, case, 0.5, 2000, range(20))
    verdict = within_five_sigma(estimates, _exact(case))
    assert not verdict, verdict


@check(exercise="gaussian_pg_estimate", points=2, visibility="public",
       message="The function returns the estimate and changes nothing but the generator: no parameter's .grad "
               "may be filled (loss.backward() fills the critic's too; use torch.autograd.grad). (This check "
               "counts once the estimate is random and of the right shape.)")
def test_no_gradient_left_behind(submission):
    case = lqr_case(2, 1, seed=2)
    out = submission.gaussian_pg_estimate(case.actor, case.critic, case.obs, 0.5, 8, torch.Generator().manual_seed(0))
    no_gradient_left(case)
    as_gradient(out, case.actor)
    again = submission.gaussian_pg_estimate(case.actor, case.critic, case.obs, 0.5, 8, torch.Generator().manual_seed(1))
    if torch.equal(flat(as_gradient(out, case.actor)), flat(as_gradient(again, case.actor))):
        raise Hint("two seeds gave the same estimate: this check counts only once the estimate samples actions")


@check(exercise="gaussian_pg_estimate", points=1, visibility="public",
       message="The returned estimate is a number for an optimiser to step with: it must carry no gradient "
               "history (torch.autograd.grad without create_graph=True, or .detach()).")
def test_returns_no_graph(submission):
    case = lqr_case(2, 1, seed=2)
    out = submission.gaussian_pg_estimate(case.actor, case.critic, case.obs, 0.5, 8, torch.Generator().manual_seed(0))
    as_gradient(out, case.actor)
    if not any(torch.as_tensor(g).detach().abs().sum() > 0 for g in (out if isinstance(out, (list, tuple)) else [out])):
        raise Hint("every entry of your result is 0 here, where the gradient is not: no graph is not yet an answer")
    check_no_graph(list(out) if isinstance(out, (list, tuple)) else out, "the returned estimate",
                   "It is the gradient's value, which an optimiser applies; nothing back-propagates through it.")


@check(exercise="gaussian_pg_estimate", points=3, visibility="hidden", timeout=15,
       message="On linear-quadratic problems you have not seen (1 to 3 action dimensions, sigma from 0.2 to 2, "
               "the critic of the Gaussian policy itself, with its constant), the mean of your estimates is more "
               "than 5 standard errors from the exact policy gradient. Check sigma^2, the sum of log pi over "
               "action dimensions, the mean over all B x M samples, and that a and Q(s, a) are detached.")
def test_mean_on_hidden_lqrs(submission):
    def _name_the_pairing(estimates, case, sigma):
        """A Hint if the estimates are those of a classic pairing mistake, drawn with the same noise: the states
        tiled (obs.repeat(M, 1): s_0, s_1, ..., s_0, s_1, ...) where the actions are interleaved state by state
        (rows i M .. i M + M - 1 belong to state i), for the critic or for the log-probability's mean."""
        def variant(tile_q: bool, tile_mean: bool):
            def fn(actor, critic, obs, sigma, n_actions, generator):
                mean = actor(obs)
                B, k = mean.shape
                eps = torch.randn(B, n_actions, k, generator=generator, dtype=mean.dtype)
                actions = (mean.detach()[:, None, :] + sigma * eps).reshape(B * n_actions, k)
                with torch.no_grad():
                    q = critic(obs.repeat(n_actions, 1) if tile_q else obs.repeat_interleave(n_actions, dim=0), actions)
                mu = mean.repeat(n_actions, 1) if tile_mean else mean.repeat_interleave(n_actions, dim=0)
                log_prob = torch.distributions.Normal(mu, sigma).log_prob(actions).sum(-1)
                return [g.detach() for g in torch.autograd.grad((q * log_prob).mean(), list(actor.parameters()))]
            return fn

        for tile_q, tile_mean, where in ((True, False, "the critic's"), (False, True, "the log-probability's mean's"),
                                         (True, True, "the critic's and the mean's")):
            theirs = torch.stack([flat(variant(tile_q, tile_mean)(case.actor, case.critic, case.obs, sigma, 500,
                                                                  torch.Generator().manual_seed(s))) for s in range(20)])
            if torch.allclose(estimates, theirs, rtol=1e-4, atol=1e-8):
                raise Hint(f"your estimates are those of {where} states tiled (obs.repeat(M, 1): s_0, s_1, ..., s_0, "
                           "s_1, ...) while the actions are interleaved state by state (rows i M .. i M + M - 1 belong "
                           "to state i): each action is scored at another state's value. Repeat the states the way the "
                           "actions are laid out: obs.repeat_interleave(M, dim=0)")

    for n, m, seed, sigma in ((2, 1, 11, 1.0), (4, 3, 12, 0.2), (5, 2, 13, 2.0)):
        case = lqr_case(n, m, seed, sigma=sigma)
        estimates = repeated_estimates(submission.gaussian_pg_estimate, case, sigma, 500, range(20))
        verdict = within_five_sigma(estimates, _exact(case, sigma))
        if verdict:
            _name_the_pairing(estimates, case, sigma)
        assert not verdict, f"n = {n}, m = {m}, sigma = {sigma}: {verdict}"


@check(exercise="gaussian_pg_estimate", points=2, visibility="hidden", timeout=10,
       message="On real Pendulum and HalfCheetah states with the course's Actor and Critic, the mean of your "
               "estimates differs from the reference estimator's by more than 5 standard errors (sigma = 0.3).")
def test_networks_against_the_reference(submission, reference):
    for env_id, seed in ((PENDULUM, 0), (CHEETAH, 1)):
        case = network_case(env_id, seed, n_states=16)
        mine = repeated_estimates(submission.gaussian_pg_estimate, case, 0.3, 64, range(20))
        ref = repeated_estimates(reference.gaussian_pg_estimate, fresh(case), 0.3, 64, range(100, 140))
        verdict = within_five_sigma(mine, ref.mean(0), extra_var=ref.var(0) / ref.shape[0])
        assert not verdict, f"{env_id}: {verdict}"


@check(exercise="gaussian_pg_estimate", points=1, visibility="hidden", timeout=10,
       message="The estimate should average over n_actions sampled actions per state: its spread should fall like "
               "1 / sqrt(n_actions) (with 16 actions per state about 4 times narrower than with 1).")
def test_uses_n_actions(submission):
    case = lqr_case(2, 1, seed=3)
    spread = {}
    for M in (1, 16):
        estimates = repeated_estimates(submission.gaussian_pg_estimate, case, 0.5, M, range(60))
        spread[M] = estimates.var(0).sum().sqrt().item()
    ratio = spread[1] / max(spread[16], 1e-30)
    assert 2.5 < ratio < 6.5, f"spread with 1 action / with 16 actions = {ratio:.2f}, expected about 4"


# Measured with the reference estimator on this case (2 states, 1 action, 16 actions per state, 30 estimates
# per sigma): spread(sigma = 0.1) / spread(sigma = 1) was 7.6 to 9.6 over 200 sets of seeds (seeds k * 1000 ..
# k * 1000 + 29: a correct answer that draws its noise in another order sees other samples); with a per-state
# mean baseline subtracted from Q (still a score-function estimator) 0.52 to 0.91 over 20 sets; the pathwise
# gradient grad_theta Q(s, mu + sigma eps) gives 0.100 (its random part is sigma H eps: exactly proportional
# to sigma). The threshold 0.3 rejects the pathwise estimate and no score-function one measured
# (false rejects: 0 of 220).
SPREAD_RATIO_MIN = 0.3


@check(exercise="gaussian_pg_estimate", points=2, visibility="public", timeout=15,
       message="The exercise asks for the score-function estimator, Q(s, a) grad_theta log pi(a | s) with a and "
               "Q(s, a) fixed numbers: its spread GROWS as sigma shrinks (the 1 / sigma^2 in grad log pi), which "
               "is the point of the exercise. Here the spread of 30 estimates at sigma = 0.1 and at sigma = 1 "
               "(2 states, 1 action, 16 actions per state) is compared. The pathwise (reparameterisation) "
               "gradient grad_theta Q(s, mu_theta(s) + sigma eps) has the same mean but a spread proportional "
               "to sigma: it is another estimator, the DPG's noisy cousin.")
def test_score_function_spread(submission):
    case = lqr_case(2, 1, seed=3)
    spread = {}
    for sigma in (0.1, 1.0):
        estimates = repeated_estimates(submission.gaussian_pg_estimate, case, sigma, 16, range(30))
        spread[sigma] = estimates.var(0).sum().sqrt().item()
    ratio = spread[0.1] / max(spread[1.0], 1e-30)
    if ratio < SPREAD_RATIO_MIN:
        raise Hint(f"the spread of your estimates at sigma = 0.1 is {ratio:.3g} x that at sigma = 1: it shrinks with "
                   "sigma, as the pathwise (reparameterisation) gradient's does (differentiating Q(s, mu + sigma "
                   "eps) through the action). The score-function estimate keeps a and Q(s, a) fixed and "
                   "differentiates log pi(a | s) only; its spread grows as sigma shrinks")
