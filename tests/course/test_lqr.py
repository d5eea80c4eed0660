"""course/lqr.py: every closed form against Monte Carlo rollouts or finite differences."""

import numpy as np
import pytest
import torch

from course.lqr import (double_integrator, exact_critic, fit_quadratic_critic, linear_actor, random_lqr,
                        sigma_points)

THETA = np.array([[-1.0, -1.5]])  # stabilises the double integrator


@pytest.fixture
def lqr():
    return double_integrator()


def rollout_returns(lqr, theta, s0, sigma, rng, horizon=400):
    """Discounted returns of the (Gaussian) policy from each row of s0, by simulation."""
    s, total = s0.copy(), np.zeros(len(s0))
    for t in range(horizon):
        a = s @ theta.T + sigma * rng.standard_normal((len(s), lqr.n_actions))
        s, r = lqr.step(s, a)
        total += lqr.gamma ** t * r
    return total


def fd_gradient(f, theta, eps=1e-6):
    g = np.zeros_like(theta)
    for idx in np.ndindex(theta.shape):
        d = np.zeros_like(theta)
        d[idx] = eps
        g[idx] = (f(theta + d) - f(theta - d)) / (2 * eps)
    return g


def test_value_matrix_is_the_discounted_return(lqr):
    s0 = np.array([[1.0, 0.0], [0.3, -2.0]])
    returns = rollout_returns(lqr, THETA, s0, 0.0, np.random.default_rng(0))
    X = lqr.value_matrix(THETA)
    assert np.allclose(returns, -np.einsum("bi,ij,bj->b", s0, X, s0), rtol=1e-8)


@pytest.mark.parametrize("sigma", [0.0, 0.7])
def test_J_by_monte_carlo(lqr, sigma):
    rng = np.random.default_rng(1)
    s0 = rng.multivariate_normal(np.zeros(2), lqr.init_cov, size=20000)
    returns = rollout_returns(lqr, THETA, s0, sigma, rng)
    se = returns.std() / np.sqrt(len(returns))
    assert abs(returns.mean() - lqr.J(THETA, sigma)) < 4 * se


def test_q_is_one_step_then_v(lqr):
    sigma = 0.5
    s, a = np.array([[0.5, -1.0], [2.0, 0.1]]), np.array([[0.3], [-1.0]])
    s_next, r = lqr.step(s, a)
    X, c = lqr.value_matrix(THETA), lqr.noise_cost(THETA, sigma)
    v_next = -np.einsum("bi,ij,bj->b", s_next, X, s_next) - c
    q = exact_critic(lqr, THETA, sigma)(torch.as_tensor(s), torch.as_tensor(a)).detach().numpy()
    assert np.allclose(q, r + lqr.gamma * v_next)


@pytest.mark.parametrize("sigma", [0.0, 0.5, 2.0])
def test_gradient_is_finite_differences_of_J(lqr, sigma):
    assert np.allclose(lqr.gradient(THETA, sigma), fd_gradient(lambda t: lqr.J(t, sigma), THETA), rtol=1e-6)


def test_gradient_on_a_random_multi_action_lqr():
    rng = np.random.default_rng(3)
    lqr = random_lqr(4, 3, rng)
    theta = 0.1 * rng.standard_normal((3, 4))
    for sigma in (0.0, 0.3):
        assert np.allclose(lqr.gradient(theta, sigma), fd_gradient(lambda t: lqr.J(t, sigma), theta), rtol=1e-5,
                           atol=1e-8)


def test_stochastic_gradient_tends_to_the_deterministic_one(lqr):
    gaps = [np.abs(lqr.gradient(THETA, s) - lqr.gradient(THETA)).max() for s in (1.0, 0.1, 0.01)]
    assert gaps[0] > gaps[1] > gaps[2] and np.isclose(gaps[1] / gaps[0], 0.01)  # a gap proportional to sigma^2


def test_state_moment_and_sampled_states(lqr):
    sigma, rng = 0.5, np.random.default_rng(4)
    states = lqr.sample_states(THETA, 200_000, rng, sigma)
    empirical = states.T @ states / len(states)
    assert np.allclose(empirical, (1 - lqr.gamma) * lqr.state_moment(THETA, sigma), atol=0.01)


def test_sigma_points_reproduce_the_moment(lqr):
    M = lqr.state_moment(THETA)
    pts = sigma_points(M)
    assert pts.shape == (4, 2) and np.allclose(pts.T @ pts / len(pts), M)


def test_optimal_gain_has_zero_gradient_and_is_best(lqr):
    best = lqr.optimal_gain()
    assert np.abs(lqr.gradient(best)).max() < 1e-8
    rng = np.random.default_rng(5)
    for _ in range(20):
        other = best + 0.1 * rng.standard_normal(best.shape)
        assert lqr.J(other) < lqr.J(best)


def test_unstable_gain_is_refused(lqr):
    assert not lqr.is_stable(np.array([[1.0, 1.0]]))
    with pytest.raises(ValueError):
        lqr.J(np.array([[1.0, 1.0]]))


def test_chain_rule_on_the_torch_side_is_grad_J(lqr):
    """The DPG computed by autograd through linear_actor and exact_critic on the sigma points is grad J."""
    actor, critic = linear_actor(THETA), exact_critic(lqr, THETA)
    obs = torch.as_tensor(sigma_points(lqr.state_moment(THETA)))
    critic(obs, actor(obs)).mean().backward()
    assert np.allclose(actor.weight.grad.numpy(), lqr.gradient(THETA))


def test_lstdq_recovers_q_from_exploring_data(lqr):
    rng = np.random.default_rng(6)
    s = rng.standard_normal((500, 2))
    a = s @ THETA.T + 0.5 * rng.standard_normal((500, 1))  # a behaviour policy: mu plus noise
    s_next, r = lqr.step(s, a)
    critic = fit_quadratic_critic(s, a, r, s_next, THETA, lqr.gamma)
    assert np.allclose(critic.H.detach().numpy(), lqr.q_matrix(THETA), atol=1e-6)
    assert abs(critic.const.item()) < 1e-6
