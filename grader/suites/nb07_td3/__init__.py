"""Checks for notebook 07, TD3 (batches and networks: grader.suites.continuous)."""

EXERCISES = ("td3_target", "twin_critic_loss", "update_actor_now")

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# The target is a constant (its no-gradient check is of the equation). Properties: the critics evaluated
# at the stored transitions with no side effects, the learning runs.
# The float32 dtype the docstrings state is a property too (grader.suites.common.check_float32).
EQUATION_CHECKS = {
    "td3_target": ("test_hand_computed", "test_shape_and_no_gradient", "test_matches_reference_on_pendulum",
                   "test_matches_reference_on_halfcheetah", "test_smoothing_noise_clipped_per_dimension",
                   "test_target_action_clipped_to_the_box_per_dimension", "test_min_of_the_twin_critics",
                   "test_target_networks_at_next_state", "test_terminated_vs_truncated"),
    "twin_critic_loss": ("test_hand_computed", "test_matches_reference_on_halfcheetah", "test_both_critics_regress_on_y"),
    "update_actor_now": ("test_delay_two", "test_multiples_of_the_delay", "test_delay_one_is_every_update"),
}
