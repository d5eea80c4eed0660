"""Test MDPs with answers that are known exactly (public: ships with the checks)."""

import gymnasium as gym
import numpy as np

from course.mdp import TabularMDP, from_toy_text, random_mdp


def exact_policy_value(mdp: TabularMDP, policy: np.ndarray) -> np.ndarray:
    """Solve V = r_pi + gamma P_pi V on the non-terminal states, V = 0 on the terminal ones."""
    live = ~mdp.terminal
    r_pi = np.sum(policy * mdp.R, axis=1)  # (S,)
    P_pi = np.einsum("sa,sat->st", policy, mdp.P)  # (S, S)
    A = np.eye(live.sum()) - mdp.gamma * P_pi[np.ix_(live, live)]
    V = np.zeros(mdp.n_states)
    V[live] = np.linalg.solve(A, r_pi[live])
    return V


def labyrinth_optimal_value(world) -> np.ndarray:
    """V* of a deterministic maze in closed form: goal_reward * gamma ** (moves to the goal)."""
    goal = next(s for s, (r, c) in enumerate(world.cells) if world.layout[r][c] == "G")
    dist = {goal: 0}
    frontier = [goal]
    while frontier:  # breadth-first search backwards from the goal
        nxt = []
        for s2 in frontier:
            for s in range(len(world.cells)):
                if s not in dist and np.any(world.mdp.P[s, :, s2] == 1.0):
                    dist[s] = dist[s2] + 1
                    nxt.append(s)
        frontier = nxt
    V = np.zeros(world.mdp.n_states)
    for s, d in dist.items():
        V[s] = world.mdp.R.max() * world.mdp.gamma ** d
    return V


def random_policy(n_states: int, n_actions: int, seed: int) -> np.ndarray:
    pi = np.random.default_rng(seed).random((n_states, n_actions))
    return pi / pi.sum(axis=1, keepdims=True)


def two_state_mdp(gamma: float = 0.5) -> TabularMDP:
    """State 0: action 0 pays 1 and stays, action 1 pays 0 and moves to terminal state 1."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1.0
    P[0, 1, 1] = 1.0
    P[1, :, 1] = 1.0
    R = np.array([[1.0, 0.0], [5.0, 5.0]])  # the terminal row's reward must never count
    return TabularMDP(P, R, gamma, np.array([False, True]))


def seeded_random_mdps(n_terminal: int = 0):
    """Five random MDPs of different sizes and discounts."""
    sizes = [(6, 2, 0.9), (10, 3, 0.5), (15, 4, 0.95), (8, 5, 0.0), (12, 2, 0.99)]
    return [random_mdp(S, A, gamma, n_terminal=n_terminal, seed=100 + i) for i, (S, A, gamma) in enumerate(sizes)]


def frozen_lake(gamma: float = 0.95) -> TabularMDP:
    return from_toy_text(gym.make("FrozenLake-v1"), gamma)
