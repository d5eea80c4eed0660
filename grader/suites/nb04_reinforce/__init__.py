"""Checks for notebook 04, REINFORCE (episode batches, networks and learning runs: cases.py)."""

EXERCISES = ("reward_to_go", "reinforce_loss", "normalized_advantages")

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# What carries a gradient and what stays fixed belongs to the equation (returns, weights and advantages
# are constants). Properties: eps used and a constant batch kept finite, the learning runs.
# The float32 dtype the docstrings state is a property too (grader.suites.common.check_float32).
EQUATION_CHECKS = {
    "reward_to_go": ("test_hand_computed", "test_stops_at_episode_boundaries", "test_truncated_step_bootstraps",
                     "test_matches_reference_on_cartpole", "test_matches_reference_on_pendulum", "test_edge_cases",
                     "test_no_gradient"),
    "reinforce_loss": ("test_hand_computed", "test_sign", "test_mean_not_sum", "test_no_gradient_through_weights",
                       "test_gradient_is_the_estimator_on_cartpole", "test_gradient_is_the_estimator_on_pendulum"),
    "normalized_advantages": ("test_hand_computed", "test_baseline_is_subtracted", "test_no_gradient_into_the_baseline",
                              "test_matches_on_cartpole"),
}
