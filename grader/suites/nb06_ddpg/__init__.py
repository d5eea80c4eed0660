"""Checks for notebook 06, DDPG (batches, networks and learning runs: grader.suites.continuous)."""

EXERCISES = ("ou_noise_step", "soft_update", "ddpg_critic_target", "ddpg_actor_loss")

# The arguments an exercise may change in place (anything else a call changes spoils that check):
# the OU step draws from the rng; the soft update moves the target network.
MAY_MODIFY = {"ou_noise_step": ("rng",), "soft_update": ("target",)}

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# The critic's target is a constant (its no-gradient check is of the equation); the actor's loss must send
# its gradient into the actor. Properties: x left unchanged, one draw per dimension from the rng, the online
# network untouched, the target moved in place and off the graph, no backward() or step, the learning run.
# The float32 dtype the docstrings state is a property too (grader.suites.common.check_float32).
EQUATION_CHECKS = {
    "ou_noise_step": ("test_mean_reversion_without_noise", "test_noise_scale_is_sigma_sqrt_dt",
                      "test_one_step_mean_and_variance"),
    "soft_update": ("test_hand_computed", "test_polyak_average_on_course_networks"),
    "ddpg_critic_target": ("test_hand_computed", "test_shape_and_no_gradient", "test_matches_reference_on_pendulum",
                           "test_matches_reference_on_halfcheetah", "test_target_networks_at_next_state",
                           "test_terminated_vs_truncated"),
    "ddpg_actor_loss": ("test_hand_computed", "test_value_and_actor_gradient_match_reference",
                        "test_gradient_flows_through_the_actor"),
}
