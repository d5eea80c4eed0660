"""Checks for notebook 05, the deterministic policy gradient (problems and helpers: cases.py)."""

EXERCISES = ("dpg_gradient", "gaussian_pg_estimate")

# The arguments an exercise may change in place (anything else a call changes spoils that check):
# the stochastic estimate draws its actions from the generator.
MAY_MODIFY = {"gaussian_pg_estimate": ("generator",)}

# Partial credit (grader/judging/runner.py: partial_credit): the checks that test each exercise's equation.
# Every other check tests a property around it and counts only once these all pass; while one of
# these fails, the exercise keeps at most half of its points.
# An estimator's equation is its distribution: its mean, a spread that falls with n_actions (the exact
# DPG returned in its place has the right mean and no spread) and grows as sigma shrinks (the pathwise
# gradient's shrinks); a returned gradient carries no graph. Properties: no .grad left on any parameter,
# the generator used.
EQUATION_CHECKS = {
    "dpg_gradient": ("test_hand_computed", "test_lqr_two_actions", "test_returns_no_graph",
                     "test_lqr_against_finite_differences_of_j", "test_networks_against_finite_differences"),
    "gaussian_pg_estimate": ("test_mean_matches_the_exact_gradient", "test_mean_on_hidden_lqrs",
                             "test_networks_against_the_reference", "test_uses_n_actions",
                             "test_score_function_spread", "test_returns_no_graph"),
}
