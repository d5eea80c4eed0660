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
               "may be filled (loss.backward() fills the critic's too; use torch.autograd.grad), and the "
               "returned tensors carry no gradient history. (This check counts once the estimate is random "
               "and of the right shape.)")
def test_no_gradient_left_behind(submission):
    case = lqr_case(2, 1, seed=2)
    out = submission.gaussian_pg_estimate(case.actor, case.critic, case.obs, 0.5, 8, torch.Generator().manual_seed(0))
    no_gradient_left(case)
    as_gradient(out, case.actor)
    if any(isinstance(x, torch.Tensor) and x.requires_grad for x in (out if isinstance(out, (list, tuple)) else [out])):
        raise Hint("the returned estimate requires grad: return g.detach()")
    again = submission.gaussian_pg_estimate(case.actor, case.critic, case.obs, 0.5, 8, torch.Generator().manual_seed(1))
    if torch.equal(flat(as_gradient(out, case.actor)), flat(as_gradient(again, case.actor))):
        raise Hint("two seeds gave the same estimate: this check counts only once the estimate samples actions")


@check(exercise="gaussian_pg_estimate", points=3, visibility="hidden", timeout=15,
       message="On linear-quadratic problems you have not seen (1 to 3 action dimensions, sigma from 0.2 to 2, "
               "the critic of the Gaussian policy itself, with its constant), the mean of your estimates is more "
               "than 5 standard errors from the exact policy gradient. Check sigma^2, the sum of log pi over "
               "action dimensions, the mean over all B x M samples, and that a and Q(s, a) are detached.")
def test_mean_on_hidden_lqrs(submission):
    for n, m, seed, sigma in ((2, 1, 11, 1.0), (4, 3, 12, 0.2), (5, 2, 13, 2.0)):
        case = lqr_case(n, m, seed, sigma=sigma)
        estimates = repeated_estimates(submission.gaussian_pg_estimate, case, sigma, 500, range(20))
        verdict = within_five_sigma(estimates, _exact(case, sigma))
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
