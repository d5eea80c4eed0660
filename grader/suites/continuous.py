"""The continuous-control cases that several suites share -- the DPG (05), DDPG (06), TD3 (07) and
SAC (08) checks: real transitions, networks, what a function fed to them, the targets' validator and
the Pendulum budget of the learning checks (public: ships with the checks).

Batches come from real Pendulum-v1 (3-dim observations, one torque in [-2, 2])
and HalfCheetah-v5 (17-dim float64 observations, six joint torques) episodes,
played with uniformly random actions by :func:`course.envs.make_env` and stored
in a :class:`course.replay.ReplayBuffer`, as the training loop stores them
(float32). A short time limit puts truncated rows in every batch. Neither
environment ever terminates, so the ``terminated`` rows a check needs are set
by hand (:func:`with_terminations`).

Networks are the course's, seeded with ``torch.manual_seed``. For per-dimension
mistakes (one bound for all dimensions, the first dimension's bound) the TD3
checks use :data:`BOX`, an action box with different, asymmetric bounds per
dimension, on HalfCheetah observations. :class:`Recorder` sees what a
function fed to the networks (which observations, which actions).
"""

from __future__ import annotations

from functools import cache

import gymnasium as gym
import numpy as np
import torch

from course.envs import make_env
from course.networks import Actor, Critic, TwinCritic
from course.replay import Batch, OffPolicyConfig, ReplayBuffer
from grader.checks import Hint
from grader.suites.common import check_follows_target

PENDULUM, CHEETAH = "Pendulum-v1", "HalfCheetah-v5"
EPISODE_STEPS = {PENDULUM: 20, CHEETAH: 25}  # short time limits: every batch has truncated rows
N_TRANSITIONS = 200
HIDDEN = (32, 32)

# Six action dimensions, each with its own asymmetric bounds (HalfCheetah's own box is [-1, 1]^6,
# where one scalar bound would look right).
BOX = gym.spaces.Box(low=np.array([-2.0, -0.5, -1.0, -3.0, -0.25, 0.0], dtype=np.float32),
                     high=np.array([1.0, 0.5, 2.0, 3.0, 0.75, 1.5], dtype=np.float32))
HALF_WIDTH = torch.as_tensor((BOX.high - BOX.low) / 2)


@cache
def _transitions(env_id: str, seed: int) -> tuple[Batch, gym.spaces.Box]:
    env = make_env(env_id, seed=seed, max_episode_steps=EPISODE_STEPS[env_id])
    buffer = ReplayBuffer(N_TRANSITIONS, env.observation_space.shape[0], env.action_space.shape, seed=seed)
    obs, _ = env.reset()
    for _ in range(N_TRANSITIONS):
        action = env.action_space.sample()
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, reward, next_obs, terminated, truncated)
        obs = env.reset()[0] if terminated or truncated else next_obs
    env.close()
    return buffer.batch(np.arange(N_TRANSITIONS)), env.action_space


def real_batch(env_id: str, seed: int = 0) -> Batch:
    """All ``N_TRANSITIONS`` transitions of random-action episodes, in order (a fresh copy)."""
    batch = _transitions(env_id, seed)[0]
    assert batch.truncated.sum() >= 5 and batch.terminated.sum() == 0
    return Batch(*(t.clone() for t in batch))


def action_space(env_id: str) -> gym.spaces.Box:
    return _transitions(env_id, 0)[1]


def with_terminations(batch: Batch, every: int = 7) -> Batch:
    """``batch`` with ``terminated`` set on every ``every``-th row that is not truncated.

    Pendulum and HalfCheetah never terminate; these rows stand in for the terminal
    transitions of a task that does (a fall, a goal), so that masking shows.
    """
    rows = torch.arange(len(batch.reward)) % every == 3
    terminated = (rows & (batch.truncated == 0)).float()
    return batch._replace(terminated=terminated)


def box_actions(batch: Batch, seed: int) -> Batch:
    """``batch`` whose stored actions are drawn uniformly from :data:`BOX` (for networks built on it)."""
    g = torch.Generator().manual_seed(seed)
    low, high = torch.as_tensor(BOX.low), torch.as_tensor(BOX.high)
    return batch._replace(action=low + (high - low) * torch.rand(batch.action.shape[0], BOX.shape[0], generator=g))


# --------------------------------------------------------------------------- networks

