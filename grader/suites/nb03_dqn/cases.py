"""Batches and networks for the notebook-03 checks (public: ships with the checks).

Two kinds of test data:

* hand-made batches over a few one-hot "states", read by :class:`TableQ`, a
  Q-network that is a lookup table -- small enough to compute targets by hand;
* batches of real CartPole-v1 transitions, collected by a random policy under a
  20-step time limit, so that every batch holds transitions that ended the
  episode by failure (``terminated``) and by the time limit (``truncated``),
  read by small fixed :class:`course.networks.QNetwork` s whose actions have
  clearly different values.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import torch
import torch.testing  # noqa: F401 -- its first use imports torch.distributed (seconds): do it at collection, not inside a timed check
from torch import nn

from course.envs import make_env
from course.networks import QNetwork
from course.replay import Batch, ReplayBuffer
from grader.checks import Hint
from grader.suites import common
from grader.suites.common import as_finite, check_follows_target  # noqa: F401 -- as_finite re-exported
from grader.testnets import Recording, TableQ  # noqa: F401 -- re-exported for the checks

OBS_DIM, N_ACTIONS = 4, 2  # CartPole-v1
TIME_LIMIT = 20  # steps; random CartPole episodes last about 22 steps, so ~40% are truncated
BATCH_SIZE = 64


# --------------------------------------------------------------------------- hand-made batches



def hand_batch(rows, n_states: int = 3) -> Batch:
    """A Batch from rows ``(s, a, r, s', terminated, truncated)``, states one-hot encoded."""
    s, a, r, s2, term, trunc = zip(*rows)
    one_hot = torch.eye(n_states)
    return Batch(one_hot[list(s)], torch.tensor(a, dtype=torch.int64), torch.tensor(r, dtype=torch.float32),
                 one_hot[list(s2)], torch.tensor(term, dtype=torch.float32),
                 torch.tensor(trunc, dtype=torch.float32))


# --------------------------------------------------------------------------- CartPole batches

@cache
def cartpole_buffer(n_steps: int = 1_000, seed: int = 0) -> ReplayBuffer:
    """``n_steps`` CartPole-v1 transitions of a uniformly random policy, 20-step time limit."""
    env = make_env("CartPole-v1", seed=seed, max_episode_steps=TIME_LIMIT)
    rng = np.random.default_rng(seed)
    buffer = ReplayBuffer(n_steps, OBS_DIM, seed=seed)
    obs, _ = env.reset()
    for _ in range(n_steps):
        action = int(rng.integers(N_ACTIONS))
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, reward, next_obs, terminated, truncated)
        obs = next_obs if not (terminated or truncated) else env.reset()[0]
    env.close()
    return buffer


def cartpole_batch(seed: int, size: int = BATCH_SIZE) -> Batch:
    """A batch of ``size`` CartPole transitions: 8 terminated, 8 truncated, the rest ordinary, shuffled."""
    buffer = cartpole_buffer()
    n = buffer.size
    term, trunc = buffer.terminated[:n] > 0, buffer.truncated[:n] > 0
    rng = np.random.default_rng(seed)
    groups = [np.flatnonzero(term & ~trunc), np.flatnonzero(trunc & ~term), np.flatnonzero(~term & ~trunc)]
    idx = np.concatenate([rng.choice(g, k, replace=False) for g, k in zip(groups, (8, 8, size - 16))])
    batch = buffer.batch(rng.permutation(idx))
    assert (batch.terminated > 0).any() and ((batch.truncated > 0) & (batch.terminated == 0)).any()
    return batch


NET_PAIRS = ((4, 19), (8, 32), (10, 31))  # (online, target) seeds: greedy actions differ on ~half the rows


def q_network(seed: int) -> QNetwork:
    """A fixed CartPole Q-network, a new object on each call (so no check sees another's
    gradients). CartPole observations are small, so the default initialisation gives
    nearly state-independent values; its first layer is scaled by 5 and its output by 2,
    so that which action is greedy depends on the state and values span a few units."""
    torch.manual_seed(seed)
    net = QNetwork(OBS_DIM, N_ACTIONS, hidden=(32, 32))
    with torch.no_grad():
        net.net[0].weight.mul_(5.0)
        net.net[-1].weight.mul_(2.0)
        net.net[-1].bias.mul_(2.0)
    return net


def network_pair(i: int, batch: Batch) -> tuple[QNetwork, QNetwork]:
    """Pair ``i`` of (online, target) networks. At ``batch.next_obs`` each network's greedy
    action varies from row to row and the two disagree on a good share of rows, so a
    target that selects or evaluates with the wrong network shows."""
    online, target = (q_network(s) for s in NET_PAIRS[i])
    with torch.no_grad():
        a_online, a_target = online(batch.next_obs).argmax(1), target(batch.next_obs).argmax(1)
    for a in (a_online, a_target):
        assert 0.15 <= (a == 0).float().mean() <= 0.85, "a network whose greedy action hardly varies"
    assert 0.25 <= (a_online != a_target).float().mean() <= 0.75, "networks that (dis)agree too often"
    return online, target


def taken_values(net: nn.Module, batch: Batch) -> torch.Tensor:
    """Q(s_i, a_i) of each row's own action, (B,), detached."""
    with torch.no_grad():
        return net(batch.obs)[torch.arange(len(batch.action)), batch.action]


def with_random_rewards(batch: Batch, seed: int) -> Batch:
    """``batch`` with rewards drawn from N(0, 1): CartPole pays 1 on every step, which would
    hide a target that ignores or misplaces the reward."""
    g = torch.Generator().manual_seed(seed)
    return batch._replace(reward=torch.randn(len(batch.reward), generator=g))


