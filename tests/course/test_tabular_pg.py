"""course/tabular_pg.py: the exact softmax policy gradient, checked against finite differences and
against its own sampled estimators, on MDPs small enough to solve exactly."""

import itertools

import numpy as np

from course import tabular_pg as tpg
from course.mdp import grid_world, random_mdp


def _fd_gradient(mdp, theta, start, eps=1e-6):
    fd = np.zeros_like(theta)
    for s, a in np.ndindex(*theta.shape):
        step = np.zeros_like(theta)
        step[s, a] = eps
        fd[s, a] = (tpg.objective(mdp, theta + step, start) - tpg.objective(mdp, theta - step, start)) / (2 * eps)
    return fd


def test_policy_values_solve_the_bellman_equation():
    mdp = random_mdp(6, 3, gamma=0.8, n_terminal=1, seed=0)
    pi = tpg.softmax_policy(np.random.default_rng(1).normal(size=(6, 3)))
    V, Q = tpg.policy_values(mdp, pi)
    assert V[-1] == 0 and np.all(Q[-1] == 0), "terminal states are worth 0"
    backup = (pi * (mdp.R + mdp.gamma * mdp.P @ V)).sum(axis=1)
    assert np.allclose(V[:-1], backup[:-1])


def test_exact_gradient_matches_finite_differences_with_terminal_states():
    mdp = random_mdp(6, 3, gamma=0.9, n_terminal=2, seed=3)
    theta = np.random.default_rng(4).normal(size=(6, 3))
    assert np.allclose(tpg.exact_gradient(mdp, theta, 0), _fd_gradient(mdp, theta, 0), atol=1e-6)


def test_exact_gradient_on_the_labyrinth_with_coins():
    maze = grid_world()
    coins = tpg.with_coins(maze.mdp, seed=2)
    assert np.all(coins.R[coins.terminal] == 0) and not np.allclose(coins.R, maze.mdp.R)
    theta = 0.3 * np.random.default_rng(5).normal(size=coins.R.shape)
    start = maze.cells.index((2, 0))
    assert np.allclose(tpg.exact_gradient(coins, theta, start), _fd_gradient(coins, theta, start), atol=1e-5)


def test_sampled_estimators_are_unbiased_and_ordered():
    maze = grid_world()
    coins = tpg.with_coins(maze.mdp, seed=0)
    _, Q = tpg.policy_values(coins, np.full(coins.R.shape, 0.25))
    theta = 0.2 * (Q - Q.mean(axis=1, keepdims=True))
    start = maze.cells.index((2, 0))
    exact = tpg.exact_gradient(coins, theta, start)
    episodes = tpg.sample_episodes(coins, tpg.softmax_policy(theta), start, 3000, 300, np.random.default_rng(0))
    assert episodes.ended.mean() > 0.99 and not episodes.alive[episodes.ended, -1].any()
    variances = []
    for name, g in tpg.gradient_estimates(coins, theta, episodes).items():
        mean = g.mean(axis=0)
        se = np.sqrt(((g - mean) ** 2).sum(axis=(1, 2)).mean() / len(g))
        assert np.linalg.norm(mean - exact) < 3 * se, name
        variances.append(((g - exact) ** 2).sum(axis=(1, 2)).mean())
    assert variances[0] > variances[1] > variances[2]


def test_estimates_on_a_one_step_problem_by_hand():
    # one state, two actions, the episode ends after one step: R(tau) = r(a), grad log pi = onehot(a) - pi
    mdp = random_mdp(2, 2, gamma=0.9, n_terminal=1, seed=0)
    P = np.zeros((2, 2, 2))
    P[:, :, 1] = 1.0
    mdp = type(mdp)(P, np.array([[1.0, 3.0], [0.0, 0.0]]), 0.9, mdp.terminal)
    theta = np.array([[0.0, 0.0], [0.0, 0.0]])
    episodes = tpg.sample_episodes(mdp, tpg.softmax_policy(theta), 0, 4, 3, np.random.default_rng(0))
    g = tpg.gradient_estimates(mdp, theta, episodes)
    for i in range(4):
        a = episodes.actions[i, 0]
        expected = np.zeros((2, 2))
        expected[0] = mdp.R[0, a] * (np.eye(2)[a] - 0.5)
        assert np.allclose(g["whole return"][i], expected) and np.allclose(g["reward-to-go"][i], expected)
        V0 = 2.0  # the uniform policy's value of state 0
        assert np.allclose(g["baseline"][i], expected - V0 * np.r_[[np.eye(2)[a] - 0.5], [[0, 0]]])


def test_importance_weights_have_mean_one():
    maze = grid_world()
    theta = 0.3 * np.random.default_rng(1).normal(size=maze.mdp.R.shape)
    pi_old, pi_new = tpg.softmax_policy(theta), tpg.softmax_policy(theta + 0.2)
    pi_new = tpg.softmax_policy(theta + 0.3 * np.random.default_rng(2).normal(size=theta.shape))
    episodes = tpg.sample_episodes(maze.mdp, pi_old, 0, 20000, 5, np.random.default_rng(3))
    W = tpg.importance_weights(episodes, pi_new, pi_old)
    assert W.shape == (20000, 5)
    assert abs(W[:, 0].mean() - 1) < 4 * W[:, 0].std() / np.sqrt(len(W))
    assert np.allclose(W[:, 0], pi_new[0, episodes.actions[:, 0]] / pi_old[0, episodes.actions[:, 0]])


def test_aliased_corridor_needs_a_stochastic_policy():
    world = tpg.aliased_corridor()
    assert world.observation[1] == world.observation[3], "c1 and c3 look the same"
    eye = np.eye(4)

    def value(probs):
        pi = np.zeros((5, 4))
        pi[:4], pi[4, 0] = probs, 1.0
        return tpg.observation_policy_value(world, pi)

    best_det = max(value(eye[list(c)]) for c in itertools.product(range(4), repeat=4))
    coin = value(np.array([eye[tpg.RIGHT], 0.5 * (eye[tpg.LEFT] + eye[tpg.RIGHT]), eye[tpg.DOWN], eye[tpg.LEFT]]))
    assert coin > best_det + 1
