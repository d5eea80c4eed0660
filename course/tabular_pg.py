"""Policy gradients on a tabular MDP, exactly and by sampling: the truth that notebook 04 measures
REINFORCE against.

A softmax policy with one parameter per state and action, ``pi(a | s) = exp(theta[s, a]) / sum_b
exp(theta[s, b])``, on a :class:`course.mdp.TabularMDP` whose episodes start in one state ``s_0``.
Its objective is ``J(theta) = V^pi(s_0)``, and everything about it is computable by linear algebra:

==============================  ==========================================================================
:func:`softmax_policy`           ``theta (S, A) -> pi (S, A)``
:func:`policy_values`            ``V^pi (S,)`` and ``Q^pi (S, A)`` by one linear solve (terminal V = 0)
:func:`discounted_visits`        ``d(s) = sum_t gamma^t Pr(S_t = s | s_0)`` (S,), one more linear solve
:func:`exact_gradient`           ``dJ/dtheta[s, a] = d(s) pi(a | s) (Q^pi(s, a) - V^pi(s))`` (S, A)
:func:`sample_episodes`          ``n`` episodes of ``pi`` from ``s_0``, vectorised, as ``(n, H)`` arrays
:func:`gradient_estimates`       one REINFORCE estimate per episode, for three choices of the weight
:func:`importance_weights`       products of ``pi_new / pi_old`` along episodes of ``pi_old`` (seed 003)
==============================  ==========================================================================

The exact gradient is the policy-gradient theorem for the discounted objective (Sutton et al. 2000,
Theorem 1): ``grad J = sum_s d(s) sum_a grad pi(a | s) Q^pi(s, a)``, and for the softmax
``d pi(a | s) / d theta[s, b] = pi(a | s) (1[a = b] - pi(b | s))``, which sums to the formula above.
The sampled estimates weight ``grad log pi(a_t | s_t) = onehot(s_t) (onehot(a_t) - pi(. | s_t))`` by
``gamma^t`` times a return: the ``gamma^t`` is what makes them unbiased for the *discounted* objective
(Thomas 2014, "Bias in natural actor-critic algorithms"; deep-RL code drops it, as notebook 04 says).

It also holds :func:`aliased_corridor`, seed 004's example of a deterministic policy that loops forever:
a corridor in which two cells look the same to the agent.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from course.mdp import ACTIONS, TabularMDP

# What this module answers (grader/authoring/release.py: it ships once notebook 01 is closed): policy_values is
# policy evaluation by a linear solve.
ANSWERS = {"01_mdp": ("policy_evaluation",)}

UP, RIGHT, DOWN, LEFT = range(4)  # course.mdp.ACTIONS' order


def softmax_policy(theta: np.ndarray) -> np.ndarray:
    """``theta (S, A) -> pi (S, A)``, each row a softmax (shifted by its max, for overflow)."""
    z = np.exp(theta - theta.max(axis=1, keepdims=True))
    return z / z.sum(axis=1, keepdims=True)


def _transition_matrix(mdp: TabularMDP, pi: np.ndarray) -> np.ndarray:
    """``P_pi[s, s2] = sum_a pi(a | s) P(s2 | s, a)``, with the rows and columns of terminal states zeroed:
    nothing follows a terminal state (course/mdp.py)."""
    P_pi = np.einsum("sa,sat->st", pi, mdp.P)  # (S, S)
    P_pi[mdp.terminal, :] = 0.0
    P_pi[:, mdp.terminal] = 0.0  # entering a terminal state: the episode ends, its value is 0
    return P_pi


def policy_values(mdp: TabularMDP, pi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``V^pi (S,)`` and ``Q^pi (S, A)`` exactly: ``(I - gamma P_pi) V = r_pi``, with ``V = 0`` on terminal
    states, then ``Q = R + gamma P V``. Needs ``gamma < 1`` or a policy that ends every episode."""
    r_pi = np.where(mdp.terminal, 0.0, (pi * mdp.R).sum(axis=1))  # (S,)
    V = np.linalg.solve(np.eye(mdp.n_states) - mdp.gamma * _transition_matrix(mdp, pi), r_pi)
    V[mdp.terminal] = 0.0
    Q = mdp.R + mdp.gamma * mdp.P @ V  # (S, A)
    Q[mdp.terminal] = 0.0
    return V, Q


def discounted_visits(mdp: TabularMDP, pi: np.ndarray, start: int) -> np.ndarray:
    """``d (S,)``: ``d(s) = sum_t gamma^t Pr(S_t = s | S_0 = start)`` over the non-terminal states (0 on
    terminal ones). The row ``start`` of ``(I - gamma P_pi)^-1``."""
    e = np.zeros(mdp.n_states)
    e[start] = 1.0
    return np.linalg.solve((np.eye(mdp.n_states) - mdp.gamma * _transition_matrix(mdp, pi)).T, e)


