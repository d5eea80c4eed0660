"""Checks for ``dpg_gradient(actor, critic, obs) -> [gradient per actor parameter]``.

On a linear-quadratic problem the answer is known in closed form: on the sigma points of the discounted
state distribution the DPG is grad_theta J exactly (cases.lqr_case). On real Pendulum and HalfCheetah
states with the course's networks it is checked against finite differences of mean_i Q(s_i, mu(s_i)).
"""

import torch

from grader.checks import Hint, check
from grader.suites.common import check_no_graph
from grader.suites.nb05_dpg.cases import (as_gradient, describe, directional_fd, flat, fresh, lqr_case,
                                             lqr_fd_gradient, network_case, no_gradient_left)
from grader.suites.continuous import CHEETAH, PENDULUM
from grader.testnets import Peaked, Scaled


@check(exercise="dpg_gradient", points=3, visibility="public",
       message="g = (1/B) sum_i grad_a Q(s_i, a)|_{a = mu(s_i)} grad_theta mu(s_i). Here mu_w(s) = w s_0 with "
               "w = 0.5, Q(s, a) = -(a - s_1)^2, states (1, 0) and (2, 3): mu = (0.5, 1), grad_a Q = -2(mu - s_1) "
               "= (-1, 4), grad_w mu = s_0 = (1, 2), so g = (-1 * 1 + 4 * 2) / 2 = 3.5. (-3.5: the gradient of "
               "the actor's LOSS -Q, not of J; 7: a sum, not a mean; 1.5: grad_a Q alone, without the actor's "
               "factor grad_theta mu.)")
def test_hand_computed(submission):
    obs = torch.tensor([[1.0, 0.0], [2.0, 3.0]])
    mu = Scaled(0.5)
    (g,) = as_gradient(submission.dpg_gradient(mu, Peaked(), obs), mu)
    if torch.isclose(g, torch.tensor(-3.5)):
        raise Hint("your gradient is -3.5: the sign of the loss -Q. The DPG is the ascent direction of J: +3.5")
    assert torch.isclose(g, torch.tensor(3.5), atol=1e-5), describe(g, 3.5)


@check(exercise="dpg_gradient", points=3, visibility="public",
       message="On a linear-quadratic problem with 3 states and 2 actions (mu_theta(s) = theta s, theta (2, 3), "
               "the exact critic Q^theta), on a batch whose average is the discounted state distribution's "
               "expectation, the DPG must equal grad_theta J, entry by entry. Each action dimension j has its own "
               "slope dQ/da_j, which multiplies grad_theta mu_j: summing the slopes over j first, or reshaping "
               "(B, m) the wrong way, mixes the rows of theta.")
def test_lqr_two_actions(submission):
    case = lqr_case(3, 2, seed=0)
    (g,) = as_gradient(submission.dpg_gradient(case.actor, case.critic, case.obs), case.actor)
    expected = torch.as_tensor(case.lqr.gradient(case.theta))
    assert torch.allclose(g, expected, rtol=1e-6, atol=1e-8), describe(g, expected)


@check(exercise="dpg_gradient", points=2, visibility="public",
       message="The function returns the gradient and changes nothing: no parameter's .grad may be filled "
               "(loss.backward() fills the critic's too; torch.autograd.grad does not). (This check counts once "
               "the gradient is right.)")
def test_no_gradient_left_behind(submission):
    case = lqr_case(2, 1, seed=1)
    out = submission.dpg_gradient(case.actor, case.critic, case.obs)
    no_gradient_left(case)
    (g,) = as_gradient(out, case.actor)
    if not torch.allclose(g, torch.as_tensor(case.lqr.gradient(case.theta)), rtol=1e-6, atol=1e-8):
        raise Hint("your gradient is not the DPG here (see the other checks): this check counts only once it is")


