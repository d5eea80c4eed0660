"""Checks for ``reinforce_loss(log_probs, weights) -> loss``.

Hand-made numbers for the sign, the mean and the detached weights; then real batches through the course's
policies, a softmax on CartPole and a Gaussian on Pendulum (log-probabilities summed over the action's
dimensions, a learned state-independent log-std), where the gradient the loss sends into the policy is
compared with the REINFORCE estimator computed by hand, one sample at a time (cases.estimator_by_hand).
"""

import torch

from grader.checks import Hint, check
from grader.suites.nb04_reinforce.cases import (CARTPOLE, PENDULUM, as_loss, estimator_by_hand, loss_case,
                                                  require_cartpole_learning)

HAND = dict(log_probs=[-1.0, -2.0, -0.5], weights=[2.0, -1.0, 4.0])
HAND_LOSS = 2.0 / 3.0  # -((2 * -1) + (-1 * -2) + (4 * -0.5)) / 3
HAND_GRAD = [-2.0 / 3.0, 1.0 / 3.0, -4.0 / 3.0]  # dL/dlog pi_i = -w_i / B


def _hand(submission, weights_grad=False, log_probs=None, weights=None):
    lp = torch.tensor(HAND["log_probs"] if log_probs is None else log_probs, requires_grad=True)
    w = torch.tensor(HAND["weights"] if weights is None else weights, requires_grad=weights_grad)
    loss = as_loss(submission.reinforce_loss(lp, w))
    loss.backward()
    return loss.detach(), lp, w


def _grad(t: torch.Tensor) -> torch.Tensor:
    return torch.zeros_like(t) if t.grad is None else t.grad


@check(exercise="reinforce_loss", points=3, visibility="public",
       message="L = -mean_i(w_i log pi(a_i | s_i)). Here log pi = (-1, -2, -0.5) and w = (2, -1, 4): "
               "L = -(2 * -1 + -1 * -2 + 4 * -0.5) / 3 = 2/3, and dL/dlog pi_i = -w_i / 3 = (-2/3, 1/3, -4/3).")
def test_hand_computed(submission):
    loss, lp, _ = _hand(submission)
    assert torch.isclose(loss, torch.tensor(HAND_LOSS), atol=1e-6), f"L = {loss.item():.6g}, expected 2/3"
    assert torch.allclose(_grad(lp), torch.tensor(HAND_GRAD), atol=1e-6), (
        f"dL/dlog pi = {_grad(lp).tolist()}, expected {[round(g, 4) for g in HAND_GRAD]}")


@check(exercise="reinforce_loss", points=2, visibility="public",
       message="The loss is MINIMISED, so it carries a minus: L = -mean(w log pi). A gradient-descent step then "
               "raises log pi(a | s) of the actions with positive weight (dL/dlog pi_i = -w_i / B < 0). Without "
               "the minus, descent makes the good actions less likely and the policy unlearns.")
def test_sign(submission):
    _, lp, _ = _hand(submission, weights=[1.0, 1.0, 1.0])
    g = _grad(lp)
    if (g > 0).all():
        raise Hint("dL/dlog pi is positive for positive weights: your loss is +mean(w log pi), so descending it "
                   "lowers the probability of the actions that did well")
    assert torch.allclose(g, torch.full((3,), -1.0 / 3.0), atol=1e-6), f"dL/dlog pi = {g.tolist()}, expected -1/3 each"


@check(exercise="reinforce_loss", points=2, visibility="public",
       message="Average over the batch, do not sum: with a sum the step size grows with the batch size (a batch "
               "of 1024 steps would take steps 1024 times larger than one of 1). Here four steps with log pi = -1 "
               "and w = 1: the mean gives L = 1, the sum L = 4.")
