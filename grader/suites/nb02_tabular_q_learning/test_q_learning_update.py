"""Checks for ``q_learning_update(Q, t, alpha, gamma) -> td_error``."""

import numpy as np

from course.tabular import Transition
from grader.checks import Hint, check
from grader.suites.nb02_tabular_q_learning.cases import (as_finite_td_error, cliff_greedy_returns, random_cases,
                                                                small_table)


def _update(submission, Q, t, alpha, gamma):
    return as_finite_td_error(submission.q_learning_update(Q, t, alpha, gamma))


@check(exercise="q_learning_update", points=2, visibility="public",
       message="From s=0, a=1, r=2 to s'=1 with Q(1,.) = [1, 3], alpha = 0.5, gamma = 0.9: "
               "delta = 2 + 0.9 * 3 - 0 = 4.7 and Q(0,1) becomes 0 + 0.5 * 4.7 = 2.35.")
def test_hand_computed(submission):
    Q = small_table()
    delta = _update(submission, Q, Transition(0, 1, 2.0, 1, False, False), 0.5, 0.9)
    assert abs(delta - 4.7) < 1e-9, "TD error"
    assert abs(Q[0, 1] - 2.35) < 1e-9, "Q[0, 1]"


@check(exercise="q_learning_update", points=2, visibility="hidden",
       message="When t.terminated is True, s' is terminal: do not bootstrap (the target is just r).")
def test_terminated_does_not_bootstrap(submission):
    Q = small_table()
    delta = _update(submission, Q, Transition(0, 1, 2.0, 1, True, False), 0.5, 0.9)
    assert abs(delta - 2.0) < 1e-9 and abs(Q[0, 1] - 1.0) < 1e-9


@check(exercise="q_learning_update", points=2, visibility="hidden",
       message="A truncated episode (time limit) must still bootstrap from s': only t.terminated means "
               "the future is worth zero. Using `terminated or truncated` (a `done` flag) here is the bug.")
def test_truncated_still_bootstraps(submission):
    Q = small_table()
    delta = _update(submission, Q, Transition(0, 1, 2.0, 1, False, True), 0.5, 0.9)
    assert abs(delta - 4.7) < 1e-9 and abs(Q[0, 1] - 2.35) < 1e-9


@check(exercise="q_learning_update", points=1, visibility="hidden",
       message="Update Q in place, and only the entry Q[s, a]; return the TD error computed *before* "
               "the update.")
def test_in_place_single_entry(submission):
    for Q, t, _, alpha, gamma in random_cases(30, seed=0):
        mine = Q.copy()
        delta = _update(submission, mine, t, alpha, gamma)
        changed = np.argwhere(~np.isclose(mine, Q)).tolist()
        if not changed:  # no case has a TD error near 0: a right update moves Q[s, a]
            raise Hint("Q[s, a] did not change: update the table you are given in place, Q[s, a] += alpha * delta")
        assert changed == [[t.state, t.action]], "entries other than Q[s, a] changed"
        # whatever the target, Q[s, a] must have moved by alpha times the returned TD error
        assert abs(mine[t.state, t.action] - (Q[t.state, t.action] + alpha * delta)) < 1e-9


@check(exercise="q_learning_update", points=2, visibility="hidden",
       message="Your update differs from Q(s,a) += alpha * (r + gamma * max_a' Q(s',a') - Q(s,a)) on "
               "random transitions (check the max over next actions, alpha and gamma).")
def test_matches_reference_on_random_transitions(submission, reference):
    for Q, t, _, alpha, gamma in random_cases(200, seed=1):
        mine, ref = Q.copy(), Q.copy()
        _update(submission, mine, t, alpha, gamma)
        reference.q_learning_update(ref, t, alpha, gamma)
        np.testing.assert_allclose(mine, ref, atol=1e-9)


@check(exercise="q_learning_update", points=3, visibility="hidden", timeout=20, after_others=True,
       message="Inside the course's training loop (CliffWalking, alpha = 0.5, epsilon = 0.1, 500 "
               "episodes), your update should make the greedy policy walk the optimal path along the "
               "cliff (return -13) for most seeds.")
def test_learns_optimal_cliff_path(submission, reference):
    won = lambda g: g == -13  # noqa: E731
    returns = cliff_greedy_returns(submission.q_learning_update, reference.epsilon_greedy, sarsa=False, won=won)
    wins = sum(map(won, returns))
    assert wins >= 3, f"optimal on {wins} of the {len(returns)} seeds run (3 of 5 needed)"
