"""Checks for ``clipped_surrogate_loss(rho, advantages, clip_eps) -> loss``, rho and advantages (B,).

The gradient the loss sends into rho is what the checks read most: where the clipped objective is flat it
must be exactly 0, and elsewhere exactly that of -mean(rho * A). Real ratios and advantages of both signs come
from rollouts of CartPole, Pendulum and HalfCheetah (cases.policy_pair).
"""

import math

import torch

from grader.checks import Hint, check
from grader.suites.nb10_ppo.cases import (CARTPOLE, EPS, HALFCHEETAH, PENDULUM, name_surrogate_mistake, policy_pair,
                                            regions, require_cartpole_learning, surrogate_grad)

HAND_RHO = [0.5, 1.1, 1.5, 0.5, 1.1, 1.5]
HAND_A = [1.0, 1.0, 1.0, -1.0, -1.0, -1.0]
HAND_GRAD = [-1 / 6, -1 / 6, 0.0, 0.0, 1 / 6, 1 / 6]


@check(exercise="clipped_surrogate_loss", points=3, visibility="public",
       message="L = -mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A)). Here eps = 0.2, rho = (0.5, 1.1, 1.5, 0.5, "
               "1.1, 1.5), A = (1, 1, 1, -1, -1, -1): the minima are (0.5, 1.1, 1.2, -0.8, -1.1, -1.5), so "
               "L = -(-0.6) / 6 = 0.1, and dL/drho = (-1, -1, 0, 0, 1, 1) / 6: zero where the clip is active and "
               "its side is the one the advantage favours (rho = 1.5 with A > 0, rho = 0.5 with A < 0), "
               "-A / B everywhere else.")
def test_hand_computed(submission):
    loss, g, _ = surrogate_grad(submission.clipped_surrogate_loss, torch.tensor(HAND_RHO), torch.tensor(HAND_A), EPS)
    if torch.isclose(loss, torch.tensor(-0.1), atol=1e-6):
        if torch.allclose(g, -torch.tensor(HAND_GRAD), atol=1e-6):
            raise Hint("L = -0.1 with dL/drho = (1, 1, 0, 0, -1, -1) / 6: you return the objective itself; "
                       "the optimiser minimises, so the loss is minus the objective")
        raise Hint("L = -0.1: that is max(...) where PPO takes min(...) (an optimistic bound instead of a "
                   "pessimistic one)")
    if not (torch.isclose(loss, torch.tensor(0.1), atol=1e-6) and torch.allclose(g, torch.tensor(HAND_GRAD), atol=1e-6)):
        name_surrogate_mistake(loss, g, torch.tensor(HAND_RHO), torch.tensor(HAND_A), EPS)
    assert torch.isclose(loss, torch.tensor(0.1), atol=1e-6), f"L = {loss.item():.6g}, expected 0.1"
    assert torch.allclose(g, torch.tensor(HAND_GRAD), atol=1e-6), (
        f"dL/drho = {[round(x, 4) for x in g.tolist()]}, expected {[round(x, 4) for x in HAND_GRAD]}")


@check(exercise="clipped_surrogate_loss", points=2, visibility="public",
       message="The loss is MINUS the clipped objective: PPO ascends the surrogate, the optimiser descends the "
               "loss. With rho = 1 (new policy = old) and A = (1, 2) the objective is 1.5, so L = -1.5 and "
               "dL/drho = (-0.5, -1): descending L makes the actions with A > 0 more likely.")
def test_sign_for_descent(submission):
    loss, g, _ = surrogate_grad(submission.clipped_surrogate_loss, torch.ones(2), torch.tensor([1.0, 2.0]), EPS)
    if loss > 0:
        raise Hint(f"L = {loss.item():.4g} > 0 for two actions with positive advantages at rho = 1: the sign is "
                   "that of the objective, so gradient descent would make good actions less likely")
    assert torch.isclose(loss, torch.tensor(-1.5), atol=1e-6), f"L = {loss.item():.6g}, expected -1.5"
    assert torch.allclose(g, torch.tensor([-0.5, -1.0]), atol=1e-6), f"dL/drho = {g.tolist()}, expected (-0.5, -1)"


@check(exercise="clipped_surrogate_loss", points=3, visibility="public",
       message="On a real CartPole rollout (128 ratios of a moved policy, standardised GAE advantages of both "
               "signs, eps = 0.2) the gradient dL/drho_i must be exactly 0 where rho_i > 1 + eps with A_i > 0 "
               "and where rho_i < 1 - eps with A_i < 0 (the objective is flat there: the clip caps the gain), "
               "and exactly -A_i / B everywhere else, including rho_i > 1 + eps with A_i < 0 and rho_i < 1 - eps "
               "with A_i > 0 (the min keeps the unclipped term: a move back is never stopped).")