# --------------------------------------------------------------------------- judging a submission



def check_bootstrap_mask(y: torch.Tensor, expected: torch.Tensor, batch: Batch) -> None:
    """Judge only *which* rows bootstrap, not the bootstrapped values (other checks do that):
    terminated rows must have y = r, truncated ones must not. ``expected`` is the correct target."""
    terminated = batch.terminated > 0
    truncated = (batch.truncated > 0) & ~terminated
    if not torch.allclose(y[terminated], batch.reward[terminated], atol=1e-5):
        raise Hint("a terminated transition still bootstraps: its next state is terminal, so y = r")
    visible = (expected - batch.reward).abs() > 1e-3  # rows whose bootstrap term is not ~0
    stopped = (y - batch.reward).abs() <= 1e-5
    if (truncated & visible & stopped).any():
        raise Hint("a transition cut by the time limit does not bootstrap: its next state still has a value")
    assert (truncated & visible).sum() >= 4, "the batch has too few truncated transitions to judge"


# --------------------------------------------------------------------------- what a submission returned

def as_targets(y, n: int) -> torch.Tensor:
    """The targets a submission returned, validated: a (n,) float tensor (a detached float32 copy). (A float64
    target passes here: the float32 the docstring asks for is a check of its own, test_float32.)"""
    if not isinstance(y, torch.Tensor):
        raise Hint(f"returned {type(y).__name__}; expected a torch tensor of shape ({n},)")
    if tuple(y.shape) != (n,):
        raise Hint(f"returned shape {tuple(y.shape)}; expected ({n},), one target per transition "
                   f"(a max or gather that keeps a dimension of size 1 broadcasts against (B,) tensors)")
    if not y.dtype.is_floating_point:
        raise Hint(f"returned dtype {y.dtype}; expected float32, like the batch's rewards")
    return y.detach().float().clone()


def as_loss(loss) -> torch.Tensor:
    """The loss a submission returned, validated (:func:`grader.suites.common.as_loss`): a finite scalar
    tensor that carries a gradient. A float or a vector is told here why it cannot be the loss (the
    first loss of the course: its hints say more than the shared validator's)."""
    if not isinstance(loss, torch.Tensor):
        raise Hint(f"returned {type(loss).__name__}; expected a scalar torch tensor (not a float: "
                   f"a float cannot be back-propagated)")
    if loss.ndim != 0:
        raise Hint(f"returned shape {tuple(loss.shape)}; expected a scalar: average the per-transition "
                   f"losses over the batch")
    return common.as_loss(loss, no_grad_hint="the loss does not require grad, so no gradient can reach q_net: "
                                             "compute Q(s, a) outside torch.no_grad() and do not detach it")


def as_probs_weights(out, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(probs, weights) returned by prioritized_sampling, validated: two finite (n,) arrays."""
    if not isinstance(out, (tuple, list)) or len(out) != 2:
        raise Hint(f"returned {type(out).__name__}; expected a pair (probs, weights)")
    arrays = []
    for name, value in zip(("probs", "weights"), out):
        a = np.asarray(value, dtype=np.float64)
        if a.shape != (n,):
            raise Hint(f"{name} has shape {a.shape}; expected ({n},), one entry per stored transition")
        if not np.all(np.isfinite(a)):
            raise Hint(f"{name} contains inf or nan (a zero or negative priority? priorities are |delta| + eps)")
        arrays.append(a)
    return arrays[0], arrays[1]


def as_epsilon(value) -> float:
    """The epsilon a submission returned, validated: one number."""
    if isinstance(value, torch.Tensor) and value.numel() == 1:
        value = value.item()
    if not isinstance(value, (float, int, np.floating, np.integer)) or np.ndim(value) != 0:
        raise Hint(f"returned {type(value).__name__}; expected epsilon as one float")
    return float(value)


def check_follows_target_net(y: torch.Tensor, y_other: torch.Tensor, batch: Batch) -> None:
    """``y`` and ``y_other``: one function's targets on ``batch`` with two different target networks. On the
    rows that did not terminate they must differ: a y that ignores the target network (zeros, r alone, a
    constant) has no gradient into it either, but it is no target."""
    check_follows_target(y, y_other, batch, "y does not change when the target network does: it must bootstrap from the target "
                   "network's values at s' on every transition that did not terminate")


def check_prioritised(td_errors: np.ndarray, probs: np.ndarray, weights: np.ndarray | None = None) -> None:
    """A larger |delta| must mean a larger probability (and, given ``weights``, a smaller weight), and not all
    probabilities may be equal: uniform sampling is right for alpha = 0 only."""
    order = np.argsort(np.abs(td_errors), kind="stable")
    p = probs[order]
    if not (p[-1] > p[0] and np.all(np.diff(p) >= -1e-9 * p[-1])):
        raise Hint("the probabilities do not grow with |delta|: a transition with a larger TD error must be "
                   "sampled more often (P(i) = p_i^alpha / sum_k p_k^alpha, p_i = |delta_i| + eps)")
    if weights is not None:
        w = weights[order]
        if not (w[-1] < w[0] and np.all(np.diff(w) <= 1e-9 * w[0])):
            raise Hint("the importance weights do not shrink as |delta| grows: a transition sampled more often "
                       "must weigh less, w_i = (N * P(i))^(-beta) / max_k (N * P(k))^(-beta)")


def show(values) -> str:
    """A few numbers for a message: ``[4.7, 1, 1.7]``."""
    return "[" + ", ".join(f"{float(v):.4g}" for v in np.asarray(values).ravel()) + "]"
