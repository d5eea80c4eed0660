"""Dynamic-programming loops whose inner steps are the student's functions.

The loops own the bookkeeping (stopping rule, history for plots and widgets);
the algorithmic core is passed in:

==========================  ==============================================  =================
hole                        signature                                       notebook exercise
==========================  ==============================================  =================
``backup``                  ``(mdp, V (S,)) -> V_new (S,)``                 Bellman optimality backup
``evaluate``                ``(mdp, policy (S, A), tol) -> V (S,)``         policy evaluation
``improve``                 ``(mdp, V (S,)) -> actions (S,) int``           greedy policy
==========================  ==============================================  =================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from course.mdp import TabularMDP, deterministic_policy, uniform_policy

Backup = Callable[[TabularMDP, np.ndarray], np.ndarray]
Evaluate = Callable[[TabularMDP, np.ndarray, float], np.ndarray]
Improve = Callable[[TabularMDP, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class ValueIterationResult:
    V: np.ndarray  # (S,) the last iterate
    history: np.ndarray  # (n_iter + 1, S), history[0] is the initial V
    deltas: np.ndarray  # (n_iter,) sup-norm change per sweep, ||V_{k+1} - V_k||_inf
    converged: bool


def value_iteration(backup: Backup, mdp: TabularMDP, tol: float = 1e-8, max_iter: int = 10_000,
                    V0: np.ndarray | None = None) -> ValueIterationResult:
    """Apply ``backup`` until the sup-norm change falls below ``tol``.

    Because the optimality backup is a gamma-contraction, the error to V* after
    a sweep that changed V by ``delta`` is at most ``gamma * delta / (1 - gamma)``.
    """
    V = np.zeros(mdp.n_states) if V0 is None else np.asarray(V0, dtype=np.float64).copy()
    history, deltas = [V], []
    for _ in range(max_iter):
        V_new = np.asarray(backup(mdp, V), dtype=np.float64)
        if V_new.shape != V.shape:
            raise ValueError(f"backup returned shape {V_new.shape}, expected {V.shape}")
        deltas.append(float(np.max(np.abs(V_new - V))))
        history.append(V_new)
        V = V_new
        if deltas[-1] < tol:
            break
    converged = bool(deltas) and deltas[-1] < tol
    return ValueIterationResult(V, np.stack(history), np.array(deltas), converged)


@dataclass(frozen=True)
class PolicyIterationResult:
    policy: np.ndarray  # (S,) int, the final greedy actions
    V: np.ndarray  # (S,) value of that policy
    n_iter: int  # number of improvement steps
    values: tuple[np.ndarray, ...]  # V of each evaluated policy, in order


def policy_iteration(evaluate: Evaluate, improve: Improve, mdp: TabularMDP, tol: float = 1e-10,
                     max_iter: int = 100) -> PolicyIterationResult:
    """Alternate evaluation and greedy improvement until the policy is stable.

    Starts from the uniform random policy. The stopping rule compares values,
    not actions, so that ties between equally good actions cannot make it cycle.
    """
    pi = uniform_policy(mdp)
    values = []
    actions = None
    for k in range(1, max_iter + 1):
        V = np.asarray(evaluate(mdp, pi, tol), dtype=np.float64)
        values.append(V)
        actions = np.asarray(improve(mdp, V), dtype=np.int64)
        if len(values) > 1 and np.max(np.abs(values[-1] - values[-2])) < 1e-9:
            return PolicyIterationResult(actions, V, k, tuple(values))
        pi = deterministic_policy(actions, mdp.n_actions)
    return PolicyIterationResult(actions, values[-1], max_iter, tuple(values))
