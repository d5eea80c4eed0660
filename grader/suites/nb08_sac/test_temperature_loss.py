"""Checks for ``temperature_loss(log_alpha, log_prob, target_entropy) -> loss``.

Two forms are correct and score alike: Stable-Baselines3's -mean(log_alpha * (log pi + target)) and
CleanRL's -mean(exp(log_alpha) * (log pi + target)); their gradients on log alpha differ by the factor
alpha > 0, never in sign. The checks read the gradient the loss sends into log_alpha and log_prob.
"""

import math

import torch

from grader.checks import Hint, check
from grader.suites.continuous import CHEETAH, action_space, real_batch
from grader.suites.nb08_sac.cases import grad_of, policy_case, scalar, squash_reference


def _grads(fn, log_prob, target_entropy: float, alpha: float = 2.0):
    """(loss, dL/dlog_alpha, dL/dlog_prob) with log_alpha = log(alpha) and log_prob as leaves that require grad."""
    log_alpha = torch.tensor(math.log(alpha), requires_grad=True)
    lp = torch.as_tensor(log_prob, dtype=torch.float32).clone().requires_grad_(True)
    loss = scalar(fn(log_alpha, lp, target_entropy))
    loss.backward()
    return loss.detach(), float(grad_of(log_alpha)), grad_of(lp)


def _accepted(g: float, mean_log_prob: float, target_entropy: float, alpha: float) -> bool:
    """The gradient of either correct form: -(mean log pi + target), or alpha times that."""
    base = -(mean_log_prob + target_entropy)
    return any(abs(g - c) <= 1e-4 * (1 + abs(c)) for c in (base, alpha * base))


@check(exercise="temperature_loss", points=3, visibility="public",
       message="The temperature is the dual variable of the constraint H[pi] >= target_entropy, with H estimated "
               "by -mean(log pi). Gradient DESCENT on the loss must RAISE alpha when the entropy is below the "
               "target and LOWER it when above: L = -mean(log_alpha * (log pi + target_entropy)) has dL/dlog_alpha "
               "= H - target_entropy (a mean over the batch). Here target_entropy = -1 and alpha = 0.5. log pi = (1, "
               "-0.2): H = -0.4, above the target, so dL/dlog_alpha must be > 0 (0.6, or 0.3 if you write the loss "
               "with alpha = exp(log_alpha)). log pi = (2, 1): H = -1.5, below the target, so it must be < 0 (-0.5, "
               "or -0.25). A "
               "sign slip here is the slide's own (see the notebook's box).")
def test_gradient_sign(submission):
    for log_prob, sign, words in (([1.0, -0.2], 1, "above"), ([2.0, 1.0], -1, "below")):
        _, g, _ = _grads(submission.temperature_loss, log_prob, -1.0, alpha=0.5)
        mean = sum(log_prob) / 2
        if g * sign <= 0:
            raise Hint(f"with log pi = {log_prob} the entropy {-mean:.2f} is {words} the target -1, but "
                       f"dL/dlog_alpha = {g:.3f} would make gradient descent move alpha the wrong way")
        assert _accepted(g, mean, -1.0, 0.5), (
            f"dL/dlog_alpha = {g:.4f}; expected {-(mean - 1):.4f} (or alpha times it, {0.5 * -(mean - 1):.4f})")


@check(exercise="temperature_loss", points=2, visibility="public",
       message="The temperature's loss must not move the policy: treat log pi as a constant (log_prob.detach()), "
               "so that no gradient reaches log_prob (in SAC it carries a gradient into the actor). Here log_prob "
               "requires grad and must receive none. (This check counts once the loss moves log_alpha.)")
def test_does_not_move_the_policy(submission):
    _, g_alpha, g_lp = _grads(submission.temperature_loss, [0.5, -1.5, 0.25], -1.0)
    if g_lp.abs().sum() > 0:
        raise Hint(f"log_prob received the gradient {g_lp.tolist()}: detach it")
    assert abs(g_alpha) > 1e-6, "the loss sends no gradient into log_alpha"


@check(exercise="temperature_loss", points=2, visibility="hidden",
       message="On samples of a course SquashedGaussianActor on HalfCheetah (six dimensions, target entropy -6), "
               "dL/dlog_alpha must be H - target_entropy = -(mean(log pi) + target_entropy) (or alpha times it): "
               "a mean over the batch, not a sum, with the target_entropy you are given.")
def test_gradient_on_real_samples(submission):
    batch = real_batch(CHEETAH)
    _, log_prob = squash_reference(policy_case(batch.obs, action_space(CHEETAH), seed=7))
    for target, alpha in ((-6.0, 0.05), (-2.0, 1.5)):
        _, g, _ = _grads(submission.temperature_loss, log_prob, target, alpha)
        assert _accepted(g, float(log_prob.mean()), target, alpha), (
            f"dL/dlog_alpha = {g:.4f} with target {target}")


@check(exercise="temperature_loss", points=1, visibility="hidden",
       message="At the target (mean entropy exactly equal to target_entropy) the temperature has no reason to "
               "move: dL/dlog_alpha must be 0. Use the target_entropy argument as given (a negative number, "
               "-dim(A) by default), not its absolute value nor a fixed -1. (Off the target, it must move.)")
def test_zero_gradient_at_the_target(submission):
    _, g, _ = _grads(submission.temperature_loss, [2.5, 3.5], -3.0, alpha=0.7)
    assert abs(g) < 1e-5, f"dL/dlog_alpha = {g:.4f} at the target"
    _, g6, _ = _grads(submission.temperature_loss, [5.0, 7.0], -6.0, alpha=0.7)
    assert abs(g6) < 1e-5, f"dL/dlog_alpha = {g6:.4f} at the target -6"
    # a zero gradient counts only from a loss that moves alpha off the target (here: entropy -4 < -3)
    _, g_off, _ = _grads(submission.temperature_loss, [3.5, 4.5], -3.0, alpha=0.7)
    assert g_off < -1e-3, f"dL/dlog_alpha = {g_off:.4f} with the entropy 1 below the target: alpha should rise"
