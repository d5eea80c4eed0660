"""Checks for ``a2c_loss(log_probs, values, entropy, advantages, returns, value_coef, entropy_coef) -> loss``.

Real inputs come from the course's actor-critic networks on real CartPole and Pendulum rollouts, as the
agent passes them (cases.loss_inputs); the gradients the loss sends into the networks are compared
with the reference's.
"""

import copy

import torch

from grader.checks import Hint, check
from grader.suites.nb09_a2c_gae.cases import (CARTPOLE, PENDULUM, actor_critic, as_loss, loss_case, loss_inputs,
                                                 require_cartpole_learning)

HAND = dict(log_probs=[-1.0, -2.0], values=[1.0, 3.0], entropy=[0.5, 0.7], advantages=[2.0, -1.0],
            returns=[2.0, 2.0])


def _hand(submission, value_coef=0.5, entropy_coef=0.01, grad_targets=False):
    t = {k: torch.tensor(v, requires_grad=k in ("log_probs", "values", "entropy") or grad_targets)
         for k, v in HAND.items()}
    loss = as_loss(submission.a2c_loss(t["log_probs"], t["values"], t["entropy"], t["advantages"], t["returns"],
                                       value_coef, entropy_coef))
    loss.backward()
    return loss.detach(), t


def _grad(t: torch.Tensor) -> torch.Tensor:
    return torch.zeros_like(t) if t.grad is None else t.grad


@check(exercise="a2c_loss", points=3, visibility="public",
       message="L = -mean(A * log pi) + value_coef * mean((R - V)^2) - entropy_coef * mean(H). Here log pi = "
               "(-1, -2), A = (2, -1), V = (1, 3), R = (2, 2), H = (0.5, 0.7), value_coef = 0.5, entropy_coef = "
               "0.01: policy term -(2 * -1 + -1 * -2) / 2 = 0, value term 0.5 * (1 + 1) / 2 = 0.5, entropy term "
               "-0.01 * 0.6, so L = 0.494, with dL/dlog pi = -A / 2 = (-1, 0.5), dL/dV = (-0.5, 0.5) and "
               "dL/dH = (-0.005, -0.005).")
def test_hand_computed(submission):
    loss, t = _hand(submission)
    assert torch.isclose(loss, torch.tensor(0.494), atol=1e-6), f"L = {loss.item():.6g}, expected 0.494"
    for name, expected in (("log_probs", [-1.0, 0.5]), ("values", [-0.5, 0.5]), ("entropy", [-0.005, -0.005])):
        assert torch.allclose(_grad(t[name]), torch.tensor(expected), atol=1e-6), (
            f"dL/d{name} = {_grad(t[name]).tolist()}, expected {expected}")


@check(exercise="a2c_loss", points=2, visibility="public",
       message="The entropy bonus is SUBTRACTED: L = ... - entropy_coef * mean(H), so that gradient descent on "
               "L raises the entropy and keeps the policy exploring (dL/dH_i = -entropy_coef / B < 0). Adding "
               "it makes the policy collapse onto one action early.")
def test_entropy_sign(submission):
    _, t = _hand(submission, value_coef=0.0, entropy_coef=0.2)
    g = _grad(t["entropy"])
    if (g > 0).all():
        raise Hint("dL/dH is positive: your loss adds the entropy, so minimising it lowers the entropy")
    assert torch.allclose(g, torch.tensor([-0.1, -0.1]), atol=1e-6), f"dL/dH = {g.tolist()}, expected -0.2 / 2 each"


@check(exercise="a2c_loss", points=2, visibility="public",
       message="Advantages and returns are targets, fixed numbers: detach them (A.detach(), R.detach()). They are "
               "computed from the critic, so without detach the policy term would push gradient into the "
               "critic through A, and the value term would move its own target R. Here both are given with "
               "requires_grad=True; your loss must send them no gradient. (This check counts once the loss "
               "is right.)")
def test_no_gradient_through_advantages_and_returns(submission):
    loss, t = _hand(submission, grad_targets=True)
    for name, what in (("advantages", "the policy term differentiates through A"),
                       ("returns", "the value term differentiates through its target R")):
        if _grad(t[name]).abs().sum() > 0:
            raise Hint(f"{name} received a gradient: {what}")
    # sending no gradient counts only if the loss is the A2C loss (a constant sends none either)
    if not torch.isclose(loss, torch.tensor(0.494), atol=1e-6) or _grad(t["log_probs"]).abs().sum() == 0:
        raise Hint("your loss is not the A2C loss here (see the hand-computed check): this check counts only once "
                   "it is")


@check(exercise="a2c_loss", points=2, visibility="hidden",
       message="On a real CartPole rollout (the course's categorical actor-critic, 128 steps), your loss or the "
               "gradients it sends into the actor and the critic differ from the A2C loss's (means over the "
               "batch; value_coef = 0.25, entropy_coef = 0.05 here: use the coefficients you are given).")
def test_matches_reference_on_cartpole(submission, reference):
    _compare(submission, reference, CARTPOLE, seed=0, value_coef=0.25, entropy_coef=0.05)


@check(exercise="a2c_loss", points=2, visibility="hidden",
       message="On a real Pendulum rollout (the course's Gaussian actor-critic: log-probabilities summed over "
               "action dimensions, a learned log-std), your loss or its gradients differ from the A2C loss's.")
def test_matches_reference_on_pendulum(submission, reference):
    _compare(submission, reference, PENDULUM, seed=1, value_coef=0.5, entropy_coef=0.01)


def _compare(submission, reference, env_id, seed, value_coef, entropy_coef):
    net, case = actor_critic(env_id, seed), loss_case(env_id, seed)
    results = []
    for fn in (submission.a2c_loss, reference.a2c_loss):
        copy_ = copy.deepcopy(net)
        loss = as_loss(fn(*loss_inputs(copy_, case), case.advantages.clone(), case.returns.clone(), value_coef,
                          entropy_coef))
        loss.backward()
        results.append((loss.detach(), [torch.zeros_like(p) if p.grad is None else p.grad for p in copy_.parameters()]))
    (mine, mine_g), (ref, ref_g) = results
    assert torch.isclose(mine, ref, rtol=1e-5, atol=1e-6), f"loss {mine.item():.6g}, expected {ref.item():.6g}"
    names = [n for n, _ in net.named_parameters()]
    for name, g, h in zip(names, mine_g, ref_g):
        if not torch.allclose(g, h, rtol=1e-4, atol=1e-7):
            raise Hint(f"the gradient on {name} differs" + (" (it got none)" if g.abs().sum() == 0 else ""))


@check(exercise="a2c_loss", points=4, visibility="hidden", timeout=50, after_others=True,
       message="Inside the course's A2C (CartPole-v1, 16 workers x 8 steps, the course's default networks and "
               "hyper-parameters, the reference GAE), your loss should make the greedy policy reach a mean "
               "evaluation return of 475 (5 episodes) within 60,000 environment steps for a majority of 3 seeds.")
def test_a2c_learns_cartpole(submission, reference):
    require_cartpole_learning(reference.gae_advantages, submission.a2c_loss)
