"""Checks for ``probability_ratio(new_log_probs, old_log_probs) -> rho``, every tensor (B,).

The ratio comes back across the trust boundary as values and a requires_grad flag (a vector carries no
gradient there), so these checks test its values, and whether it carries a gradient from the new
log-probabilities and none from the old ones; the gradient itself is tested through the surrogate's checks.
"""

import math

import torch

from grader.checks import Hint, check
from grader.suites.common import check_float32
from grader.suites.nb10_ppo.cases import CARTPOLE, HALFCHEETAH, PENDULUM, as_vector, policy_pair

HAND_NEW = [math.log(0.5), math.log(0.1), math.log(0.9)]
HAND_OLD = [math.log(0.25), math.log(0.2), math.log(0.9)]


@check(exercise="probability_ratio", points=3, visibility="public", timeout=4,  # 4 + 1 below: the suite's minute
       message="rho = pi_theta(a|s) / pi_theta_old(a|s) = exp(new_log_probs - old_log_probs): the NEW policy on "
               "top. Here the new policy gives the three actions probabilities (0.5, 0.1, 0.9), the old one "
               "gave (0.25, 0.2, 0.9), so rho = (2, 0.5, 1). Getting (0.5, 2, 1) means the ratio is upside "
               "down (old over new); rho = 1 where the policy has not changed.")
def test_hand_computed(submission):
    new, old = torch.tensor(HAND_NEW), torch.tensor(HAND_OLD)
    rho = as_vector(submission.probability_ratio(new.clone(), old.clone()), new, "rho")
    if torch.allclose(rho, torch.tensor([0.5, 2.0, 1.0]), atol=1e-5):
        raise Hint("your rho is (0.5, 2, 1): old over new, the ratio upside down")
    if torch.allclose(rho, new - old, atol=1e-5):
        raise Hint("your rho is new_log_probs - old_log_probs: that is log rho; take its exp")
    assert torch.allclose(rho, torch.tensor([2.0, 0.5, 1.0]), atol=1e-5), f"rho = {rho.tolist()}, expected (2, 0.5, 1)"


@check(exercise="probability_ratio", points=1, visibility="public", timeout=1,
       message="The gradient flows into the new log-probabilities and nowhere else: rho must require grad when "
               "new_log_probs does (PPO's loss reaches the policy through rho: no torch.no_grad(), no detach() "
               "of the new ones), and must not when only old_log_probs does (they are fixed numbers, stored "
               "with the rollout: detach them).")
def test_gradient_from_the_new_log_probs_only(submission):
    new, old = torch.tensor(HAND_NEW), torch.tensor(HAND_OLD)
    rho = submission.probability_ratio(new.clone().requires_grad_(True), old.clone())
    if not (isinstance(rho, torch.Tensor) and rho.requires_grad):
        raise Hint("rho carries no gradient from new_log_probs: the policy could not learn from PPO's loss")
    rho = submission.probability_ratio(new.clone(), old.clone().requires_grad_(True))
    if isinstance(rho, torch.Tensor) and rho.requires_grad:
        raise Hint("rho carries a gradient into old_log_probs: detach them, they are fixed numbers")
    as_vector(rho, new, "rho")
    rho = submission.probability_ratio(new.clone().requires_grad_(True), old.clone().requires_grad_(True))
    if not (isinstance(rho, torch.Tensor) and rho.requires_grad):
        raise Hint("with both inputs requiring grad, rho carries no gradient: detach only old_log_probs, never "
                   "the new ones (the policy learns through them)")


@check(exercise="probability_ratio", points=1, visibility="public", timeout=1,
       message="rho is a float32 tensor, as the docstring says (the log-probabilities are float32): a float64 "
               "result (from NumPy, math or a float64 constant) doubles the memory of every minibatch and meets "
               "the float32 networks in the loss.")
def test_float32(submission):
    new, old = torch.tensor(HAND_NEW), torch.tensor(HAND_OLD)
    rho = submission.probability_ratio(new, old)
    as_vector(rho, new, "rho")
    check_float32(rho, "rho")


@check(exercise="probability_ratio", points=2, visibility="public", timeout=2,
       message="Compute the ratio in log space, exp(new_log_probs - old_log_probs), not as exp(new) / exp(old): "
               "an action the policy finds unlikely has a log-probability such as -120, whose exp is 0 in "
               "float32, and 0 / 0 is nan. Here log pi_theta = -120 and log pi_theta_old = -120.5: rho = "
               "exp(0.5) = 1.6487.")
def test_unlikely_actions(submission):
    new, old = torch.tensor([-120.0, -3.0]), torch.tensor([-120.5, -3.0])
    out = submission.probability_ratio(new.clone(), old.clone())
    if isinstance(out, torch.Tensor) and out.shape == new.shape and not torch.isfinite(out[0]):
        raise Hint("rho is nan or inf for an action with log-probability -120: the probabilities underflowed to 0 "
                   "before you divided them")
    rho = as_vector(out, new, "rho")
    assert torch.allclose(rho, torch.tensor([math.exp(0.5), 1.0]), atol=1e-4), f"rho = {rho.tolist()}"


@check(exercise="probability_ratio", points=1, visibility="public",
       message="Where the new policy is the old one (same log-probabilities), every ratio is exactly 1, and the "
               "result has one entry per sample, shape (B,), as the inputs.")
def test_unchanged_policy_gives_one(submission):
    lp = policy_pair(CARTPOLE, seed=0).old_log_probs
    rho = as_vector(submission.probability_ratio(lp.clone(), lp.clone()), lp, "rho")
    assert torch.allclose(rho, torch.ones_like(rho)), f"max |rho - 1| = {(rho - 1).abs().max().item():.3g}"


@check(exercise="probability_ratio", points=2, visibility="hidden",
       message="On a real CartPole rollout (the course's categorical policy, 128 recorded actions, a moved "
               "policy), your ratios differ from exp(new - old).")
def test_cartpole_rollout(submission, reference):
    _compare(submission, reference, CARTPOLE)


@check(exercise="probability_ratio", points=1, visibility="hidden",
       message="On a real Pendulum rollout (the course's Gaussian policy: log-probabilities of densities, summed "
               "over the action's dimensions), your ratios differ from exp(new - old).")
def test_pendulum_rollout(submission, reference):
    _compare(submission, reference, PENDULUM)


@check(exercise="probability_ratio", points=1, visibility="hidden", timeout=20,
       message="On a real HalfCheetah-v5 rollout (a 6-dimensional Gaussian policy: densities far above 1, so "
               "log-probabilities can be positive), your ratios differ from exp(new - old).")
def test_halfcheetah_rollout(submission, reference):
    _compare(submission, reference, HALFCHEETAH)


def _compare(submission, reference, env_id):
    pair = policy_pair(env_id, seed=1)
    rho = as_vector(submission.probability_ratio(pair.new_log_probs.clone(), pair.old_log_probs.clone()),
                    pair.old_log_probs, "rho")
    expected = reference.probability_ratio(pair.new_log_probs, pair.old_log_probs)
    if torch.allclose(rho, 1 / expected, rtol=1e-4):
        raise Hint("your ratios are the inverse of the right ones: new over old")
    assert torch.allclose(rho, expected, rtol=1e-4, atol=1e-6), f"max abs difference {(rho - expected).abs().max():.3g}"
