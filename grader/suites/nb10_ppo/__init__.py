"""Checks for notebook 10, PPO and the clipped surrogate (rollouts, ratios and learning runs: cases.py)."""

EXERCISES = ("probability_ratio", "clipped_surrogate_loss", "ppo_diagnostics")

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# The ratio carries a gradient from the new log-probabilities only, the advantages are constants for the
# loss, and the diagnostics carry no graph: those gradient checks are of the equation. Properties: the
# float32 dtype the docstrings state, the ratio computed in log space, exactly 1 for an unchanged policy,
# nothing clipped with eps = inf, the learning runs.
EQUATION_CHECKS = {
    "probability_ratio": ("test_hand_computed", "test_gradient_from_the_new_log_probs_only", "test_cartpole_rollout",
                          "test_pendulum_rollout", "test_halfcheetah_rollout"),
    "clipped_surrogate_loss": ("test_hand_computed", "test_sign_for_descent", "test_gradient_zero_only_where_clip_binds",
                               "test_matches_reference_on_cartpole", "test_clips_the_ratio_not_the_advantage",
                               "test_matches_reference_on_halfcheetah", "test_no_gradient_through_advantages",
                               "test_infinite_eps_is_unclipped"),
    "ppo_diagnostics": ("test_hand_computed", "test_matches_reference_on_rollouts", "test_direction", "test_no_graph"),
}
