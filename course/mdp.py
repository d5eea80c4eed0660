"""Finite Markov chains and MDPs as arrays.

An MDP is the tuple <S, A, P, R, gamma> (seed 004) plus a terminal-state mask.
Everything is a NumPy array so that dynamic programming is a few lines of
vectorised algebra:

============  ================  =====================================================
field         shape / dtype     meaning
============  ================  =====================================================
``P``         (S, A, S) float   ``P[s, a, s2]`` = Pr(S_{t+1} = s2 | S_t = s, A_t = a)
``R``         (S, A) float      expected reward of taking ``a`` in ``s``:
                                R(s, a) = sum_{r, s2} r p(s2, r | s, a)  (seed 000)
``gamma``     float             discount factor in [0, 1]
``terminal``  (S,) bool         states where the episode has ended
============  ================  =====================================================

Terminal states: once the episode is over nothing more happens, so by
definition ``V(s) = 0`` for a terminal ``s``. Their rows of ``P`` and ``R`` carry
no meaning, and a correct algorithm never reads them (the graders' random MDPs
fill them with noise to make sure). This is the tabular twin of Gymnasium's
``terminated`` flag: bootstrap from a next state only if it is not terminal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class TabularMDP:
    """A finite MDP; see the module docstring for the array contract."""

    P: np.ndarray  # (S, A, S) float64, rows sum to 1
    R: np.ndarray  # (S, A) float64
    gamma: float
    terminal: np.ndarray  # (S,) bool
    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        S, A, S2 = self.P.shape
        if S != S2:
            raise ValueError(f"P must have shape (S, A, S), got {self.P.shape}")
        if self.R.shape != (S, A):
            raise ValueError(f"R must have shape (S, A) = {(S, A)}, got {self.R.shape}")
        if self.terminal.shape != (S,) or self.terminal.dtype != bool:
            raise ValueError(f"terminal must be a bool array of shape ({S},)")
        if not np.allclose(self.P.sum(axis=2), 1.0):
            raise ValueError("every row P[s, a, :] must sum to 1")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")

    @property
    def n_states(self) -> int:
        return self.P.shape[0]

    @property
    def n_actions(self) -> int:
        return self.P.shape[1]

    def with_gamma(self, gamma: float) -> "TabularMDP":
        """The same dynamics with another discount factor."""
        return TabularMDP(self.P, self.R, gamma, self.terminal, self.state_names, self.action_names)


def deterministic_policy(actions: np.ndarray, n_actions: int) -> np.ndarray:
    """One-hot policy matrix (S, A) from one action per state (S,) int."""
    actions = np.asarray(actions, dtype=np.int64)
    pi = np.zeros((actions.shape[0], n_actions))
    pi[np.arange(actions.shape[0]), actions] = 1.0
    return pi


def uniform_policy(mdp: TabularMDP) -> np.ndarray:
    """The uniformly random policy, (S, A) with every entry 1/A."""
    return np.full((mdp.n_states, mdp.n_actions), 1.0 / mdp.n_actions)


def random_mdp(n_states: int, n_actions: int, gamma: float = 0.9, *, n_terminal: int = 0,
               seed: int = 0) -> TabularMDP:
    """A random dense MDP, for tests with exactly computable answers.

    The last ``n_terminal`` states are terminal; their rows of P and R are
    deliberately left random (see the module docstring).
    """
    rng = np.random.default_rng(seed)
    P = rng.random((n_states, n_actions, n_states)) ** 3  # (S, A, S), skewed so actions differ
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(size=(n_states, n_actions))
    terminal = np.zeros(n_states, dtype=bool)
    if n_terminal:
        terminal[-n_terminal:] = True
    return TabularMDP(P, R, gamma, terminal)


def from_toy_text(env, gamma: float) -> TabularMDP:
    """Read the transition table of a Gymnasium toy-text env (FrozenLake, Taxi, CliffWalking).

    These environments expose ``env.unwrapped.P[s][a]``, a list of
    ``(prob, next_state, reward, terminated)``. A state reached by a transition
    flagged ``terminated`` is marked terminal.
    """
    table = env.unwrapped.P
    S, A = len(table), len(table[0])
    P = np.zeros((S, A, S))
    R = np.zeros((S, A))
    terminal = np.zeros(S, dtype=bool)
    for s in range(S):
        for a in range(A):
            for prob, s2, reward, terminated in table[s][a]:
                P[s, a, int(s2)] += prob
                R[s, a] += prob * reward
                terminal[int(s2)] |= bool(terminated)
    return TabularMDP(P, R, gamma, terminal)


@dataclass(frozen=True)
class MarkovChain:
    """A finite Markov chain: ``P[i, j]`` = Pr(X_{n+1} = j | X_n = i)."""

    P: np.ndarray  # (N, N) float64, rows sum to 1
    names: tuple[str, ...]

    def simulate(self, start: int, n_steps: int, seed: int = 0) -> np.ndarray:
        """A trajectory of ``n_steps + 1`` state indices starting at ``start``."""
        rng = np.random.default_rng(seed)
        states = np.empty(n_steps + 1, dtype=np.int64)
        states[0] = start
        for t in range(n_steps):
            states[t + 1] = rng.choice(len(self.names), p=self.P[states[t]])
        return states

    def stationary_distribution(self) -> np.ndarray:
        """The distribution mu with mu P = mu (left eigenvector for eigenvalue 1)."""
        eigvals, eigvecs = np.linalg.eig(self.P.T)
        mu = np.real(eigvecs[:, np.argmin(np.abs(eigvals - 1.0))])
        return mu / mu.sum()


def weather_chain() -> MarkovChain:
    """The weather chain of seed 002: staying is likelier than changing, and
    Sunny never turns straight to Raining. The probabilities are ours (the
    slide's figure did not survive extraction)."""
    P = np.array([[0.8, 0.2, 0.0],   # Sunny -> Sunny, Cloudy, Raining
                  [0.3, 0.4, 0.3],   # Cloudy
                  [0.1, 0.3, 0.6]])  # Raining
    return MarkovChain(P, ("Sunny", "Cloudy", "Raining"))


# ----------------------------------------------------------------------------- grid worlds

ACTIONS = ("up", "right", "down", "left")
_MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))  # (drow, dcol) per action, same order as ACTIONS

