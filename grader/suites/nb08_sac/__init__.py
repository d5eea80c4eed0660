"""Checks for notebook 08, SAC (policies and learning runs: cases.py; transitions and networks: grader.suites.continuous)."""

EXERCISES = ("squashed_gaussian_sample", "soft_target", "sac_actor_loss", "temperature_loss")

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# What carries a gradient belongs to the equation: the reparameterised sample, the actor's loss through
# both the action and log pi, alpha and log pi detached where they are constants, the target a constant.
# Properties: stability where tanh saturates, the learning runs.
# The float32 dtype the docstrings state is a property too (grader.suites.common.check_float32).
EQUATION_CHECKS = {
    "squashed_gaussian_sample": ("test_hand_computed", "test_density_integrates_to_one", "test_sum_over_dimensions",
                                 "test_reparameterised", "test_matches_torch_on_pendulum",
                                 "test_matches_torch_on_halfcheetah", "test_asymmetric_box_per_dimension"),
    "soft_target": ("test_hand_computed", "test_shape_and_no_gradient", "test_matches_reference_on_pendulum",
                    "test_matches_reference_on_halfcheetah", "test_min_of_the_twin_critics",
                    "test_entropy_term_sign_and_scale", "test_critics_at_next_state_and_sampled_action",
                    "test_terminated_vs_truncated"),
    "sac_actor_loss": ("test_hand_computed", "test_gradient_reaches_the_actor", "test_matches_reference_on_halfcheetah",
                       "test_min_of_the_twin_critics", "test_alpha_detached", "test_uses_the_sampled_action"),
    "temperature_loss": ("test_gradient_sign", "test_does_not_move_the_policy", "test_gradient_on_real_samples",
                         "test_zero_gradient_at_the_target"),
}