def test_gradient_zero_only_where_clip_binds(submission):
    pair = policy_pair(CARTPOLE, seed=0)
    rho = (pair.new_log_probs - pair.old_log_probs).exp()
    _, g, _ = surrogate_grad(submission.clipped_surrogate_loss, rho, pair.advantages, EPS)
    where = regions(rho, pair.advantages, EPS)
    B, A = len(rho), pair.advantages
    assert where["zero"].any() and (where["active"] & ((rho - 1).abs() > EPS)).any(), "the rollout needs both cases"
    nonzero_flat = (g[where["zero"]] != 0).sum().item()
    if nonzero_flat:
        i = int(where["zero"].nonzero()[0])
        raise Hint(f"{nonzero_flat} samples get a gradient where the clip binds, e.g. sample {i}: rho = "
                   f"{rho[i].item():.3f}, A = {A[i].item():+.3f}, dL/drho = {g[i].item():.3g}, expected 0")
    expected = -A / B
    wrong = where["active"] & ~torch.isclose(g, expected, rtol=1e-4, atol=1e-7)
    if wrong.any():
        i = int(wrong.nonzero()[0])
        side = "outside the clip range, on the side the advantage does not favour" if (rho[i] - 1).abs() > EPS \
            else "inside the clip range"
        raise Hint(f"sample {i} ({side}): rho = {rho[i].item():.3f}, A = {A[i].item():+.3f}, dL/drho = "
                   f"{g[i].item():.4g}, expected -A / B = {expected[i].item():.4g}")


@check(exercise="clipped_surrogate_loss", points=2, visibility="hidden",
       message="On real CartPole ratios and advantages of both signs, with eps = 0.2 and eps = 0.1 (use the "
               "clip_eps you are given), your loss or its gradient differs from -mean(min(rho A, clip(rho, "
               "1 - eps, 1 + eps) A)).")
def test_matches_reference_on_cartpole(submission, reference):
    for eps in (0.2, 0.1):
        _compare(submission, reference, CARTPOLE, eps, scale=1.0)


@check(exercise="clipped_surrogate_loss", points=2, visibility="hidden",
       message="With advantages that are not of size 1 (here 3 x the standardised GAE of a Pendulum rollout), "
               "your loss or its gradient differs from PPO-CLIP's: clip the ratio, never the advantage.")
def test_clips_the_ratio_not_the_advantage(submission, reference):
    _compare(submission, reference, PENDULUM, EPS, scale=3.0)


@check(exercise="clipped_surrogate_loss", points=1, visibility="hidden", timeout=20,
       message="On a real HalfCheetah-v5 rollout (6-dimensional Gaussian policy), your loss or its gradient "
               "differs from PPO-CLIP's.")
def test_matches_reference_on_halfcheetah(submission, reference):
    _compare(submission, reference, HALFCHEETAH, EPS, scale=1.0)


@check(exercise="clipped_surrogate_loss", points=1, visibility="hidden",
       message="The advantages are fixed weights: no gradient may flow into them (detach them). Given with "
               "requires_grad=True, yours received one.")
def test_no_gradient_through_advantages(submission, reference):
    pair = policy_pair(CARTPOLE, seed=2)
    rho = (pair.new_log_probs - pair.old_log_probs).exp()
    loss, g, g_adv = surrogate_grad(submission.clipped_surrogate_loss, rho, pair.advantages, EPS, grad_advantages=True)
    if g_adv.abs().sum() > 0:
        raise Hint("the advantages received a gradient")
    ref_loss, ref_g, _ = surrogate_grad(reference.clipped_surrogate_loss, rho, pair.advantages, EPS)
    assert torch.isclose(loss, ref_loss, atol=1e-6) and torch.allclose(g, ref_g, atol=1e-7), \
        "a loss that sends no gradient counts only if it is the PPO-CLIP loss"


@check(exercise="clipped_surrogate_loss", points=1, visibility="hidden",
       message="With clip_eps = inf (no clipping) the loss must be the plain importance-sampled surrogate "
               "-mean(rho A), with gradient -A / B on every sample (and no nan).")
def test_infinite_eps_is_unclipped(submission):
    pair = policy_pair(CARTPOLE, seed=1)
    rho = (pair.new_log_probs - pair.old_log_probs).exp()
    loss, g, _ = surrogate_grad(submission.clipped_surrogate_loss, rho, pair.advantages, math.inf)
    assert torch.isclose(loss, -(rho * pair.advantages).mean(), atol=1e-6)
    assert torch.allclose(g, -pair.advantages / len(rho), atol=1e-7)


@check(exercise="clipped_surrogate_loss", points=4, visibility="hidden", timeout=60, after_others=True,
       message="Inside the course's PPO (CartPole-v1, RL-Zoo's settings: 8 workers x 32 steps, 20 epochs, "
               "eps = 0.2 annealed, the reference ratio), your loss should make the greedy policy reach a mean "
               "evaluation return of 475 (5 episodes) within 60,000 environment steps for a majority of 3 seeds.")
def test_ppo_learns_cartpole(submission, reference):
    require_cartpole_learning(reference.probability_ratio, submission.clipped_surrogate_loss)


def _compare(submission, reference, env_id, eps, scale):
    pair = policy_pair(env_id, seed=1)
    rho = (pair.new_log_probs - pair.old_log_probs).exp()
    adv = scale * pair.advantages
    loss, g, _ = surrogate_grad(submission.clipped_surrogate_loss, rho, adv, eps)
    ref_loss, ref_g, _ = surrogate_grad(reference.clipped_surrogate_loss, rho, adv, eps)
    if not (torch.isclose(loss, ref_loss, rtol=1e-5, atol=1e-6) and torch.allclose(g, ref_g, rtol=1e-4, atol=1e-7)):
        name_surrogate_mistake(loss, g, rho, adv, eps)
    assert torch.isclose(loss, ref_loss, rtol=1e-5, atol=1e-6), f"loss {loss.item():.6g}, expected {ref_loss.item():.6g}"
    if not torch.allclose(g, ref_g, rtol=1e-4, atol=1e-7):
        raise Hint(f"the gradient into rho differs on {int((~torch.isclose(g, ref_g, rtol=1e-4, atol=1e-7)).sum())} "
                   f"of {len(rho)} samples")
