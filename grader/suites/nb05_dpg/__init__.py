"""Checks for notebook 05, the deterministic policy gradient (problems and helpers: problems.py)."""

EXERCISES = ("dpg_gradient", "gaussian_pg_estimate")

# The arguments an exercise may change in place (anything else a call changes spoils that check):
# the stochastic estimate draws its actions from the generator.
MAY_MODIFY = {"gaussian_pg_estimate": ("generator",)}
