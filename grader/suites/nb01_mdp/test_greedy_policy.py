"""Checks for ``greedy_policy(mdp, V) -> actions``."""

import numpy as np

from course.dp import value_iteration
from course.mdp import deterministic_policy, grid_world
from grader.checks import Hint, check
from grader.suites.nb01_mdp.cases import (exact_policy_value, frozen_lake, labyrinth_optimal_value,
                                         seeded_random_mdps, two_state_mdp)


def _actions(submission, mdp, V):
    a = np.asarray(submission.greedy_policy(mdp, V.copy()))
    if a.shape != (mdp.n_states,):
        raise Hint(f"returned shape {a.shape}; expected one action per state, shape ({mdp.n_states},)")
    if not np.issubdtype(a.dtype, np.integer):
        raise Hint(f"returned dtype {a.dtype}; actions are integer indices")
    if a.min() < 0 or a.max() >= mdp.n_actions:
        raise Hint(f"returned actions outside [0, {mdp.n_actions})")
    return a


def _is_optimal(mdp, actions, V_star):
    V_pi = exact_policy_value(mdp, deterministic_policy(actions, mdp.n_actions))
    return np.allclose(V_pi, V_star, atol=1e-6)


def _optimal_value(reference, mdp):
    return value_iteration(reference.bellman_optimality_backup, mdp, tol=1e-12, max_iter=100_000).V


@check(exercise="greedy_policy", points=2, visibility="public",
       message="In the two-state MDP with V = [2, 0] (gamma = 0.5), staying (action 0: 1 + 0.5 * 2 = 2) "
               "beats leaving (action 1: 0), so state 0 must get action 0. With V = [-4, 0] staying is worth "
               "1 + 0.5 * (-4) = -1 and leaving 0, so state 0 must get action 1. With V = [-1.5, 0] the discount "
               "decides: staying is worth 1 + 0.5 * (-1.5) = 0.25 > 0, so action 0 (without gamma, 1 - 1.5 = -0.5 "
               "would pick leaving).")
def test_hand_computed(submission):
    assert _actions(submission, two_state_mdp(0.5), np.array([2.0, 0.0]))[0] == 0, "V = [2, 0]"
    assert _actions(submission, two_state_mdp(0.5), np.array([-4.0, 0.0]))[0] == 1, "V = [-4, 0]"
    assert _actions(submission, two_state_mdp(0.5), np.array([-1.5, 0.0]))[0] == 0, "V = [-1.5, 0]: gamma counts"


@check(exercise="greedy_policy", points=1, visibility="public",
       message="The reward counts: in the two-state MDP with V = [-1, 0] (gamma = 0.5), staying (action 0) is "
               "worth R(0, 0) + 0.5 * V(0) = 1 + 0.5 * (-1) = 0.5 and leaving (action 1) 0 + 0.5 * 0 = 0, so state "
               "0 must get action 0. Comparing the next states' values alone (-1 against 0) picks action 1: "
               "rank actions by R(s, a) + gamma * sum_s' P(s'|s, a) V(s').")
def test_reward_counts(submission):
    assert _actions(submission, two_state_mdp(0.5), np.array([-1.0, 0.0]))[0] == 0, "V = [-1, 0]"
    if _actions(submission, two_state_mdp(0.5), np.array([-4.0, 0.0]))[0] != 1:  # a constant action 0 is no policy
        raise Hint("with V = [-4, 0] leaving (action 1, worth 0) beats staying (action 0, worth 1 + 0.5 * (-4) = -1), "
                   "but your policy stays: the reward counts only once the policy follows the values")


@check(exercise="greedy_policy", points=2, visibility="public",
       message="Greedy with respect to the labyrinth's V*, your policy must reach the goal from every cell "
               "by a shortest path.")
def test_labyrinth_shortest_paths(submission):
    world = grid_world()
    V_star = labyrinth_optimal_value(world)
    assert _is_optimal(world.mdp, _actions(submission, world.mdp, V_star), V_star)


@check(exercise="greedy_policy", points=3, visibility="hidden",
       message="The greedy policy with respect to V* is not optimal on random MDPs. Compare actions by "
               "their one-step lookahead R(s,a) + gamma * sum_s' P(s'|s,a) V(s'), reward included.")
def test_optimal_on_random_mdps(submission, reference):
    for mdp in seeded_random_mdps(n_terminal=1):
        V_star = _optimal_value(reference, mdp)
        assert _is_optimal(mdp, _actions(submission, mdp, V_star), V_star)


@check(exercise="greedy_policy", points=2, visibility="hidden",
       message="The greedy policy with respect to V* is not optimal on FrozenLake (slippery): with "
               "stochastic transitions, weight next states by their probabilities.")
def test_optimal_on_frozen_lake(submission, reference):
    mdp = frozen_lake(0.99)
    V_star = _optimal_value(reference, mdp)
    assert _is_optimal(mdp, _actions(submission, mdp, V_star), V_star)


@check(exercise="greedy_policy", points=1, visibility="hidden",
       message="Ties must go to the lowest action index (as np.argmax does), so that policies can be "
               "compared action by action (this check counts once the policy picks the better action where "
               "there is no tie).")
def test_ties_lowest_index(submission):
    mdp = two_state_mdp(0.5)
    # With V = [0, 0], action 0 pays 1 and action 1 pays 0: not a tie. Make a tie with V(0) = -2:
    # Q(0, 0) = 1 + 0.5 * (-2) = 0 = Q(0, 1).
    assert _actions(submission, mdp, np.array([-2.0, 0.0]))[0] == 0
    if _actions(submission, mdp, np.array([-4.0, 0.0]))[0] != 1:  # no tie: leaving (0) beats staying (-1)
        raise Hint("with V = [-4, 0] leaving (action 1, worth 0) beats staying (action 0, worth 1 + 0.5 * (-4) = "
                   "-1), but your policy stays: ties are judged only once the policy follows the values")
