"""Checks for notebook 03, deep Q-networks (DQN, Double DQN, prioritized replay)."""

EXERCISES = ("linear_epsilon", "dqn_target", "double_dqn_target", "dqn_loss", "prioritized_sampling")

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# A target is a constant for the loss: its no-gradient check belongs to its equation. Properties: epsilon
# monotone and bounded, probabilities normalised and blind to the TD error's sign, the learning run.
# The float32 dtype the docstrings state is a property too (grader.suites.common.check_float32).
EQUATION_CHECKS = {
    "linear_epsilon": ("test_endpoints", "test_midpoint", "test_stays_at_eps_end", "test_flat_after_decay",
                       "test_matches_reference"),
    "dqn_target": ("test_hand_computed", "test_no_gradient_into_target_net", "test_terminated_vs_truncated",
                   "test_matches_reference_on_cartpole", "test_uses_only_target_net_and_next_states"),
    "double_dqn_target": ("test_hand_computed", "test_no_gradient_through_target", "test_select_online_evaluate_target",
                          "test_terminated_vs_truncated", "test_matches_reference_on_cartpole"),
    "dqn_loss": ("test_hand_computed", "test_scalar_and_gradient_reaches_q_net", "test_uses_value_of_action_taken",
                 "test_huber_not_mse", "test_matches_reference_value_and_gradient"),
    "prioritized_sampling": ("test_hand_computed", "test_eps_inside_the_power", "test_alpha_zero_uniform_beta_zero_ones",
                             "test_probabilities_match_reference", "test_weights_match_reference"),
}