# Seed 002's labyrinth: '#' is a wall, 'G' the goal. With gamma = 0.9 its value
# table reads 43 48 | 90 100 / 48 53 | 81 / 53 59 66 73.
LABYRINTH = ("..#.G",
             "..#.#",
             "....#")


@dataclass(frozen=True)
class GridWorld:
    """A deterministic maze as a :class:`TabularMDP`, plus what is needed to draw it.

    Moves into a wall or off the grid leave the agent where it is. In the goal
    cell every action collects ``goal_reward`` and leads to an absorbing
    terminal "exit" state (the last state index), so ``V(goal) = goal_reward``
    and a cell d moves away is worth ``gamma**d * goal_reward``.
    """

    layout: tuple[str, ...]
    mdp: TabularMDP
    cells: tuple[tuple[int, int], ...] = field(repr=False)  # state index -> (row, col)

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.layout), len(self.layout[0])

    def to_grid(self, values: np.ndarray) -> np.ndarray:
        """Scatter per-state values (S,) into the grid (rows, cols); walls are NaN."""
        grid = np.full(self.shape, np.nan)
        for s, (r, c) in enumerate(self.cells):
            grid[r, c] = values[s]
        return grid


def grid_world(layout: tuple[str, ...] = LABYRINTH, gamma: float = 0.9,
               goal_reward: float = 100.0) -> GridWorld:
    """Build the MDP of a maze drawn as strings ('.' free, '#' wall, 'G' goal)."""
    cells = tuple((r, c) for r, row in enumerate(layout) for c, ch in enumerate(row) if ch != "#")
    index = {cell: s for s, cell in enumerate(cells)}
    S, A = len(cells) + 1, len(ACTIONS)
    exit_state = S - 1
    P = np.zeros((S, A, S))
    R = np.zeros((S, A))
    for s, (r, c) in enumerate(cells):
        for a, (dr, dc) in enumerate(_MOVES):
            if layout[r][c] == "G":
                P[s, a, exit_state] = 1.0
                R[s, a] = goal_reward
                continue
            target = (r + dr, c + dc)
            P[s, a, index.get(target, s)] = 1.0
    P[exit_state, :, exit_state] = 1.0
    terminal = np.zeros(S, dtype=bool)
    terminal[exit_state] = True
    names = tuple(f"({r},{c})" for r, c in cells) + ("exit",)
    return GridWorld(layout, TabularMDP(P, R, gamma, terminal, names, ACTIONS), cells)