def test_mean_not_sum(submission):
    loss, lp, _ = _hand(submission, log_probs=[-1.0] * 4, weights=[1.0] * 4)
    if torch.isclose(loss, torch.tensor(4.0)):
        raise Hint("L = 4 on four steps of -log pi = 1: your loss sums over the batch instead of averaging")
    assert torch.isclose(loss, torch.tensor(1.0), atol=1e-6), f"L = {loss.item():.6g}, expected 1"
    assert torch.allclose(_grad(lp), torch.full((4,), -0.25), atol=1e-6), f"dL/dlog pi = {_grad(lp).tolist()}"


@check(exercise="reinforce_loss", points=2, visibility="public",
       message="The weights are fixed numbers (returns, or advantages computed from a critic): detach them "
               "(weights.detach()). Here they are given with requires_grad=True, as advantages computed from an "
               "undetached critic would be; your loss must send them no gradient. (This check counts once the "
               "loss is right.)")
def test_no_gradient_through_weights(submission):
    loss, lp, w = _hand(submission, weights_grad=True)
    if _grad(w).abs().sum() > 0:
        raise Hint("the weights received a gradient: the loss differentiates through them (into the critic, in "
                   "REINFORCE with a baseline)")
    if not torch.isclose(loss, torch.tensor(HAND_LOSS), atol=1e-6) or _grad(lp).abs().sum() == 0:
        raise Hint("your loss is not the REINFORCE loss here (see the hand-computed check): this check counts "
                   "only once it is")


def _compare_with_estimator(submission, env_id, seed):
    case = loss_case(env_id, seed)
    net = case.net
    net.zero_grad()
    log_probs = net.dist(case.obs).log_prob(case.actions)  # (B,), summed over action dimensions
    loss = as_loss(submission.reinforce_loss(log_probs, case.weights.clone()))
    loss.backward()
    expected = estimator_by_hand(case)  # the estimator, which the loss's gradient must be minus of
    names = [name for name, _ in net.named_parameters() if not name.startswith("critic")]
    params = [p for name, p in net.named_parameters() if not name.startswith("critic")]
    for name, p, e in zip(names, params, expected):
        g = torch.zeros_like(p) if p.grad is None else p.grad
        if torch.allclose(g, e, rtol=1e-4, atol=1e-6) and e.abs().sum() > 0:
            raise Hint(f"the gradient on {name} is +estimator: descending your loss would descend J (the sign)")
        if torch.allclose(g, -e * len(case.weights), rtol=1e-4, atol=1e-5):
            raise Hint(f"the gradient on {name} is B times the estimator's: a sum over the batch, not a mean")
        assert torch.allclose(g, -e, rtol=1e-4, atol=1e-6), f"the gradient on {name} differs from minus the estimator"


@check(exercise="reinforce_loss", points=2, visibility="hidden",
       message="On a real CartPole batch (the course's softmax policy, 64 steps), the gradient your loss sends "
               "into the policy should be minus the REINFORCE estimator 1/B sum_i w_i grad log pi(a_i | s_i), "
               "computed one sample at a time.")
def test_gradient_is_the_estimator_on_cartpole(submission):
    _compare_with_estimator(submission, CARTPOLE, seed=0)


@check(exercise="reinforce_loss", points=2, visibility="hidden",
       message="On a real Pendulum batch (the course's Gaussian policy: log pi summed over the action's "
               "dimensions, a learned log-std), the gradient your loss sends into the mean network and into the "
               "log-std should be minus the REINFORCE estimator, computed one sample at a time.")
def test_gradient_is_the_estimator_on_pendulum(submission):
    _compare_with_estimator(submission, PENDULUM, seed=1)


@check(exercise="reinforce_loss", points=4, visibility="hidden", timeout=30, after_others=True,
       message="Inside the course's REINFORCE (CartPole-v1, 4 workers x 256 steps a batch, the baseline on, the "
               "reference reward-to-go and advantages), your loss should make the greedy policy reach a mean "
               "evaluation return of 475 (5 episodes) within 100,000 environment steps for a majority of 3 seeds.")
def test_reinforce_learns_cartpole(submission, reference):
    require_cartpole_learning(reference.reward_to_go, submission.reinforce_loss, reference.normalized_advantages)
