"""Hand-made and random transitions for the update checks (public: ships with the checks)."""

import numpy as np

from course.tabular import Transition
from grader.checks import Hint


def as_td_error(delta) -> float:
    """The value an update returned, which must be one number: the TD error."""
    if not isinstance(delta, (float, int, np.floating, np.integer)) or np.ndim(delta) != 0:
        raise Hint(f"returned {type(delta).__name__}; expected the TD error as one float")
    return float(delta)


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
