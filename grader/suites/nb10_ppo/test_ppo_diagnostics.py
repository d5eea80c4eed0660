"""Checks for ``ppo_diagnostics(new_log_probs, old_log_probs, clip_eps) -> (approx_kl, clip_fraction)``."""

import math

import torch

from grader.checks import Hint, check
from grader.suites.common import check_float32, check_no_graph
from grader.suites.nb10_ppo.cases import CARTPOLE, EPS, PENDULUM, as_diagnostics, policy_pair

HAND_RHO = [2.0, 1.0, 0.5, 1.1, 1.21]
HAND_KL = sum((r - 1) - math.log(r) for r in HAND_RHO) / len(HAND_RHO)  # 0.104814...


def _hand(fn, eps=EPS):
    new = torch.log(torch.tensor(HAND_RHO)) - 1.5  # log pi_theta; the old log-probabilities are all -1.5
    return as_diagnostics(fn(new, torch.full((len(HAND_RHO),), -1.5), eps))


@check(exercise="ppo_diagnostics", points=3, visibility="public",
       message="approx_kl = mean((rho - 1) - log rho) and clip_fraction = mean(|rho - 1| > eps). Here rho = "
               "(2, 1, 0.5, 1.1, 1.21) and eps = 0.2: the terms (rho - 1) - log rho are (0.3069, 0, 0.1931, "
               "0.0047, 0.0194), so approx_kl = 0.1048, and three ratios (2, 0.5 and 1.21) lie outside "
               "[0.8, 1.2], so clip_fraction = 0.6.")
def test_hand_computed(submission):
    kl, frac = _hand(submission.ppo_diagnostics)
    if kl < 0:
        raise Hint(f"approx_kl = {kl:.4g} < 0: a KL divergence is never negative, and every term "
                   "(rho - 1) - log rho is >= 0; mean(old - new) (the naive estimator) can be negative")
    assert abs(kl - HAND_KL) < 1e-5, f"approx_kl = {kl:.6g}, expected {HAND_KL:.6g}"
    if abs(frac - 0.4) < 1e-6:
        raise Hint("clip_fraction = 0.4: count the ratios with |rho - 1| > eps, on BOTH sides of 1 (rho = 0.5 "
                   "is outside as much as rho = 2), and compare rho itself, not log rho (1.21 is outside)")
    assert abs(frac - 0.6) < 1e-6, f"clip_fraction = {frac:.4g}, expected 0.6"


@check(exercise="ppo_diagnostics", points=1, visibility="public",
       message="Where the new policy equals the old one, approx_kl = 0 and clip_fraction = 0 (rho = 1 everywhere), "
               "and with eps = inf nothing is ever clipped, so clip_fraction = 0 whatever the ratios.")
def test_unchanged_policy_and_no_clip(submission):
    pair = policy_pair(CARTPOLE, seed=0)
    kl, frac = as_diagnostics(submission.ppo_diagnostics(pair.old_log_probs.clone(), pair.old_log_probs.clone(), EPS))
    assert abs(kl) < 1e-7 and frac == 0, f"unchanged policy: approx_kl = {kl:.3g}, clip_fraction = {frac:.3g}"
    kl, frac = as_diagnostics(submission.ppo_diagnostics(pair.new_log_probs.clone(), pair.old_log_probs.clone(),
                                                         math.inf))
    assert frac == 0, f"eps = inf: clip_fraction = {frac:.3g}, expected 0"


@check(exercise="ppo_diagnostics", points=2, visibility="hidden",
       message="On real CartPole and Pendulum rollouts (a moved policy against the one that collected the data, "
               "eps = 0.2 and 0.1), your approx_kl or clip_fraction differs from mean((rho - 1) - log rho) and "
               "mean(|rho - 1| > eps).")
def test_matches_reference_on_rollouts(submission, reference):
    for env_id in (CARTPOLE, PENDULUM):
        pair = policy_pair(env_id, seed=1)
        for eps in (0.2, 0.1):
            mine = as_diagnostics(submission.ppo_diagnostics(pair.new_log_probs.clone(), pair.old_log_probs.clone(), eps))
            ref = [float(x) for x in reference.ppo_diagnostics(pair.new_log_probs, pair.old_log_probs, eps)]
            assert abs(mine[0] - ref[0]) <= 1e-5 * max(1.0, abs(ref[0])), f"{env_id}: approx_kl {mine[0]:.6g}"
            assert abs(mine[1] - ref[1]) < 1e-6, f"{env_id}: clip_fraction {mine[1]:.6g}"


@check(exercise="ppo_diagnostics", points=1, visibility="hidden",
       message="approx_kl must be KL(pi_theta_old || pi_theta) estimated from the OLD policy's samples: swapping "
               "the two policies (new and old exchanged) changes the number; use rho = exp(new - old).")
def test_direction(submission, reference):
    pair = policy_pair(CARTPOLE, seed=2)
    kl, _ = as_diagnostics(submission.ppo_diagnostics(pair.new_log_probs.clone(), pair.old_log_probs.clone(), EPS))
    ref = float(reference.ppo_diagnostics(pair.new_log_probs, pair.old_log_probs, EPS)[0])
    swapped = float(reference.ppo_diagnostics(pair.old_log_probs, pair.new_log_probs, EPS)[0])
    assert abs(ref - swapped) > 1e-3, "the check's policies must tell the directions apart"
    assert abs(kl - ref) <= 1e-5 * max(1.0, abs(ref)), f"approx_kl {kl:.6g}"


@check(exercise="ppo_diagnostics", points=1, visibility="public", timeout=1,
       message="Diagnostics are numbers to watch, not losses: given new log-probabilities that require grad (as "
               "they do inside PPO's epoch), approx_kl and clip_fraction must carry no gradient history "
               "(compute them under torch.no_grad(), or from detached log-probabilities). A graph kept alive "
               "holds the policy's activations in memory until the numbers are dropped.")
def test_no_graph(submission):
    new = (torch.log(torch.tensor(HAND_RHO)) - 1.5).requires_grad_(True)  # as in _hand
    out = submission.ppo_diagnostics(new, torch.full((len(HAND_RHO),), -1.5), EPS)
    as_diagnostics(out)
    check_no_graph(tuple(out), "approx_kl or clip_fraction", "They are diagnostics: nothing may back-propagate "
                   "through them.")


@check(exercise="ppo_diagnostics", points=1, visibility="public", timeout=1,
       message="approx_kl and clip_fraction are two scalar float32 tensors, as the docstring says: not Python "
               "floats (.item() belongs where they are logged) and not float64 (a mean of booleans cast with "
               ".double(), or NumPy).")
def test_float32(submission):
    out = submission.ppo_diagnostics(torch.log(torch.tensor(HAND_RHO)) - 1.5, torch.full((len(HAND_RHO),), -1.5), EPS)
    as_diagnostics(out)
    for x, what in zip(out, ("approx_kl", "clip_fraction")):
        check_float32(x, what)
        if x.dim() != 0:
            raise Hint(f"{what}: shape {tuple(x.shape)}; expected a scalar tensor, shape ()")
