"""Checks for ``ddpg_actor_loss(batch, actor, critic) -> loss``."""

import copy

import torch

from course.replay import Batch
from grader.checks import Hint, check
from grader.suites.common import as_loss, assert_close
from grader.suites.continuous import (CHEETAH, Recorder, action_space, actor, critic, parameters, real_batch,
                                     same_values)
from grader.testnets import Peaked, Scaled


def _case(seed: int = 0):
    """A real HalfCheetah batch, a course actor and critic (both trainable, as in the agent before the
    actor's step freezes the critic)."""
    batch = real_batch(CHEETAH)
    return batch, actor(17, action_space(CHEETAH), seed), critic(17, 6, seed + 1)


def _grads(module: torch.nn.Module) -> list[torch.Tensor]:
    return [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in module.parameters()]


@check(exercise="ddpg_actor_loss", points=2, visibility="public",
       message="L = -mean_i Q(s_i, mu(s_i)), with the actor's own actions mu(s_i). With mu_w(s) = w s_0, "
               "w = 0.5, Q(s, a) = -(a - s_1)^2 and s = (1, 0), (2, 1): mu = (0.5, 1.0), Q = (-0.25, 0), so "
               "L = 0.125 and dL/dw = 0.5 (the gradient must flow through the action into w).")
def test_hand_computed(submission):
    obs = torch.tensor([[1.0, 0.0], [2.0, 1.0]])
    batch = Batch(obs, torch.tensor([[3.0], [-3.0]]), torch.zeros(2), obs.clone(), torch.zeros(2), torch.zeros(2))
    mu = Scaled(0.5)
    loss = as_loss(submission.ddpg_actor_loss(batch, mu, Peaked()))
    assert_close(loss.detach(), torch.tensor(0.125))
    if not loss.requires_grad:
        raise Hint("the loss does not require grad: no gradient can reach the actor (detached actions?)")
    loss.backward()
    assert mu.w.grad is not None, "no gradient reached the actor"
    assert_close(mu.w.grad, torch.tensor(0.5))


@check(exercise="ddpg_actor_loss", points=3, visibility="hidden",
       message="On real HalfCheetah observations with the course's Actor and Critic, your loss or its gradient "
               "with respect to the actor's parameters differs from L = -mean_i Q(s_i, mu(s_i)). Mind the "
               "sign: the optimiser minimises L, so L = -Q makes the actor climb the critic.")
def test_value_and_actor_gradient_match_reference(submission, reference):
    batch, mu, q = _case()
    ref_mu, ref_q = copy.deepcopy(mu), copy.deepcopy(q)
    ref = reference.ddpg_actor_loss(batch, ref_mu, ref_q)
    ref.backward()
    loss = as_loss(submission.ddpg_actor_loss(batch, mu, q))
    assert_close(loss.detach(), ref.detach(), rtol=1e-5, atol=1e-6)
    mu.zero_grad(set_to_none=True)
    loss.backward()
    for g, h in zip(_grads(mu), _grads(ref_mu)):
        assert_close(g, h, rtol=1e-4, atol=1e-7)


@check(exercise="ddpg_actor_loss", points=1, visibility="hidden",
       message="The critic must be evaluated at the actor's actions mu(s) on batch.obs, and the gradient must "
               "flow through them into the actor: not at the stored batch.action, and not at "
               "actor(obs).detach() (either way the actor's parameters get no gradient).")
def test_gradient_flows_through_the_actor(submission):
    batch, mu, q = _case(seed=2)
    calls = Recorder(mu, q)
    loss = as_loss(submission.ddpg_actor_loss(batch, mu, q))
    if calls.inputs(mu, 0) is None:
        raise Hint("the actor was never called: the loss is about the actor's actions mu(s)")
    assert torch.equal(calls.inputs(mu, 0), batch.obs), "the actor was not applied to batch.obs"
    if calls.inputs(q, 1) is None:
        raise Hint("the critic was never called")
    with torch.no_grad():
        assert_close(calls.inputs(q, 1), mu(batch.obs))
    mu.zero_grad(set_to_none=True)
    loss.backward()
    if not all(p.grad is not None and p.grad.abs().sum() > 0 for p in mu.parameters()):
        raise Hint("after loss.backward() some of the actor's parameters have no gradient")


@check(exercise="ddpg_actor_loss", points=1, visibility="hidden",
       message="Only return the loss: the function must not call backward() or an optimiser, nor change the "
               "actor's or the critic's parameters (the agent does the backward pass and the actor's step, "
               "with the critic frozen). (This check counts once the loss is right.)")
def test_returns_the_loss_only(submission, reference):
    batch, mu, q = _case(seed=4)
    expected = reference.ddpg_actor_loss(batch, copy.deepcopy(mu), copy.deepcopy(q)).item()
    saved_mu, saved_q = parameters(mu), parameters(q)
    loss = as_loss(submission.ddpg_actor_loss(batch, mu, q))
    assert same_values(mu, saved_mu) and same_values(q, saved_q), "parameters changed"
    assert all(p.grad is None for net in (mu, q) for p in net.parameters()), "gradients were computed"
    # returning only the loss counts only if it is the loss
    if not loss.requires_grad or abs(loss.item() - expected) > 1e-6 + 1e-5 * abs(expected):
        raise Hint("your loss is not -mean_i Q(s_i, mu(s_i)), with a gradient into the actor, here (see the other "
                   "checks): this check counts only once the loss is right")