@check(exercise="dpg_gradient", points=1, visibility="public",
       message="The returned gradient is a number for an optimiser to step with, not part of a graph: it must "
               "carry no gradient history (torch.autograd.grad without create_graph=True, or .detach()). One "
               "that keeps the graph holds the actor's and the critic's activations alive, and a later "
               "backward through it would differentiate the gradient itself.")
def test_returns_no_graph(submission):
    case = lqr_case(2, 1, seed=1)
    out = submission.dpg_gradient(case.actor, case.critic, case.obs)
    as_gradient(out, case.actor)
    if not any(torch.as_tensor(g).detach().abs().sum() > 0 for g in (out if isinstance(out, (list, tuple)) else [out])):
        raise Hint("every entry of your result is 0 here, where the gradient is not: no graph is not yet an answer")
    check_no_graph(list(out) if isinstance(out, (list, tuple)) else out, "the returned gradient",
                   "It is the DPG's value, which an optimiser applies; nothing back-propagates through it.")


@check(exercise="dpg_gradient", points=3, visibility="hidden",
       message="On linear-quadratic problems you have not seen (2 to 5 states, 1 to 3 actions), your DPG differs "
               "from the finite-difference gradient of J(theta). Check every action dimension's slope, the mean "
               "over the batch and the sign (ascent on J).")
def test_lqr_against_finite_differences_of_j(submission):
    for n, m, seed in ((2, 1, 11), (4, 3, 12), (5, 2, 13)):
        case = lqr_case(n, m, seed)
        (g,) = as_gradient(submission.dpg_gradient(case.actor, case.critic, case.obs), case.actor)
        fd = torch.as_tensor(lqr_fd_gradient(case.lqr, case.theta))
        assert torch.allclose(g, fd, rtol=1e-5, atol=1e-6), f"n = {n}, m = {m}: " + describe(g, fd)


@check(exercise="dpg_gradient", points=3, visibility="hidden",
       message="On real Pendulum and HalfCheetah states with the course's Actor (tanh-squashed, two hidden layers) "
               "and Critic, your DPG differs from finite differences of mean_i Q(s_i, mu(s_i)) along random "
               "directions in the actor's parameters (every layer's weights and biases; 6 action dimensions for "
               "HalfCheetah).")
def test_networks_against_finite_differences(submission):
    for env_id, seed in ((PENDULUM, 0), (CHEETAH, 1)):
        case = network_case(env_id, seed)
        grads = as_gradient(submission.dpg_gradient(case.actor, case.critic, case.obs), case.actor)
        gen = torch.Generator().manual_seed(seed)
        for _ in range(3):
            v = [torch.randn(p.shape, generator=gen, dtype=p.dtype) for p in case.actor.parameters()]
            fd = directional_fd(fresh(case), v)
            mine = float(flat(grads) @ flat(v))
            assert abs(mine - fd) <= 1e-5 * (1 + abs(fd)), (
                f"{env_id}: along a random direction, yours {mine:.6g}, finite differences {fd:.6g}")


@check(exercise="dpg_gradient", points=1, visibility="hidden",
       message="With the course's networks on HalfCheetah states, the call must leave every parameter's .grad "
               "empty (the critic is only read; an agent's optimisers would step with what you leave there) and "
               "change no parameter. (This check counts once the gradient is right.)")
def test_networks_untouched(submission, reference):
    case = network_case(CHEETAH, 2)
    before = [p.detach().clone() for net in (case.actor, case.critic) for p in net.parameters()]
    grads = as_gradient(submission.dpg_gradient(case.actor, case.critic, case.obs), case.actor)
    no_gradient_left(case)
    after = [p.detach() for net in (case.actor, case.critic) for p in net.parameters()]
    assert all(torch.equal(b, a) for b, a in zip(before, after)), "parameters changed"
    c = fresh(case)
    ref = reference.dpg_gradient(c.actor, c.critic, c.obs)
    if not torch.allclose(flat(grads), flat(ref), rtol=1e-6, atol=1e-9):
        raise Hint("your gradient is not the DPG here (see the other checks): this check counts only once it is")