def actor(obs_dim: int, action_space: gym.spaces.Box, seed: int, output_scale: float = 1.0) -> Actor:
    """A course Actor; ``output_scale`` multiplies its last layer (large: tanh saturates, so the
    actions sit near the box's faces; small: they sit near its centre)."""
    torch.manual_seed(seed)
    net = Actor(obs_dim, action_space, HIDDEN)
    with torch.no_grad():
        net.net[-1].weight.mul_(output_scale)
        net.net[-1].bias.mul_(output_scale)
    return net


def critic(obs_dim: int, act_dim: int, seed: int) -> Critic:
    torch.manual_seed(seed)
    return Critic(obs_dim, act_dim, HIDDEN)


def twin_critic(obs_dim: int, act_dim: int, seed: int) -> TwinCritic:
    torch.manual_seed(seed)
    return TwinCritic(obs_dim, act_dim, HIDDEN)


def parameters(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


def same_values(module: torch.nn.Module, saved: list[torch.Tensor]) -> bool:
    return all(torch.equal(p, q) for p, q in zip(module.parameters(), saved))


class Recorder:
    """Records the inputs of every call to the modules it watches (forward pre-hooks)."""

    def __init__(self, *modules: torch.nn.Module):
        self.calls: dict[int, list[tuple]] = {id(m): [] for m in modules}
        for m in modules:
            m.register_forward_pre_hook(self._hook(id(m)), with_kwargs=True)

    def _hook(self, key: int):
        def hook(module, args, kwargs):
            self.calls[key].append(tuple(a.detach().clone() for a in (*args, *kwargs.values())
                                         if isinstance(a, torch.Tensor)))
        return hook

    def inputs(self, module: torch.nn.Module, position: int) -> torch.Tensor | None:
        """The ``position``-th input of every call to ``module``, concatenated along the batch."""
        calls = self.calls[id(module)]
        if not calls:
            return None
        return torch.cat([c[position].reshape(-1, c[position].shape[-1]) for c in calls])


# --------------------------------------------------------------------------- results

def as_target(y, batch: Batch) -> torch.Tensor:
    """A returned target must be a (B,) float tensor (returned as float32); otherwise a Hint says what it is.
    (A float64 target passes here: the float32 the docstring asks for is a check of its own, test_float32.)"""
    if not isinstance(y, torch.Tensor):
        raise Hint(f"returned {type(y).__name__}; expected a torch.Tensor of shape (B,)")
    if y.shape != batch.reward.shape:
        raise Hint(f"returned a tensor of shape {tuple(y.shape)}; expected (B,) = {tuple(batch.reward.shape)}, "
                   "one target per transition (a (B, 1) critic output broadcast against (B,) rewards gives (B, B))")
    if not y.dtype.is_floating_point:
        raise Hint(f"returned dtype {y.dtype}; expected torch.float32, like the batch")
    return y.float()


def check_follows_target_critic(y: torch.Tensor, y_other: torch.Tensor, batch: Batch) -> None:
    """``y`` and ``y_other``: one function's targets on ``batch`` with two different target critics. On the
    rows that did not terminate they must differ: a y that ignores the target networks (zeros, r alone, a
    constant) has no gradient into them either, but it is no target."""
    check_follows_target(y, y_other, batch, "y does not change when the target critic does: it must bootstrap from the target "
                   "networks' value at (s', a') on every transition that did not terminate")


# --------------------------------------------------------------------------- learning runs

def pendulum_loop(total_steps: int) -> OffPolicyConfig:
    """The learning checks' budget on Pendulum: the course's defaults, stopping at -250.

    Measured with the reference solutions (``.venv/bin/python`` on this repository, evaluations every
    500 steps): DDPG reaches -250 at 2000-3500 steps on seeds 0-9, TD3 at 2500-5000 (median 3000),
    about 2 ms per step here. The checks give DDPG 5000 steps and TD3 6000, and use seeds 0-2.

    SAC, ``train_sac("Pendulum-v1", ..., config=SACConfig(), loop=pendulum_loop(12_000), seed=s)`` for
    s = 0..9 (5 evaluation episodes): the first evaluation at -250 came at 3000, 4500, 3000, 3000, 3500,
    3500, 3500, 3000, 3000 and 3500 steps (median 3250), 11.5-20 s of CPU each (evaluations included)
    on a 2-core machine at load 8-13. Its check uses seeds 0-2 (3000-4500) and gives them 8000 steps.
    """
    return OffPolicyConfig(total_steps=total_steps, stop_at=-250.0, eval_every=500, eval_episodes=5)
