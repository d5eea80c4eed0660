"""Checks for ``squashed_gaussian_sample(mean, log_std, eps, action_low, action_high) -> (action, log_prob)``.

The public checks: a hand-computed case, the density integrating to one over the box (a missing tanh or
half-width correction shows), the sum over dimensions, and the gradient flags of the results (a sample
drawn without the reparameterisation, or detached, does not require grad). The hidden ones compare with
torch's ``TransformedDistribution`` on real Pendulum and HalfCheetah policy outputs and on an asymmetric
six-dimensional box, and at saturated pre-activations where a naive log(1 - tanh^2) breaks.
"""

import math

import torch

from grader.checks import Hint, check
from grader.suites.common import assert_close
from grader.suites.continuous import BOX, CHEETAH, PENDULUM, action_space, real_batch
from grader.suites.nb08_sac.cases import PolicyCase, as_sample, policy_case, squash_reference

HAND = PolicyCase(mean=torch.tensor([[0.0, 0.0], [1.0, -0.5]]),
                  log_std=torch.tensor([[0.0, 0.0], [math.log(0.5), 0.0]]),
                  eps=torch.tensor([[0.0, 0.0], [2.0, 0.5]]),
                  low=torch.tensor([-2.0, 0.0]), high=torch.tensor([2.0, 1.0]))


@check(exercise="squashed_gaussian_sample", points=2, visibility="public",
       message="u = mean + exp(log_std) * eps, a = center + half_width * tanh(u), log pi = sum_j [log N(u_j; "
               "mean_j, std_j) - log half_width_j - log(1 - tanh(u_j)^2)]. Box [-2, 2] x [0, 1] (center (0, 0.5), "
               "half-width (2, 0.5)). Row 1: mean = log_std = eps = (0, 0): a = (0, 0.5), log pi = 2 log N(0; 0, 1) "
               "- log 2 - log 0.5 = -1.8379. Row 2: mean = (1, -0.5), std = (0.5, 1), eps = (2, 0.5): u = (2, 0), "
               "a = (2 tanh 2, 0.5) = (1.9281, 0.5), log pi = [log N(2; 1, 0.5) - log 2 - log(1 - tanh(2)^2)] + "
               "[log N(0; -0.5, 1) - log 0.5] = (-2.226 + 1.956) + (-1.044 + 0.693) = -0.620.")
def test_hand_computed(submission):
    action, log_prob = as_sample(submission.squashed_gaussian_sample(*HAND.args()), HAND)
    assert_close(action, torch.tensor([[0.0, 0.5], [1.9281, 0.5]]), rtol=1e-4, atol=1e-4)
    assert_close(log_prob, torch.tensor([-1.8379, -0.6197]), rtol=1e-4, atol=1e-3)


def _grid_case(mean: float, log_std: float, low: float, high: float, n: int = 3001) -> PolicyCase:
    """One action dimension, many rows: eps on a fine grid, so that the actions sweep the box."""
    eps = torch.linspace(-4.5, 4.5, n)[:, None]  # beyond: mass < 1e-5; float32 tanh stays strictly monotone
    return PolicyCase(torch.full((n, 1), mean), torch.full((n, 1), log_std), eps, torch.tensor([low]),
                      torch.tensor([high]))


@check(exercise="squashed_gaussian_sample", points=3, visibility="public",
       message="log_prob must be the log-density of the action a itself, so that its density integrates to 1 "
               "over the box [low, high]. Sampling u from a Gaussian and squashing it changes the density: "
               "log pi(a) = log N(u) - log |da/du|, with da/du = half_width * (1 - tanh(u)^2) per dimension. "
               "Here one dimension, box [-2, 0.5], mean 0.3, std 0.8: the integral of exp(log_prob) over the "
               "actions you return is checked to be 1. Without the tanh term it comes out far from 1 (the "
               "Gaussian's density was never a density of a); without the half-width term it is off by the "
               "factor 1 / half_width.")
