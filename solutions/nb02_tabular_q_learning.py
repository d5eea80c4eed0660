"""Notebook 02 -- tabular Q-learning and SARSA: reference solutions."""

import numpy as np

from course.tabular import Transition


def epsilon_greedy(q_values: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """Pick an action epsilon-greedily.

    With probability ``epsilon`` return an action drawn uniformly from all A
    actions (the greedy one included); otherwise return a greedy action,
    argmax_a q_values[a], breaking ties uniformly at random (with a Q-table
    initialised to zeros, always taking the first maximum would never explore
    the other actions of an unvisited state).

    Draw every random number from ``rng`` (never from np.random directly), so
    that a seeded run is reproducible.

    Args:
        q_values: (A,) float, Q(s, .) for the current state.
        epsilon: exploration probability in [0, 1].
        rng: the random generator to use.

    Returns:
        action: an int in [0, A).
    """
    if rng.random() < epsilon:
        return int(rng.integers(len(q_values)))
    best = np.flatnonzero(q_values == np.max(q_values))  # every greedy action
    return int(rng.choice(best))


def q_learning_update(Q: np.ndarray, t: Transition, alpha: float, gamma: float) -> float:
    """One Q-learning update of Q[s, a], in place; returns the TD error.

        delta = r + gamma * max_a' Q(s', a') - Q(s, a)      (no bootstrap if s' is terminal)
        Q(s, a) <- Q(s, a) + alpha * delta

    Only ``t.terminated`` means the future is worth zero. If the episode was
    ``truncated`` (a time limit), s' still has a value: bootstrap from it.

    Args:
        Q: (S, A) float64 action values, changed in place (only entry [s, a]).
        t: the transition (state, action, reward, next_state, terminated, truncated).
        alpha: step size in (0, 1].
        gamma: discount factor in [0, 1].

    Returns:
        delta: the TD error (a float), computed before the update.
    """
    bootstrap = 0.0 if t.terminated else np.max(Q[t.next_state])
    delta = t.reward + gamma * bootstrap - Q[t.state, t.action]
    Q[t.state, t.action] += alpha * delta
    return float(delta)


def sarsa_update(Q: np.ndarray, t: Transition, next_action: int, alpha: float, gamma: float) -> float:
    """One SARSA update of Q[s, a], in place; returns the TD error.

        delta = r + gamma * Q(s', a') - Q(s, a)      (no bootstrap if s' is terminal)
        Q(s, a) <- Q(s, a) + alpha * delta

    where a' = ``next_action`` is the action the behaviour policy actually
    takes in s' (that is what makes SARSA on-policy). As in Q-learning, only
    ``t.terminated`` stops the bootstrap; a truncated episode still bootstraps.

    Args:
        Q: (S, A) float64 action values, changed in place (only entry [s, a]).
        t: the transition (state, action, reward, next_state, terminated, truncated).
        next_action: a', the action chosen in s'.
        alpha: step size in (0, 1].
        gamma: discount factor in [0, 1].

    Returns:
        delta: the TD error (a float), computed before the update.
    """
    bootstrap = 0.0 if t.terminated else Q[t.next_state, next_action]
    delta = t.reward + gamma * bootstrap - Q[t.state, t.action]
    Q[t.state, t.action] += alpha * delta
    return float(delta)
