"""Notebook 01 -- Markov decision processes: reference solutions."""

import numpy as np

from course.mdp import TabularMDP


def policy_evaluation(mdp: TabularMDP, policy: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """Iterative policy evaluation: the value V^pi of a fixed policy.

    Repeat the Bellman expectation backup

        V(s) <- sum_a pi(a|s) [ R(s, a) + gamma * sum_s' P(s'|s, a) V(s') ]

    until no state changes by more than ``tol`` in a sweep. Terminal states
    have value 0: never use their rows of P and R, and never let value flow
    out of them.

    Args:
        mdp: the MDP; mdp.P (S, A, S), mdp.R (S, A), mdp.gamma, mdp.terminal (S,) bool.
        policy: (S, A) float, policy[s, a] = pi(a|s); each row sums to 1.
        tol: stop when max_s |V_new(s) - V(s)| < tol.

    Returns:
        V: (S,) float64, V[s] = V^pi(s); V[s] = 0 for terminal s.
    """
    live = ~mdp.terminal  # (S,)
    V = np.zeros(mdp.n_states)
    while True:
        Q = mdp.R + mdp.gamma * mdp.P @ V  # (S, A): P (S, A, S) @ V (S,)
        V_new = np.where(live, np.sum(policy * Q, axis=1), 0.0)  # (S,)
        if np.max(np.abs(V_new - V)) < tol:
            return V_new
        V = V_new


def bellman_optimality_backup(mdp: TabularMDP, V: np.ndarray) -> np.ndarray:
    """One sweep of the Bellman optimality operator T*.

        (T* V)(s) = max_a [ R(s, a) + gamma * sum_s' P(s'|s, a) V(s') ]

    and (T* V)(s) = 0 for terminal s. Do not modify ``V``; return a new array.

    Args:
        mdp: the MDP; mdp.P (S, A, S), mdp.R (S, A), mdp.gamma, mdp.terminal (S,) bool.
        V: (S,) float, the current value estimate.

    Returns:
        V_new: (S,) float64, the backed-up values.
    """
    V = np.where(mdp.terminal, 0.0, V)  # a terminal state is worth nothing, whatever V says
    Q = mdp.R + mdp.gamma * mdp.P @ V  # (S, A)
    return np.where(mdp.terminal, 0.0, Q.max(axis=1))


def greedy_policy(mdp: TabularMDP, V: np.ndarray) -> np.ndarray:
    """The policy that is greedy with respect to V, one action per state.

        pi(s) = argmax_a [ R(s, a) + gamma * sum_s' P(s'|s, a) V(s') ]

    Break ties by taking the lowest action index (what np.argmax does). In
    terminal states any action will do; return 0 there.

    Args:
        mdp: the MDP; mdp.P (S, A, S), mdp.R (S, A), mdp.gamma, mdp.terminal (S,) bool.
        V: (S,) float, a value function.

    Returns:
        actions: (S,) int64, actions[s] = pi(s).
    """
    V = np.where(mdp.terminal, 0.0, V)
    Q = mdp.R + mdp.gamma * mdp.P @ V  # (S, A)
    return np.where(mdp.terminal, 0, np.argmax(Q, axis=1)).astype(np.int64)