def objective(mdp: TabularMDP, theta: np.ndarray, start: int) -> float:
    """``J(theta) = V^pi(start)`` for the softmax policy of ``theta``."""
    return float(policy_values(mdp, softmax_policy(theta))[0][start])


def exact_gradient(mdp: TabularMDP, theta: np.ndarray, start: int) -> np.ndarray:
    """``dJ/dtheta (S, A)`` of ``J(theta) = V^pi(start)``: ``d(s) pi(a | s) (Q^pi(s, a) - V^pi(s))``."""
    pi = softmax_policy(theta)
    V, Q = policy_values(mdp, pi)
    return discounted_visits(mdp, pi, start)[:, None] * pi * (Q - V[:, None])


class Episodes(NamedTuple):
    """``n`` episodes of at most ``H`` steps, padded: step ``t`` of episode ``i`` is real where ``alive``."""

    states: np.ndarray  # (n, H) int64, s_t
    actions: np.ndarray  # (n, H) int64, a_t
    rewards: np.ndarray  # (n, H) float64, r_t = R(s_t, a_t) (0 where not alive)
    alive: np.ndarray  # (n, H) bool: the episode had not ended before step t
    ended: np.ndarray  # (n,) bool: the episode reached a terminal state within H steps


def sample_episodes(mdp: TabularMDP, pi: np.ndarray, start: int, n: int, horizon: int,
                    rng: np.random.Generator) -> Episodes:
    """``n`` episodes of ``pi`` from ``start``, all stepped together, cut after ``horizon`` steps.

    The rewards are the MDP's expected rewards ``R(s, a)`` (deterministic in the grid worlds). An
    episode still running at the horizon is cut: a sampled estimate then misses the terms after it,
    at most ``gamma^H`` times the largest return (:func:`horizon_bound`), which a horizon of a few
    hundred steps makes negligible for ``gamma = 0.9``.
    """
    S, A = pi.shape
    states = np.zeros((n, horizon), dtype=np.int64)
    actions = np.zeros((n, horizon), dtype=np.int64)
    rewards = np.zeros((n, horizon))
    alive = np.zeros((n, horizon), dtype=bool)
    s = np.full(n, start, dtype=np.int64)
    running = ~mdp.terminal[s]
    cum_pi = np.cumsum(pi, axis=1)  # (S, A)
    cum_P = np.cumsum(mdp.P, axis=2)  # (S, A, S)
    for t in range(horizon):
        a = (rng.random(n)[:, None] > cum_pi[s]).sum(axis=1).clip(max=A - 1)  # inverse-CDF sampling
        states[:, t], actions[:, t], alive[:, t] = s, a, running
        rewards[:, t] = np.where(running, mdp.R[s, a], 0.0)
        s2 = (rng.random(n)[:, None] > cum_P[s, a]).sum(axis=1).clip(max=S - 1)
        s = np.where(running, s2, s)
        running = running & ~mdp.terminal[s]
    return Episodes(states, actions, rewards, alive, ~running)


def horizon_bound(mdp: TabularMDP, horizon: int) -> float:
    """A bound on the discounted reward an episode cut after ``horizon`` steps misses:
    ``gamma^H max|R| / (1 - gamma)``."""
    return mdp.gamma ** horizon * float(np.abs(mdp.R).max()) / (1.0 - mdp.gamma)


def rewards_to_go(episodes: Episodes, gamma: float) -> np.ndarray:
    """``G_t = sum_{k >= t} gamma^(k - t) r_k`` per episode, ``(n, H)`` (the padding's rewards are 0)."""
    G = np.zeros_like(episodes.rewards)
    running = np.zeros(len(G))
    for t in reversed(range(G.shape[1])):
        running = episodes.rewards[:, t] + gamma * running
        G[:, t] = running
    return G


ESTIMATORS = ("whole return", "reward-to-go", "baseline")