def test_density_integrates_to_one(submission):
    case = _grid_case(0.3, math.log(0.8), -2.0, 0.5)
    action, log_prob = as_sample(submission.squashed_gaussian_sample(*case.args()), case)
    a, p = action[:, 0].double(), log_prob.double().exp()
    if not (torch.diff(a) > 0).all():
        raise Hint("the actions should increase with eps (a = center + half_width * tanh(mean + std * eps))")
    assert float(a.min()) >= -2.0 - 1e-6 and float(a.max()) <= 0.5 + 1e-6, "actions leave the box [-2, 0.5]"
    mass = float(torch.trapezoid(p, a))
    assert abs(mass - 1.0) < 0.01, f"the density of your actions integrates to {mass:.3f} over the box, not 1"


@check(exercise="squashed_gaussian_sample", points=2, visibility="public",
       message="The action dimensions are independent, so log pi(a | s) is the SUM of the per-dimension "
               "log-densities: one number per row, (B,), never a mean over dimensions or a sum over the batch. "
               "Here a two-dimensional sample is checked against the two one-dimensional samples it is made of.")
def test_sum_over_dimensions(submission):
    both = PolicyCase(mean=torch.tensor([[0.2, -1.0], [0.5, 0.4], [-0.3, 1.5]]),
                      log_std=torch.tensor([[-0.5, 0.1], [0.0, -1.0], [0.3, -0.2]]),
                      eps=torch.tensor([[0.7, -1.2], [-0.4, 0.3], [1.1, 0.9]]),
                      low=torch.tensor([-1.0, -3.0]), high=torch.tensor([1.0, 2.0]))
    _, joint = as_sample(submission.squashed_gaussian_sample(*both.args()), both)
    parts = []
    for j in range(2):
        one = PolicyCase(both.mean[:, j:j + 1], both.log_std[:, j:j + 1], both.eps[:, j:j + 1], both.low[j:j + 1],
                         both.high[j:j + 1])
        parts.append(as_sample(submission.squashed_gaussian_sample(*one.args()), one)[1])
    assert_close(joint, parts[0] + parts[1], rtol=1e-5, atol=1e-4)


@check(exercise="squashed_gaussian_sample", points=2, visibility="public",
       message="The reparameterisation trick: the action must be computed FROM mean and log_std, a = center + "
               "half_width * tanh(mean + exp(log_std) * eps), so that the actor's loss can send its gradient "
               "through the sample into both. A sample drawn with dist.sample(), under torch.no_grad(), or "
               "detached carries no gradient: the actor could not learn from Q. Here mean and log_std require "
               "grad (each in turn), and both results must too.")
def test_reparameterised(submission):
    case = policy_case(real_batch(PENDULUM).obs, action_space(PENDULUM), seed=0)
    for which in ("mean", "log_std"):
        mean, log_std, eps, low, high = case.args()
        (mean if which == "mean" else log_std).requires_grad_(True)
        action, log_prob = as_sample(submission.squashed_gaussian_sample(mean, log_std, eps, low, high), case)
        if not action.requires_grad:
            raise Hint(f"the action carries no gradient from {which}: compute it from mean and exp(log_std) with eps, "
                       "outside torch.no_grad(), without detach()")
        if not log_prob.requires_grad:
            raise Hint(f"log_prob carries no gradient from {which}")


@check(exercise="squashed_gaussian_sample", points=2, visibility="hidden",
       message="Your (action, log_prob) differ from the squashed Gaussian's on real Pendulum observations (the "
               "course's SquashedGaussianActor; torque box [-2, 2]), compared with torch's TransformedDistribution "
               "(Normal, then TanhTransform, then the affine map onto the box).")
