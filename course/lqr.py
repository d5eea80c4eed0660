"""A linear-quadratic control problem whose value functions and policy gradients are known exactly
(notebook 05, the deterministic policy gradient).

The problem (discounted, infinite horizon; the course's symbols, see notebooks/NOTATION.md):

    s' = F s + D a                      dynamics: s (n,), a (m,), F (n, n), D (n, m); no noise
    r(s, a) = -(s^T U s + a^T W a)      reward: minus a quadratic cost, U (n, n) >= 0, W (m, m) > 0
    s_0 ~ N(0, Sigma_0)                 start state
    mu_theta(s) = theta s               the linear policy, theta (m, n) (control texts: u = K x)
    pi_theta,sigma(a | s) = N(theta s, sigma^2 I)   the Gaussian policy around it (sigma = 0: mu)

Control texts write Q and R for U and W, and A, B for F and D; in this course Q is the action
value, R the reward and B a batch size. Closed forms (derived in notebook 05, tested against Monte
Carlo and finite differences in tests/course/test_lqr.py), with F_theta = F + D theta:

    V(s) = -s^T X s - c_sigma,   X = U + theta^T W theta + gamma F_theta^T X F_theta   (Lyapunov)
    c_sigma = sigma^2 (tr W + gamma tr(D^T X D)) / (1 - gamma)        the cost of the policy's noise
    Q(s, a) = -[s; a]^T H [s; a] - gamma c_sigma,
        H = [[U + gamma F^T X F, gamma F^T X D], [gamma D^T X F, W + gamma D^T X D]]
    J(theta) = E[V(s_0)] = -tr(X Sigma_0) - c_sigma
    grad_theta J = -2 E_theta Sigma_theta,   E_theta = (W + gamma D^T X D) theta + gamma D^T X F
    Sigma_theta = Sigma_0 + gamma sigma^2 D D^T / (1 - gamma) + gamma F_theta Sigma_theta F_theta^T
                = sum_t gamma^t E[s_t s_t^T]   (the discounted state distribution's second moment)

``sigma`` enters V and Q only through a constant, and grad J only through Sigma_theta: as sigma -> 0
the stochastic policy gradient tends to the deterministic one (Silver et al. 2014, Theorem 2).
The torch side: :func:`linear_actor` (a one-layer network whose weight is theta) and
:class:`QuadraticCritic` (Q as above, with H and the constant as parameters), so that the
notebook's gradient exercises work on these as on any actor and critic.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class LQR:
    """A discounted LQR (see the module docstring); arrays are float64."""

    F: np.ndarray  # (n, n) state transition
    D: np.ndarray  # (n, m) effect of the action
    U: np.ndarray  # (n, n) state cost, symmetric positive semi-definite
    W: np.ndarray  # (m, m) action cost, symmetric positive definite
    gamma: float  # discount factor
    init_cov: np.ndarray  # (n, n) Sigma_0, covariance of the start state (mean 0)

    @property
    def n_states(self) -> int:
        return self.F.shape[0]

    @property
    def n_actions(self) -> int:
        return self.D.shape[1]

    # ------------------------------------------------------------------ the policy's closed loop
    def closed_loop(self, theta: np.ndarray) -> np.ndarray:
        """F_theta = F + D theta, (n, n): s' = F_theta s under mu_theta."""
        return self.F + self.D @ np.asarray(theta, dtype=float)

    def is_stable(self, theta: np.ndarray) -> bool:
        """Whether J(theta) is finite: sqrt(gamma) * spectral radius of F_theta < 1 (the discounted
        sum of gamma^t F_theta^t converges)."""
        return float(np.sqrt(self.gamma) * np.abs(np.linalg.eigvals(self.closed_loop(theta))).max()) < 1.0

    def _lyapunov(self, M: np.ndarray, C: np.ndarray) -> np.ndarray:
        """The X that solves X = C + gamma M X M^T (n small: one linear solve on vec(X))."""
        n = M.shape[0]
        A = np.eye(n * n) - self.gamma * np.kron(M, M)  # vec(M X M^T) = (M kron M) vec(X), row-major
        X = np.linalg.solve(A, C.reshape(-1)).reshape(n, n)
        return 0.5 * (X + X.T)

    def _check(self, theta) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        assert theta.shape == (self.n_actions, self.n_states), f"theta should be (m, n), got {theta.shape}"
        if not self.is_stable(theta):
            raise ValueError("theta does not stabilise the system: J(theta) = -inf")
        return theta

    # ------------------------------------------------------------------ values
    def value_matrix(self, theta: np.ndarray) -> np.ndarray:
        """X_theta, (n, n): V^theta(s) = -s^T X s (minus c_sigma for the Gaussian policy)."""
        theta = self._check(theta)
        Ft = self.closed_loop(theta)
        return self._lyapunov(Ft.T, self.U + theta.T @ self.W @ theta)

    def noise_cost(self, theta: np.ndarray, sigma: float) -> float:
        """c_sigma >= 0: what the Gaussian policy's noise costs, the same from every state."""
        X = self.value_matrix(theta)
        return float(sigma ** 2 * (np.trace(self.W) + self.gamma * np.trace(self.D.T @ X @ self.D))
                     / (1.0 - self.gamma))

    def q_matrix(self, theta: np.ndarray) -> np.ndarray:
        """H_theta, (n + m, n + m): Q^theta(s, a) = -[s; a]^T H [s; a] (- gamma c_sigma)."""
        X = self.value_matrix(theta)
        F, D, g = self.F, self.D, self.gamma
        return np.block([[self.U + g * F.T @ X @ F, g * F.T @ X @ D], [g * D.T @ X @ F, self.W + g * D.T @ X @ D]])

    def J(self, theta: np.ndarray, sigma: float = 0.0) -> float:
        """J(theta) = E[sum_t gamma^t r_t] from s_0 ~ N(0, Sigma_0), for mu_theta (sigma = 0) or the
        Gaussian policy around it."""
        return float(-np.trace(self.value_matrix(theta) @ self.init_cov) - self.noise_cost(theta, sigma))

    def state_moment(self, theta: np.ndarray, sigma: float = 0.0) -> np.ndarray:
        """Sigma_theta = sum_t gamma^t E[s_t s_t^T], (n, n): the (unnormalised, mass 1 / (1 - gamma))
        discounted state distribution's second moment."""
        theta = self._check(theta)
        noise = self.gamma * sigma ** 2 * self.D @ self.D.T / (1.0 - self.gamma)
        return self._lyapunov(self.closed_loop(theta), self.init_cov + noise)

    def action_gradient_matrix(self, theta: np.ndarray) -> np.ndarray:
        """E_theta, (m, n): grad_a Q^theta(s, a) at a = theta s is -2 E_theta s."""
        X = self.value_matrix(theta)
        return (self.W + self.gamma * self.D.T @ X @ self.D) @ theta + self.gamma * self.D.T @ X @ self.F

    def gradient(self, theta: np.ndarray, sigma: float = 0.0) -> np.ndarray:
        """grad_theta J, (m, n), exact: the deterministic policy gradient for sigma = 0, the stochastic
        one of the Gaussian policy otherwise."""
        return -2.0 * self.action_gradient_matrix(theta) @ self.state_moment(theta, sigma)

    def optimal_gain(self, iterations: int = 100_000, tol: float = 1e-13) -> np.ndarray:
        """theta*, (m, n), by value iteration on X (the discounted Riccati recursion) from X = 0."""
        F, D, g = self.F, self.D, self.gamma
        X = np.zeros_like(self.U)
        for _ in range(iterations):
            theta = -g * np.linalg.solve(self.W + g * D.T @ X @ D, D.T @ X @ F)
            X_new = self.U + theta.T @ self.W @ theta + g * (F + D @ theta).T @ X @ (F + D @ theta)
            if np.abs(X_new - X).max() < tol * (1.0 + np.abs(X).max()):
                return theta
            X = X_new
        raise RuntimeError("the Riccati recursion did not converge")

    # ------------------------------------------------------------------ sampling
    def step(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A batch of transitions: s (B, n), a (B, m) -> s' (B, n), r (B,)."""
        r = -np.einsum("bi,ij,bj->b", s, self.U, s) - np.einsum("bi,ij,bj->b", a, self.W, a)
        return s @ self.F.T + a @ self.D.T, r

    def sample_states(self, theta: np.ndarray, n: int, rng: np.random.Generator, sigma: float = 0.0,
                      horizon: int = 400) -> np.ndarray:
        """n states, (n, n_states), from the normalised discounted state distribution
        d(s) = (1 - gamma) sum_t gamma^t p(s_t = s) of the policy (sigma = 0: mu_theta): draw t with
        P(t) = (1 - gamma) gamma^t, run the policy t steps from s_0. E[s s^T] = (1 - gamma) Sigma_theta.
        (t is cut at ``horizon``: a bias of gamma^horizon.)"""
        theta = self._check(theta)
        t_stop = np.minimum(rng.geometric(1.0 - self.gamma, size=n) - 1, horizon)  # (n,) P(t) = (1-g) g^t
        s = rng.multivariate_normal(np.zeros(self.n_states), self.init_cov, size=n)  # (n, n_states)
        out = s.copy()
        for t in range(1, int(t_stop.max()) + 1):
            a = s @ theta.T + sigma * rng.standard_normal((n, self.n_actions))
            s = s @ self.F.T + a @ self.D.T
            out[t_stop == t] = s[t_stop == t]
        return out


def double_integrator(dt: float = 0.1, gamma: float = 0.95, action_cost: float = 0.1) -> LQR:
    """A mass on a line: s = (position, velocity), a = force; the cost asks for the origin.
    Defaults: a 0.1 s step and an action cost that make the optimal gain a firm spring and damper."""
    return LQR(F=np.array([[1.0, dt], [0.0, 1.0]]), D=np.array([[0.0], [dt]]), U=np.eye(2),
               W=np.array([[action_cost]]), gamma=gamma, init_cov=np.eye(2))


def random_lqr(n: int, m: int, rng: np.random.Generator, gamma: float = 0.9) -> LQR:
    """A random LQR whose zero gain is stable (so theta = 0 is a valid starting point)."""
    F = rng.standard_normal((n, n))
    F *= 0.8 / (np.sqrt(gamma) * np.abs(np.linalg.eigvals(F)).max())  # sqrt(gamma) rho(F) = 0.8
    L, M = rng.standard_normal((n, n)), rng.standard_normal((m, m))
    C = rng.standard_normal((n, n))
    return LQR(F=F, D=rng.standard_normal((n, m)), U=L @ L.T / n + 0.1 * np.eye(n), W=M @ M.T / m + 0.1 * np.eye(m),
               gamma=gamma, init_cov=C @ C.T / n + 0.1 * np.eye(n))


def sigma_points(moment: np.ndarray) -> np.ndarray:
    """2n states, (2n, n), whose average s s^T is ``moment`` exactly (+- sqrt(n) times the columns of its
    Cholesky factor): a batch on which an average of a quadratic function of s is its exact expectation."""
    n = moment.shape[0]
    L = np.linalg.cholesky(moment)  # (n, n), moment = L L^T
    cols = np.sqrt(n) * L.T  # (n, n): row i is sqrt(n) times column i of L
    return np.concatenate([cols, -cols])


# --------------------------------------------------------------------------- torch: actor and critic

class LinearActor(nn.Module):
    """mu_theta(s) = theta s: ``(B, n) -> (B, m)``; its one parameter ``weight`` (m, n) is theta, as in an
    ``nn.Linear`` without bias (which the grader's wire cannot send: its ``bias`` slot holds None)."""

    def __init__(self, theta: np.ndarray, dtype: torch.dtype = torch.float64):
        super().__init__()
        self.weight = nn.Parameter(torch.as_tensor(np.asarray(theta, dtype=float), dtype=dtype))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs @ self.weight.T  # (B, n) @ (n, m) -> (B, m)


def linear_actor(theta: np.ndarray, dtype: torch.dtype = torch.float64) -> LinearActor:
    """mu_theta(s) = theta s, theta (m, n), as a network."""
    return LinearActor(theta, dtype)


class QuadraticCritic(nn.Module):
    """Q(s, a) = -[s; a]^T H [s; a] + const, with H (n + m, n + m) and const as parameters:
    ``(obs (B, n), action (B, m)) -> (B,)``, like the course's :class:`~course.networks.Critic`."""

    def __init__(self, H: np.ndarray, const: float = 0.0, n_states: int | None = None,
                 dtype: torch.dtype = torch.float64):
        super().__init__()
        self.H = nn.Parameter(torch.as_tensor(np.asarray(H, dtype=float), dtype=dtype))
        self.const = nn.Parameter(torch.tensor(float(const), dtype=dtype))

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        z = torch.cat([obs, action], dim=-1)  # (B, n + m)
        return -torch.einsum("bi,ij,bj->b", z, self.H, z) + self.const


def exact_critic(lqr: LQR, theta: np.ndarray, sigma: float = 0.0) -> QuadraticCritic:
    """Q^theta (sigma = 0) or Q of the Gaussian policy around mu_theta, as a critic network."""
    return QuadraticCritic(lqr.q_matrix(theta), -lqr.gamma * lqr.noise_cost(theta, sigma))


def quadratic_features(s: np.ndarray, a: np.ndarray, cross_terms: bool = True) -> np.ndarray:
    """The monomials z_i z_j (i <= j) of z = [s; a], (B, k); without ``cross_terms`` only those within s
    and within a (no s_i a_j), plus a constant 1 as the last column."""
    z = np.concatenate([s, a], axis=1)
    n, k = s.shape[1], z.shape[1]
    pairs = [(i, j) for i in range(k) for j in range(i, k) if cross_terms or (i < n) == (j < n)]
    return np.stack([z[:, i] * z[:, j] for i, j in pairs] + [np.ones(len(z))], axis=1), pairs


def fit_quadratic_critic(s: np.ndarray, a: np.ndarray, r: np.ndarray, s_next: np.ndarray, theta: np.ndarray,
                         gamma: float, cross_terms: bool = True) -> QuadraticCritic:
    """Q of the policy mu_theta, learned from transitions (s, a, r, s') of any behaviour policy by
    LSTD-Q (Lagoudakis and Parr 2003): the weights w of Q_w(s, a) = phi(s, a)^T w that solve the
    projected Bellman equation sum_i phi_i (phi_i - gamma phi'_i)^T w = sum_i phi_i r_i, with
    phi'_i = phi(s'_i, theta s'_i). s (B, n), a (B, m), r (B,), s' (B, n). When the features can
    represent Q^theta and the behaviour's actions vary around theta s, this recovers Q^theta exactly."""
    phi, pairs = quadratic_features(s, a, cross_terms)
    phi_next, _ = quadratic_features(s_next, s_next @ np.asarray(theta).T, cross_terms)
    A = phi.T @ (phi - gamma * phi_next)  # (k, k)
    w = np.linalg.lstsq(A, phi.T @ r, rcond=None)[0]
    k = s.shape[1] + a.shape[1]
    H = np.zeros((k, k))
    for (i, j), wij in zip(pairs, w[:-1]):
        if i == j:
            H[i, i] = -wij
        else:
            H[i, j] = H[j, i] = -wij / 2.0
    return QuadraticCritic(H, w[-1])
