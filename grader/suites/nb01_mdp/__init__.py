"""Checks for notebook 01, Markov decision processes."""

EXERCISES = ("policy_evaluation", "bellman_optimality_backup", "greedy_policy")

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# Properties: inputs left unchanged, the backup's contraction (a wrong backup -- a mean over actions --
# contracts too), ties to the lowest index.
EQUATION_CHECKS = {
    "policy_evaluation": ("test_hand_computed_two_state", "test_hand_computed_stochastic_policy",
                          "test_labyrinth_shortest_path_policy", "test_matches_exact_solution_on_random_mdps",
                          "test_terminal_states", "test_frozen_lake_uniform_policy"),
    "bellman_optimality_backup": ("test_hand_computed_backup", "test_labyrinth_value_table",
                                  "test_matches_definition_on_random_mdps", "test_terminal_states",
                                  "test_value_iteration_frozen_lake"),
    "greedy_policy": ("test_hand_computed", "test_reward_counts", "test_labyrinth_shortest_paths",
                      "test_optimal_on_random_mdps", "test_optimal_on_frozen_lake"),
}
