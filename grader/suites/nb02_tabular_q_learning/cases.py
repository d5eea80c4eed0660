"""Hand-made and random transitions for the update checks (public: ships with the checks)."""

import numpy as np

from course.envs import make_env
from course.tabular import TDConfig, Transition, greedy_return, run_td_control
from grader.checks import Hint


def cliff_greedy_returns(update, act, *, sarsa: bool, won, n_seeds: int = 5, need: int = 3) -> list[float]:
    """Greedy return on CliffWalking after 500 training episodes (Sutton & Barto's
    Example 6.6 set-up: alpha 0.5, epsilon 0.1), one per seed, seed after seed until ``need`` of
    ``n_seeds`` runs satisfy ``won(return)`` or can no longer."""
    returns: list[float] = []
    for seed in range(n_seeds):
        env = make_env("CliffWalking-v1", seed=seed, max_episode_steps=200)
        result = run_td_control(env, update, act, TDConfig(n_episodes=500), sarsa=sarsa, seed=seed,
                                show_progress=False)
        returns.append(greedy_return(env, result.Q))
        wins = sum(map(won, returns))
        if wins >= need or wins + n_seeds - len(returns) < need:
            break
    return returns


def as_td_error(delta) -> float:
    """The value an update returned, which must be one number: the TD error."""
    if not isinstance(delta, (float, int, np.floating, np.integer)) or np.ndim(delta) != 0:
        raise Hint(f"returned {type(delta).__name__}; expected the TD error as one float")
    return float(delta)


def as_finite_td_error(delta) -> float:
    """:func:`as_td_error`, which must also be a finite number."""
    delta = as_td_error(delta)
    if not np.isfinite(delta):
        raise Hint(f"returned {delta}; expected the TD error as a finite float")
    return delta


def small_table() -> np.ndarray:
    """A 3-state, 2-action table: Q[1] = [1, 3], everything else 0."""
    Q = np.zeros((3, 2))
    Q[1] = [1.0, 3.0]
    return Q


def random_cases(n: int, seed: int):
    """(Q, transition, next_action, alpha, gamma) tuples with every flag combination."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        S, A = rng.integers(2, 8), rng.integers(2, 5)
        Q = rng.normal(size=(S, A))
        terminated = bool(i % 3 == 0)
        truncated = bool(i % 4 == 1)
        t = Transition(int(rng.integers(S)), int(rng.integers(A)), float(rng.normal()), int(rng.integers(S)),
                       terminated, truncated)
        yield Q, t, int(rng.integers(A)), float(rng.uniform(0.05, 1.0)), float(rng.uniform(0.0, 1.0))