def gradient_estimates(mdp: TabularMDP, theta: np.ndarray, episodes: Episodes,
                       baseline: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """One REINFORCE estimate of ``dJ/dtheta`` per episode, ``(n, S, A)``, for each of :data:`ESTIMATORS`:

    * ``whole return``: ``R(tau) sum_t grad log pi(a_t | s_t)``, with ``R(tau) = sum_t gamma^t r_t``;
    * ``reward-to-go``: ``sum_t gamma^t G_t grad log pi(a_t | s_t)`` (causality: the rewards before t
      are dropped);
    * ``baseline``: ``sum_t gamma^t (G_t - b(s_t)) grad log pi(a_t | s_t)``, ``b = baseline (S,)``
      (default ``V^pi``, exact).

    ``grad log pi(a | s)`` of the softmax is ``onehot(s) (onehot(a) - pi(. | s))``: only row ``s`` of theta.
    """
    pi = softmax_policy(theta)
    n, H = episodes.states.shape
    if baseline is None:
        baseline = policy_values(mdp, pi)[0]
    G = rewards_to_go(episodes, mdp.gamma)  # (n, H)
    discount = mdp.gamma ** np.arange(H)  # (H,)
    whole = (discount * episodes.rewards).sum(axis=1, keepdims=True)  # (n, 1) R(tau)
    weights = {"whole return": np.broadcast_to(whole, (n, H)),
               "reward-to-go": discount * G,
               "baseline": discount * (G - baseline[episodes.states])}
    out = {}
    rows = np.repeat(np.arange(n), H)  # (n * H,) episode index of every step
    s, a = episodes.states.reshape(-1), episodes.actions.reshape(-1)  # (n * H,)
    for name, w in weights.items():
        w = np.where(episodes.alive, w, 0.0).reshape(-1)  # (n * H,) padding contributes nothing
        g = np.zeros((n, *theta.shape))
        np.add.at(g, (rows, s, a), w)  # + w onehot(a)
        np.add.at(g, (rows, s), -w[:, None] * pi[s])  # - w pi(. | s)
        out[name] = g
    return out


def with_coins(mdp: TabularMDP, scale: float = 5.0, seed: int = 0) -> TabularMDP:
    """``mdp`` with a fixed random reward ``N(0, scale^2)`` added to every action of every non-terminal
    state (coins lying about the maze): rewards all along an episode, not only at its end, so that
    dropping the rewards before ``t`` (reward-to-go) has something to drop."""
    coins = np.random.default_rng(seed).normal(0.0, scale, mdp.R.shape)  # (S, A)
    R = np.where(mdp.terminal[:, None], 0.0, mdp.R + coins)
    return TabularMDP(mdp.P, R, mdp.gamma, mdp.terminal, mdp.state_names, mdp.action_names)


def importance_weights(episodes: Episodes, pi_new: np.ndarray, pi_old: np.ndarray) -> np.ndarray:
    """``W[i, t] = prod_{k <= t} pi_new(a_k | s_k) / pi_old(a_k | s_k)`` along each episode sampled from
    ``pi_old``, ``(n, H)``; after the episode ended the factors are 1 (nothing more was sampled)."""
    s, a = episodes.states, episodes.actions
    ratio = np.where(episodes.alive, pi_new[s, a] / pi_old[s, a], 1.0)  # (n, H)
    return np.cumprod(ratio, axis=1)


# ----------------------------------------------------------------------------- seed 004's loop

class AliasedCorridor(NamedTuple):
    """A corridor the agent sees only through the walls around it (see :func:`aliased_corridor`)."""

    mdp: TabularMDP
    observation: np.ndarray  # (S,) int64: what the agent sees in each state
    observation_names: tuple[str, ...]
    starts: tuple[int, ...]  # the start states, equally likely


def aliased_corridor(gamma: float = 0.9, step_reward: float = -1.0, trap_reward: float = -10.0) -> AliasedCorridor:
    """Seed 004's loop, in the layout of Silver's aliased grid world (UCL lecture 7)::

        c0 c1 c2 c3 c4        the corridor (row 0), walls above it
        X  #  G  #  X         row 1: traps X under c0 and c4, the goal G under c2, walls under c1 and c3

    Every move costs ``step_reward``; stepping into a trap costs ``trap_reward`` more and ends the
    episode; stepping into the goal ends it. A move into a wall leaves the agent where it is. The agent
    observes only which of its four sides are walls, so c1 and c3 look the same ("walls to the north
    and south"): a policy of observations must act the same in both. Starts: c0, c1, c3, c4.
    """
    names = ("c0", "c1", "c2", "c3", "c4", "goal", "trap left", "trap right")
    S, A = len(names), len(ACTIONS)
    goal, trap_l, trap_r = 5, 6, 7
    P, R = np.zeros((S, A, S)), np.zeros((S, A))
    below = {0: trap_l, 2: goal, 4: trap_r}
    for c in range(5):
        for a, target in ((UP, c), (RIGHT, min(c + 1, 4)), (LEFT, max(c - 1, 0)), (DOWN, below.get(c, c))):
            P[c, a, target] = 1.0
            R[c, a] = step_reward + (trap_reward if target in (trap_l, trap_r) else 0.0)
    for s in (goal, trap_l, trap_r):
        P[s, :, s] = 1.0
    terminal = np.zeros(S, dtype=bool)
    terminal[[goal, trap_l, trap_r]] = True
    # observation = the walls N, E, S, W; c1 and c3 share "N and S"
    observation = np.array([0, 1, 2, 1, 3, 4, 4, 4])
    obs_names = ("walls N, W", "walls N, S", "wall N", "walls N, E", "(ended)")
    return AliasedCorridor(TabularMDP(P, R, gamma, terminal, names, ACTIONS), observation, obs_names, (0, 1, 3, 4))


def observation_policy_value(world: AliasedCorridor, pi_obs: np.ndarray) -> float:
    """The mean value over the start states of a policy of observations ``pi_obs (O, A)``."""
    V, _ = policy_values(world.mdp, pi_obs[world.observation])
    return float(np.mean(V[list(world.starts)]))
