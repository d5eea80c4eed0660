"""Checks for notebook 09, A2C and GAE (rollouts and networks: cases.py)."""

EXERCISES = ("n_step_advantages", "gae_advantages", "a2c_loss")

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# Advantages and returns are constants for the losses: their no-gradient checks are of the equation.
# Properties: the learning runs.
# The float32 dtype the docstrings state is a property too (grader.suites.common.check_float32).
EQUATION_CHECKS = {
    "n_step_advantages": ("test_hand_computed", "test_stops_at_episode_ends", "test_matches_reference_on_cartpole",
                          "test_one_step_is_the_td_error"),
    "gae_advantages": ("test_hand_computed", "test_truncated_step_bootstraps", "test_stops_at_episode_boundaries",
                       "test_matches_reference_on_cartpole", "test_matches_reference_on_pendulum", "test_lambda_limits",
                       "test_no_gradient"),
    "a2c_loss": ("test_hand_computed", "test_entropy_sign", "test_no_gradient_through_advantages_and_returns",
                 "test_matches_reference_on_cartpole", "test_matches_reference_on_pendulum"),
}
