"""Checks for notebook 01, Markov decision processes."""

EXERCISES = ("policy_evaluation", "bellman_optimality_backup", "greedy_policy")
