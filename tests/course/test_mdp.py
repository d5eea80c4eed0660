import gymnasium as gym
import numpy as np
import pytest

from course.dp import policy_iteration, value_iteration
from course.mdp import (TabularMDP, deterministic_policy, from_toy_text, grid_world, random_mdp, uniform_policy,
                        weather_chain)
from solutions.nb01_mdp import bellman_optimality_backup, greedy_policy, policy_evaluation


def test_labyrinth_reproduces_the_slides_value_table():
    world = grid_world()
    V = value_iteration(bellman_optimality_backup, world.mdp, tol=1e-10).V
    expected = np.array([[43, 48, np.nan, 90, 100], [48, 53, np.nan, 81, np.nan], [53, 59, 66, 73, np.nan]])
    np.testing.assert_array_equal(np.round(world.to_grid(V)), expected)


def test_grid_world_walls_and_exit():
    world = grid_world(("G.", "#."), gamma=0.5, goal_reward=10)
    mdp = world.mdp
    assert mdp.n_states == 4 and mdp.terminal.tolist() == [False, False, False, True]
    s = world.cells.index((1, 1))
    assert mdp.P[s, 3, s] == 1.0  # moving left into the wall stays put
    assert mdp.P[s, 0, world.cells.index((0, 1))] == 1.0
    assert np.all(mdp.R[world.cells.index((0, 0))] == 10)


def test_from_toy_text_frozen_lake():
    mdp = from_toy_text(gym.make("FrozenLake-v1"), gamma=0.9)
    assert mdp.P.shape == (16, 4, 16) and np.allclose(mdp.P.sum(axis=2), 1)
    assert np.flatnonzero(mdp.terminal).tolist() == [5, 7, 11, 12, 15]  # holes and the goal
    assert mdp.R.max() == pytest.approx(1 / 3)  # reaching the goal from 14 or 11 on ice


def test_tabular_mdp_validates_its_arrays():
    mdp = random_mdp(3, 2)
    with pytest.raises(ValueError, match="sum to 1"):
        TabularMDP(mdp.P * 2, mdp.R, 0.9, mdp.terminal)
    with pytest.raises(ValueError, match="R must have shape"):
        TabularMDP(mdp.P, mdp.R.T, 0.9, mdp.terminal)
    with pytest.raises(ValueError, match="gamma"):
        TabularMDP(mdp.P, mdp.R, 1.5, mdp.terminal)


def test_policy_helpers():
    pi = deterministic_policy(np.array([1, 0]), 3)
    assert pi.tolist() == [[0, 1, 0], [1, 0, 0]]
    assert np.allclose(uniform_policy(random_mdp(4, 5)).sum(axis=1), 1)


def test_weather_chain_simulation_matches_stationary_distribution():
    chain = weather_chain()
    assert chain.P[0, 2] == 0  # Sunny never turns straight to Raining
    mu = chain.stationary_distribution()
    assert np.allclose(mu @ chain.P, mu) and mu.sum() == pytest.approx(1)
    freq = np.bincount(chain.simulate(0, 20_000, seed=0), minlength=3) / 20_001
    np.testing.assert_allclose(freq, mu, atol=0.03)


def test_value_and_policy_iteration_agree():
    mdp = random_mdp(12, 3, gamma=0.9, n_terminal=2, seed=5)
    vi = value_iteration(bellman_optimality_backup, mdp, tol=1e-12)
    pi = policy_iteration(policy_evaluation, greedy_policy, mdp)
    assert vi.converged and pi.n_iter < 10
    np.testing.assert_allclose(pi.V, vi.V, atol=1e-8)
    assert vi.history.shape == (len(vi.deltas) + 1, 12)
    assert np.all(vi.deltas[1:] <= 0.9 * vi.deltas[:-1] + 1e-12)  # the contraction, sweep by sweep


def test_value_iteration_rejects_a_wrong_shape():
    with pytest.raises(ValueError, match="shape"):
        value_iteration(lambda mdp, V: V[:-1], random_mdp(3, 2))
