"""Checks for notebook 02, tabular Q-learning and SARSA."""

EXERCISES = ("epsilon_greedy", "q_learning_update", "sarsa_update")

# The arguments an exercise may change in place (anything else a call changes spoils that check):
# the update rules write Q[s, a]; epsilon-greedy draws from the rng.
MAY_MODIFY = {"epsilon_greedy": ("rng",), "q_learning_update": ("Q",), "sarsa_update": ("Q",)}
