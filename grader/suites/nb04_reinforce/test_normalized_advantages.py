"""Checks for ``normalized_advantages(returns, baseline, eps) -> weights``, every tensor (B,).

Either standard-deviation convention (dividing by B or by B - 1) is accepted: the checks compare with
both. The classic mistakes each have a public check: the baseline forgotten, the gradient left flowing
into the critic, and a division by a zero standard deviation.
"""

import torch

from grader.checks import Hint, check
from grader.suites.common import check_float32
from grader.suites.nb04_reinforce.cases import CARTPOLE, as_vector, real_batch

HAND_RETURNS, HAND_BASELINE = [3.0, 5.0, 10.0, 2.0], [1.0, 1.0, 4.0, 2.0]  # A = 2, 4, 6, 0: mean 3


def _standardised(a: torch.Tensor, unbiased: bool, eps: float = 1e-8) -> torch.Tensor:
    return (a - a.mean()) / (a.std(unbiased=unbiased) + eps)


def _matches(w: torch.Tensor, a: torch.Tensor) -> bool:
    """``w`` is ``a`` standardised, with either convention."""
    return any(torch.allclose(w, _standardised(a, u), rtol=1e-4, atol=1e-5) for u in (True, False))


def _run(fn, returns, baseline, eps=1e-8):
    return as_vector(fn(returns.clone(), baseline.clone(), eps), len(returns), "weights")


@check(exercise="normalized_advantages", points=3, visibility="public",
       message="A_i = G_i - b(s_i), then (A - mean(A)) / (std(A) + eps). Here G = (3, 5, 10, 2) and b = (1, 1, 4, 2): "
               "A = (2, 4, 6, 0), mean 3, so A - mean = (-1, 1, 3, -3); the standard deviation is sqrt(5) = 2.236 "
               "(dividing by B) or sqrt(20/3) = 2.582 (dividing by B - 1): the weights are (-0.447, 0.447, 1.342, "
               "-1.342) or (-0.387, 0.387, 1.162, -1.162). Either convention is accepted.")
def test_hand_computed(submission):
    G, b = torch.tensor(HAND_RETURNS), torch.tensor(HAND_BASELINE)
    w = _run(submission.normalized_advantages, G, b)
    assert _matches(w, G - b), f"your weights {[round(x, 4) for x in w.tolist()]}"


@check(exercise="normalized_advantages", points=2, visibility="public",
       message="The baseline is subtracted from each step's return BEFORE standardising: A_i = G_i - b(s_i). "
               "Standardising the returns alone subtracts only their batch mean, one number for every state, and "
               "loses what the critic knows about each state.")
def test_baseline_is_subtracted(submission):
    batch = real_batch(CARTPOLE, n_steps=64, seed=3)
    G = 20.0 * torch.rand(len(batch.rewards), generator=torch.Generator().manual_seed(3))
    b = G - torch.randn(len(G), generator=torch.Generator().manual_seed(4))  # a good critic: A is small noise
    w = _run(submission.normalized_advantages, G, b)
    if _matches(w, G):
        raise Hint("your weights are the standardised returns: the baseline was not subtracted")
    if _matches(w, b - G):
        raise Hint("your weights are standardised b - G: the advantage is G - b (the sign flips the gradient)")
    assert _matches(w, G - b), "the weights should be G - b, standardised"


@check(exercise="normalized_advantages", points=2, visibility="public",
       message="The baseline is a critic's output with a gradient; the weights must not carry it: detach the "
               "advantages (or compute them under torch.no_grad()). Otherwise the policy loss would pull on the "
               "critic through the weights. (This check counts once the weights are right.)")
def test_no_gradient_into_the_baseline(submission):
    G, b = torch.tensor(HAND_RETURNS), torch.tensor(HAND_BASELINE, requires_grad=True)
    w = submission.normalized_advantages(G.clone(), b, 1e-8)
    if isinstance(w, torch.Tensor) and w.requires_grad:
        raise Hint("your weights require grad: a gradient would flow from the policy loss into the critic")
    w = as_vector(w, 4, "weights")
    assert _matches(w, G - b.detach()), "your weights are not the standardised advantages (see the hand-computed check)"
    w = submission.normalized_advantages(G.clone().requires_grad_(True), b.detach().clone().requires_grad_(True), 1e-8)
    if isinstance(w, torch.Tensor) and w.requires_grad:
        raise Hint("with returns that require grad too (bootstrapped from a critic, as in notebook 09), your weights "
                   "require grad: detach the advantages themselves, not only the baseline")


@check(exercise="normalized_advantages", points=1, visibility="public",
       message="The weights are a float32 tensor, as the docstring says (the returns and the baseline are "
               "float32): a float64 result (NumPy, a float64 constant) is not.")
def test_float32(submission):
    G, b = torch.tensor(HAND_RETURNS), torch.tensor(HAND_BASELINE)
    w = submission.normalized_advantages(G.clone(), b.clone(), 1e-8)
    as_vector(w, 4, "weights")
    check_float32(w, "weights")


@check(exercise="normalized_advantages", points=1, visibility="public",
       message="When every advantage in the batch is the same (a critic that is exactly right, say), std(A) = 0: "
               "add eps to the denominator, so that the weights are 0, not nan. (A batch of one step is another "
               "case: torch's default std divides by B - 1 and gives nan there, eps or not. This check also asks "
               "for the right weights on an ordinary batch.)")
def test_equal_advantages_stay_finite(submission):
    G, b = torch.full((5,), 4.0), torch.full((5,), 1.0)
    w = submission.normalized_advantages(G, b, 1e-8)
    if isinstance(w, torch.Tensor) and not torch.isfinite(w).all():
        raise Hint("all advantages equal (3): your weights are nan or inf; divide by std + eps")
    w = as_vector(w, 5, "weights")
    assert torch.allclose(w, torch.zeros(5), atol=1e-5), f"weights {w.tolist()}, expected 0 each"
    G, b = torch.tensor(HAND_RETURNS), torch.tensor(HAND_BASELINE)
    assert _matches(_run(submission.normalized_advantages, G, b), G - b), "wrong weights on the hand-computed batch"


@check(exercise="normalized_advantages", points=2, visibility="hidden",
       message="On a real CartPole batch (returns-to-go and the course's critic as the baseline, 256 steps) your "
               "weights differ from the standardised advantages G - V(s), with either convention for the std.")
def test_matches_on_cartpole(submission, reference):
    batch = real_batch(CARTPOLE, n_steps=64, seed=5)
    G = reference.reward_to_go(batch.rewards, batch.terminated, batch.truncated, batch.next_values, 0.99)
    V = batch.next_values.roll(1)  # a state-dependent baseline of the right scale
    assert _matches(_run(submission.normalized_advantages, G, V), G - V)


@check(exercise="normalized_advantages", points=1, visibility="hidden",
       message="Use the eps you are given: with eps = 1 on a batch of advantages (2, 4, 6, 0) the weights are "
               "(A - mean) / (std + 1).")
def test_uses_eps(submission):
    G, b = torch.tensor(HAND_RETURNS), torch.tensor(HAND_BASELINE)
    w = _run(submission.normalized_advantages, G, b, eps=1.0)
    assert any(torch.allclose(w, _standardised(G - b, u, eps=1.0), atol=1e-5) for u in (True, False))
