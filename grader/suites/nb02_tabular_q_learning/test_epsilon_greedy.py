"""Checks for ``epsilon_greedy(q_values, epsilon, rng) -> action``.

Frequencies are tested statistically with fixed seeds: N = 20_000 draws, and a
tolerance of 5 standard deviations of a binomial frequency (about 0.013 at
p = 0.5), so a correct answer fails with probability < 1e-6 whatever the seed.
"""

import numpy as np

from grader.checks import Hint, calls, check

N = 20_000


def _draw(submission, q, epsilon, seed, n=N):
    rng = np.random.default_rng(seed)
    q = np.asarray(q, dtype=float)
    actions = _actions(submission, q, epsilon, rng, n)
    return np.bincount(actions, minlength=len(q)) / n


def _actions(submission, q, epsilon, rng, n: int) -> list[int]:
    """``n`` actions drawn one call at a time from the same rng (each call on a fresh copy of q)."""
    out = calls(submission.epsilon_greedy, [(q.copy(), epsilon, rng) for _ in range(n)])
    for a in out:
        if not isinstance(a, (int, np.integer)) or not 0 <= a < len(q):
            raise Hint(f"returned {a!r}; expected an int action index in [0, {len(q)})")
    return [int(a) for a in out]


def _close(freq, expected):
    sigma = np.sqrt(np.asarray(expected) * (1 - np.asarray(expected)) / N)
    return np.all(np.abs(freq - expected) <= 5 * sigma + 1e-12)


@check(exercise="epsilon_greedy", points=1, visibility="public",
       message="With epsilon = 0 the action must always be the greedy one, argmax_a Q(s, a).")
def test_greedy_when_epsilon_zero(submission):
    freq = _draw(submission, [0.0, 2.0, 1.0], 0.0, seed=0, n=200)
    assert freq[1] == 1.0


@check(exercise="epsilon_greedy", points=1, visibility="public",
       message="With epsilon = 1 every action must be equally likely.")
def test_uniform_when_epsilon_one(submission):
    assert _close(_draw(submission, [5.0, 0.0, 0.0, 0.0], 1.0, seed=1), [0.25] * 4)


@check(exercise="epsilon_greedy", points=2, visibility="hidden",
       message="With epsilon = 0.2 and 4 actions the greedy action should be chosen with probability "
               "1 - 0.2 + 0.2/4 = 0.85 and each other action with 0.05: the random choice is uniform "
               "over ALL actions, the greedy one included.")
def test_frequencies(submission):
    assert _close(_draw(submission, [0.0, 0.0, 3.0, 1.0], 0.2, seed=2), [0.05, 0.05, 0.85, 0.05])


@check(exercise="epsilon_greedy", points=2, visibility="hidden",
       message="Ties between greedy actions must be broken uniformly at random. With a Q-table "
               "initialised to zeros, always taking the first maximum (plain np.argmax) makes the agent "
               "repeat action 0 in every new state.")
def test_ties_broken_at_random(submission):
    assert _close(_draw(submission, [1.0, 1.0, 0.0, 0.0], 0.0, seed=3), [0.5, 0.5, 0.0, 0.0])


@check(exercise="epsilon_greedy", points=1, visibility="hidden",
       message="Draw all randomness from the rng argument (rng.random(), rng.integers(), rng.choice()), "
               "never from np.random or the random module: the same seed must give the same actions (this "
               "check counts once those actions are epsilon-greedy).")
def test_uses_the_given_rng(submission):
    q = np.array([1.0, 1.0, 0.5, 0.0])
    runs = [_actions(submission, q, 0.5, rng, 200) for rng in (np.random.default_rng(7), np.random.default_rng(7))]
    assert runs[0] == runs[1]
    # the same actions from the same seed count only if they are epsilon-greedy: with epsilon = 0.5 each action
    # is explored 12.5% of the time, and the two greedy ones take 75% of the choices (5 standard deviations: 0.6-0.9)
    counts = np.bincount(runs[0], minlength=len(q))
    if counts.min() == 0 or not 0.6 <= (counts[0] + counts[1]) / len(runs[0]) <= 0.9:
        raise Hint(f"with Q = [1, 1, 0.5, 0] and epsilon = 0.5 your 200 choices picked actions 0, 1, 2, 3 "
                   f"{counts.tolist()} times: not epsilon-greedy (the rng is judged once the choice itself is right)")
