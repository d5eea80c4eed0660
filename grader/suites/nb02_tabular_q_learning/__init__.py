"""Checks for notebook 02, tabular Q-learning and SARSA."""

EXERCISES = ("epsilon_greedy", "q_learning_update", "sarsa_update")

# The arguments an exercise may change in place (anything else a call changes spoils that check):
# the update rules write Q[s, a]; epsilon-greedy draws from the rng.
MAY_MODIFY = {"epsilon_greedy": ("rng",), "q_learning_update": ("Q",), "sarsa_update": ("Q",)}

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# Properties: ties broken at random, the rng used, Q changed in place at one entry, the learning runs.
EQUATION_CHECKS = {
    "epsilon_greedy": ("test_greedy_when_epsilon_zero", "test_uniform_when_epsilon_one", "test_frequencies"),
    "q_learning_update": ("test_hand_computed", "test_terminated_does_not_bootstrap", "test_truncated_still_bootstraps",
                          "test_matches_reference_on_random_transitions"),
    "sarsa_update": ("test_hand_computed", "test_uses_next_action_not_max", "test_terminated_vs_truncated",
                     "test_matches_reference_on_random_transitions"),
}
