"""Checks for notebook 02, tabular Q-learning and SARSA."""

EXERCISES = ("epsilon_greedy", "q_learning_update", "sarsa_update")
