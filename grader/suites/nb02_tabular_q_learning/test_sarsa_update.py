"""Checks for ``sarsa_update(Q, t, next_action, alpha, gamma) -> td_error``."""

import numpy as np

from course.tabular import Transition
from grader.checks import Hint, check
from grader.suites.nb02_tabular_q_learning.cases import (as_finite_td_error, cliff_greedy_returns, random_cases,
                                                                small_table)


def _update(submission, Q, t, next_action, alpha, gamma):
    return as_finite_td_error(submission.sarsa_update(Q, t, next_action, alpha, gamma))


@check(exercise="sarsa_update", points=2, visibility="public",
       message="From s=0, a=1, r=2 to s'=1 with next action a'=1, Q(1,.) = [1, 3], alpha = 0.5, "
               "gamma = 0.9: delta = 2 + 0.9 * Q(1,1) - 0 = 4.7 and Q(0,1) becomes 2.35.")
def test_hand_computed(submission):
    Q = small_table()
    delta = _update(submission, Q, Transition(0, 1, 2.0, 1, False, False), 1, 0.5, 0.9)
    assert abs(delta - 4.7) < 1e-9, "TD error"
    assert abs(Q[0, 1] - 2.35) < 1e-9, "Q[0, 1]"


@check(exercise="sarsa_update", points=2, visibility="hidden",
       message="SARSA bootstraps from Q(s', a') for the next action a' it is given, not from "
               "max_a' Q(s', a') (that would be Q-learning).")
def test_uses_next_action_not_max(submission):
    Q = small_table()
    delta = _update(submission, Q, Transition(0, 1, 2.0, 1, False, False), 0, 0.5, 0.9)
    assert abs(delta - (2.0 + 0.9 * 1.0)) < 1e-9, "TD error"
    assert abs(Q[0, 1] - 0.5 * 2.9) < 1e-9, "Q[0, 1]"


@check(exercise="sarsa_update", points=2, visibility="hidden",
       message="Only t.terminated stops the bootstrap: a terminal s' contributes nothing, while a "
               "truncated episode (time limit) still bootstraps from Q(s', a'). An episode can be both (the "
               "last step reached the goal): terminated wins, s' is terminal.")
def test_terminated_vs_truncated(submission):
    Q = small_table()
    assert abs(_update(submission, Q, Transition(0, 1, 2.0, 1, True, False), 1, 0.5, 0.9) - 2.0) < 1e-9
    assert abs(Q[0, 1] - 1.0) < 1e-9, "Q[0, 1] after a terminated transition"
    Q = small_table()
    assert abs(_update(submission, Q, Transition(0, 1, 2.0, 1, False, True), 1, 0.5, 0.9) - 4.7) < 1e-9
    assert abs(Q[0, 1] - 2.35) < 1e-9, "Q[0, 1] after a truncated transition"
    Q = small_table()
    if abs(_update(submission, Q, Transition(0, 1, 2.0, 1, True, True), 1, 0.5, 0.9) - 2.0) > 1e-9:
        raise Hint("a transition both terminated and truncated (the goal reached on the time limit's last step) "
                   "bootstrapped: s' is terminal, so the target is r alone; test t.terminated, whatever t.truncated")


@check(exercise="sarsa_update", points=2, visibility="hidden",
       message="Your update differs from Q(s,a) += alpha * (r + gamma * Q(s',a') - Q(s,a)) on random "
               "transitions, or changes entries other than Q[s, a].")
def test_matches_reference_on_random_transitions(submission, reference):
    for Q, t, a2, alpha, gamma in random_cases(200, seed=2):
        mine, ref = Q.copy(), Q.copy()
        delta = _update(submission, mine, t, a2, alpha, gamma)
        ref_delta = reference.sarsa_update(ref, t, a2, alpha, gamma)
        np.testing.assert_allclose(mine, ref, atol=1e-9)
        assert abs(delta - ref_delta) < 1e-9


@check(exercise="sarsa_update", points=3, visibility="hidden", timeout=20, after_others=True,
       message="Inside the course's training loop (CliffWalking, alpha = 0.5, epsilon = 0.1, 500 "
               "episodes), SARSA should learn a path to the goal that keeps away from the cliff edge "
               "(greedy return -15 or -17, not -13) for most seeds.")
def test_learns_safe_cliff_path(submission, reference):
    won = lambda g: -17 <= g < -13  # noqa: E731
    returns = cliff_greedy_returns(submission.sarsa_update, reference.epsilon_greedy, sarsa=True, won=won)
    wins = sum(map(won, returns))
    assert wins >= 3, f"safe path on {wins} of the {len(returns)} seeds run (3 of 5 needed)"
