"""Checks for ``bellman_optimality_backup(mdp, V) -> V_new``."""

import numpy as np

from course.dp import value_iteration
from course.mdp import grid_world
from grader.checks import Hint, check
from grader.suites.nb01_mdp.cases import frozen_lake, seeded_random_mdps, two_state_mdp

# Seed 002's labyrinth value table (gamma = 0.9), walls as NaN.
LABYRINTH_TABLE = np.array([[43, 48, np.nan, 90, 100],
                            [48, 53, np.nan, 81, np.nan],
                            [53, 59, 66, 73, np.nan]])


def _backup(submission, mdp, V):
    return _as_values(submission.bellman_optimality_backup(mdp, V.copy()), mdp)


def _as_values(out, mdp):
    """What a backup returned, validated: one finite value per state."""
    out = np.asarray(out)
    if out.shape != (mdp.n_states,):
        raise Hint(f"returned shape {out.shape}; expected one value per state, shape ({mdp.n_states},). "
                   "Did you take the max over the wrong axis?")
    if not np.all(np.isfinite(out)):
        raise Hint("returned values that contain nan or inf; expected one finite value per state")
    return out


@check(exercise="bellman_optimality_backup", points=2, visibility="public",
       message="One backup from V = [10, 0] on the two-state MDP (gamma = 0.5; state 1 is terminal) must "
               "give [max(1 + 0.5 * 10, 0 + 0.5 * 0), 0] = [6, 0].")
def test_hand_computed_backup(submission):
    out = _backup(submission, two_state_mdp(0.5), np.array([10.0, 0.0]))
    if abs(out[1]) > 1e-9:
        raise Hint(f"your (T* V)(1) = {out[1]:.6g}, but state 1 is terminal (mdp.terminal = [False, True]): "
                   "the backup must return 0 there (its row of R pays 5, which must never count); mask with "
                   "mdp.terminal")
    np.testing.assert_allclose(out, [6.0, 0.0], atol=1e-9)


@check(exercise="bellman_optimality_backup", points=2, visibility="public",
       message="Value iteration with your backup should reproduce the labyrinth's value table "
               "(gamma = 0.9): 100 in the goal, 90 next to it, 81, 73, ...")
def test_labyrinth_value_table(submission):
    world = grid_world()
    result = value_iteration(submission.bellman_optimality_backup, world.mdp, tol=1e-9, max_iter=500)
    np.testing.assert_array_equal(np.round(world.to_grid(result.V)), LABYRINTH_TABLE)


@check(exercise="bellman_optimality_backup", points=2, visibility="hidden",
       message="Your backup differs from max_a [R(s,a) + gamma * sum_s' P(s'|s,a) V(s')] on random "
               "MDPs and random value vectors.")
def test_matches_definition_on_random_mdps(submission, reference):
    rng = np.random.default_rng(0)
    for mdp in seeded_random_mdps():
        V = rng.normal(size=mdp.n_states) * 10
        np.testing.assert_allclose(_backup(submission, mdp, V), reference.bellman_optimality_backup(mdp, V),
                                   atol=1e-9)


@check(exercise="bellman_optimality_backup", points=2, visibility="hidden",
       message="Terminal states: the backup must return 0 for them, and must not bootstrap from "
               "them even if the V you are given is non-zero there.")
def test_terminal_states(submission, reference):
    rng = np.random.default_rng(1)
    for mdp in seeded_random_mdps(n_terminal=2):
        V = rng.normal(size=mdp.n_states) * 10  # non-zero on terminal states on purpose
        np.testing.assert_allclose(_backup(submission, mdp, V), reference.bellman_optimality_backup(mdp, V),
                                   atol=1e-9)


@check(exercise="bellman_optimality_backup", points=1, visibility="hidden",
       message="The optimality backup is a gamma-contraction: ||T V1 - T V2||_inf <= gamma ||V1 - V2||_inf. "
               "Yours is not; check the max over actions and the discount.")
def test_contraction(submission):
    rng = np.random.default_rng(2)
    for mdp in seeded_random_mdps():
        for _ in range(5):
            V1, V2 = rng.normal(size=(2, mdp.n_states)) * 10
            lhs = np.max(np.abs(_backup(submission, mdp, V1) - _backup(submission, mdp, V2)))
            assert lhs <= mdp.gamma * np.max(np.abs(V1 - V2)) + 1e-9
            if mdp.gamma > 0 and lhs == 0:  # a constant is a contraction too, but it is no backup
                raise Hint("your backup returns the same values for two different V: T V must depend on V, "
                           "through gamma * sum_s' P(s'|s,a) V(s')")


@check(exercise="bellman_optimality_backup", points=2, visibility="hidden",
       message="Value iteration with your backup does not converge to V* on FrozenLake (slippery, "
               "gamma = 0.99).")
def test_value_iteration_frozen_lake(submission, reference):
    mdp = frozen_lake(0.99)
    result = value_iteration(submission.bellman_optimality_backup, mdp, tol=1e-10, max_iter=5000)
    V_star = value_iteration(reference.bellman_optimality_backup, mdp, tol=1e-12, max_iter=100_000).V
    np.testing.assert_allclose(result.V, V_star, atol=1e-6)


@check(exercise="bellman_optimality_backup", points=1, visibility="hidden",
       message="bellman_optimality_backup must return a new array and leave the V it is given unchanged "
               "(this check counts once the values it returns are right).")
def test_input_untouched(submission, reference):
    mdp = seeded_random_mdps(n_terminal=1)[1]
    V = np.arange(mdp.n_states, dtype=float)
    before = V.copy()
    out = submission.bellman_optimality_backup(mdp, V)
    np.testing.assert_array_equal(V, before)
    # leaving V alone counts only for a call that did its job
    if not np.allclose(_as_values(out, mdp), reference.bellman_optimality_backup(mdp, before), atol=1e-9):
        raise Hint("your backup's values are wrong here (see the other checks): leaving V untouched counts only "
                   "once the backup returns the right values")
