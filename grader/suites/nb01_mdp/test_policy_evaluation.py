"""Checks for ``policy_evaluation(mdp, policy, tol) -> V``."""

import numpy as np

from course.mdp import deterministic_policy, grid_world, uniform_policy
from grader.checks import Hint, check
from grader.suites.nb01_mdp.cases import (exact_policy_value, frozen_lake, labyrinth_optimal_value, random_policy,
                                         seeded_random_mdps, two_state_mdp)


def _shape_hint(V, mdp):
    V = np.asarray(V)
    if V.shape != (mdp.n_states,):
        raise Hint(f"returned shape {V.shape}; expected one value per state, shape ({mdp.n_states},)")
    if not np.all(np.isfinite(V)):
        raise Hint("returned values that contain nan or inf; expected one finite value per state")
    return V


@check(exercise="policy_evaluation", points=2, visibility="public",
       message="On a two-state MDP where state 0 pays 1 forever (gamma = 0.5), V(0) must be "
               "1 / (1 - gamma) = 2, and state 1, which is terminal, must be worth 0.")
def test_hand_computed_two_state(submission):
    mdp = two_state_mdp(gamma=0.5)
    V = _shape_hint(submission.policy_evaluation(mdp, np.array([[1.0, 0.0], [0.5, 0.5]]), 1e-10), mdp)
    _terminal_hint(V)
    np.testing.assert_allclose(V, [2.0, 0.0], atol=1e-6)


@check(exercise="policy_evaluation", points=1, visibility="public",
       message="On the two-state MDP (gamma = 0.5), the policy that stays or leaves state 0 with probability "
               "1/2 each is worth V(0) = 0.5 * (1 + 0.5 * V(0)) + 0.5 * 0, so V(0) = 2/3. Average over the "
               "actions with weights pi(a|s); the max over actions gives V*(0) = 2, the value of the best "
               "policy, not of this one.")
def test_hand_computed_stochastic_policy(submission):
    mdp = two_state_mdp(gamma=0.5)
    V = _shape_hint(submission.policy_evaluation(mdp, np.array([[0.5, 0.5], [0.5, 0.5]]), 1e-10), mdp)
    _terminal_hint(V)
    assert abs(V[0] - 2 / 3) < 1e-6, f"your V(0) = {V[0]:.6g}"


def _terminal_hint(V):
    """The two-state MDP's state 1 is terminal: say so by name when its value is not 0."""
    if abs(V[1]) > 1e-6:
        raise Hint(f"your V(1) = {V[1]:.6g}, but state 1 is terminal (mdp.terminal = [False, True]) and must be "
                   "worth 0: its row of R (which pays 5) must never count, and no value may flow out of it "
                   "(mask with mdp.terminal)")


@check(exercise="policy_evaluation", points=1, visibility="public",
       message="In the labyrinth (gamma = 0.9), the policy that always moves toward the goal by a "
               "shortest path is worth 100 * 0.9**d in a cell d moves from the goal.")
def test_labyrinth_shortest_path_policy(submission):
    world = grid_world()
    V_star = labyrinth_optimal_value(world)
    # the move whose next cell is worth the most is a shortest-path move (rewards are 0 off the goal)
    actions = np.argmax(world.mdp.P @ V_star, axis=1)
    pi = deterministic_policy(actions, world.mdp.n_actions)
    V = _shape_hint(submission.policy_evaluation(world.mdp, pi, 1e-10), world.mdp)
    np.testing.assert_allclose(V, V_star, atol=1e-6)


@check(exercise="policy_evaluation", points=2, visibility="hidden",
       message="Your values differ from the exact solution of the Bellman expectation equation on "
               "random MDPs with stochastic policies. Weight each action's one-step return by "
               "pi(a|s), discount the next state's value by gamma, and sweep until no state changes by tol "
               "(with gamma = 0.99, a fixed hundred sweeps are far from converged).")
def test_matches_exact_solution_on_random_mdps(submission):
    for i, mdp in enumerate(seeded_random_mdps()):
        pi = random_policy(mdp.n_states, mdp.n_actions, seed=i)
        V = _shape_hint(submission.policy_evaluation(mdp, pi, 1e-10), mdp)
        np.testing.assert_allclose(V, exact_policy_value(mdp, pi), atol=1e-6)


@check(exercise="policy_evaluation", points=2, visibility="hidden",
       message="Terminal states must have value 0 and must not pass value on: the episode is over, "
               "so ignore their rows of P and R (mask them with mdp.terminal).")
def test_terminal_states(submission):
    for i, mdp in enumerate(seeded_random_mdps(n_terminal=2)):
        pi = random_policy(mdp.n_states, mdp.n_actions, seed=i)
        V = _shape_hint(submission.policy_evaluation(mdp, pi, 1e-10), mdp)
        np.testing.assert_allclose(V, exact_policy_value(mdp, pi), atol=1e-6)


@check(exercise="policy_evaluation", points=2, visibility="hidden",
       message="Your evaluation of the uniform random policy on FrozenLake (slippery, gamma = 0.95) "
               "is wrong. Holes and the goal are terminal states there.")
def test_frozen_lake_uniform_policy(submission):
    mdp = frozen_lake(0.95)
    pi = uniform_policy(mdp)
    V = _shape_hint(submission.policy_evaluation(mdp, pi, 1e-10), mdp)
    np.testing.assert_allclose(V, exact_policy_value(mdp, pi), atol=1e-6)


@check(exercise="policy_evaluation", points=1, visibility="hidden",
       message="policy_evaluation must not modify the MDP's arrays or the policy it is given (this check "
               "counts once the values it returns are right).")
def test_inputs_untouched(submission):
    mdp = seeded_random_mdps(n_terminal=1)[0]
    pi = random_policy(mdp.n_states, mdp.n_actions, seed=0)
    before = (mdp.P.copy(), mdp.R.copy(), pi.copy())
    V = submission.policy_evaluation(mdp, pi, 1e-10)
    for a, b in zip(before, (mdp.P, mdp.R, pi)):
        np.testing.assert_array_equal(a, b)
    # leaving the inputs alone counts only for a call that did its job
    if not np.allclose(_shape_hint(V, mdp), exact_policy_value(mdp, pi), atol=1e-6):
        raise Hint("your values are not those of the policy here (see the other checks): leaving the inputs "
                   "untouched counts only once policy_evaluation returns V^pi")