def test_matches_torch_on_pendulum(submission):
    case = policy_case(real_batch(PENDULUM).obs, action_space(PENDULUM), seed=1)
    action, log_prob = as_sample(submission.squashed_gaussian_sample(*case.args()), case)
    ref_action, ref_log_prob = squash_reference(case)
    assert_close(action, ref_action, rtol=1e-5, atol=1e-5)
    assert_close(log_prob, ref_log_prob, rtol=1e-4, atol=1e-4)


@check(exercise="squashed_gaussian_sample", points=2, visibility="hidden",
       message="Your (action, log_prob) differ from the squashed Gaussian's on real HalfCheetah observations "
               "(six action dimensions), compared with torch's TransformedDistribution. log_prob sums the six "
               "per-dimension terms.")
def test_matches_torch_on_halfcheetah(submission):
    case = policy_case(real_batch(CHEETAH).obs, action_space(CHEETAH), seed=2)
    action, log_prob = as_sample(submission.squashed_gaussian_sample(*case.args()), case)
    ref_action, ref_log_prob = squash_reference(case)
    assert_close(action, ref_action, rtol=1e-5, atol=1e-5)
    assert_close(log_prob, ref_log_prob, rtol=1e-4, atol=1e-4)


@check(exercise="squashed_gaussian_sample", points=2, visibility="hidden",
       message="Scale to the box per dimension: center = (high + low) / 2 and half_width = (high - low) / 2 are "
               "(act_dim,) tensors, a_j = center_j + half_width_j * tanh(u_j), and each dimension's log-density "
               "loses log half_width_j. Here six dimensions with different, asymmetric bounds (not [-1, 1], not "
               "[-high, high], not the first dimension's bounds).")
def test_asymmetric_box_per_dimension(submission):
    case = policy_case(real_batch(CHEETAH).obs, BOX, seed=3)
    action, log_prob = as_sample(submission.squashed_gaussian_sample(*case.args()), case)
    low, high = torch.as_tensor(BOX.low), torch.as_tensor(BOX.high)
    outside = ((action < low - 1e-5) | (action > high + 1e-5)).any(dim=0)
    if outside.any():
        raise Hint(f"actions leave the box in dimension {int(outside.nonzero()[0, 0])}")
    ref_action, ref_log_prob = squash_reference(case)
    assert_close(action, ref_action, rtol=1e-5, atol=1e-5)
    assert_close(log_prob, ref_log_prob, rtol=1e-4, atol=1e-4)


@check(exercise="squashed_gaussian_sample", points=2, visibility="hidden",
       message="Saturated actions: where |u| is large, tanh(u) rounds to +-1 in float32 and log(1 - tanh(u)^2) "
               "becomes log(0) = -inf (or, with a small constant added, a number far from the truth). Use the "
               "stable identity log(1 - tanh(u)^2) = 2 * (log 2 - u - softplus(-2 u)), which is exact for every u.")
def test_stable_when_saturated(submission):
    case = policy_case(real_batch(CHEETAH).obs, action_space(CHEETAH), seed=4, mean_scale=60.0)
    u = case.mean + case.log_std.exp() * case.eps
    assert (u.abs() > 9).float().mean() > 0.3, "the check's set-up: many saturated pre-activations"
    out = submission.squashed_gaussian_sample(*case.args())
    if isinstance(out, (tuple, list)) and len(out) == 2 and isinstance(out[1], torch.Tensor) and \
            not torch.isfinite(out[1]).all():
        raise Hint("log_prob is inf or nan where tanh saturates: log(1 - tanh(u)^2) underflows")
    _, log_prob = as_sample(out, case)
    # the exact value in float64: the reference identity, independent of float32 rounding of tanh
    u64, log_std = u.double(), case.log_std.double()
    hw = ((case.high - case.low) / 2).double()
    exact = (-0.5 * case.eps.double() ** 2 - log_std - 0.5 * math.log(2 * math.pi) - torch.log(hw)
             - 2 * (math.log(2) - u64 - torch.nn.functional.softplus(-2 * u64))).sum(-1)
    assert_close(log_prob.double(), exact, rtol=1e-4, atol=1e-2)
