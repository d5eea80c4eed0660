"""PPO (Schulman et al. 2017, "Proximal Policy Optimization Algorithms"), the agent of notebook 10.

PPO keeps everything of A2C (:mod:`course.a2c`): the loop :func:`course.rollout.run_on_policy`,
the ``(T, N)`` rollouts, the network and acting (:class:`course.actor_critic.ActorCriticAgent`),
GAE (the course's own, :func:`course.gae.gae`). What changes is :meth:`PPOAgent.update`:
instead of one gradient step per rollout it runs ``M`` epochs of minibatch steps over the same
``T * N`` steps (seed 003's PPO box, line 8), against the log-probabilities stored when the rollout
was collected, with the clipped surrogate keeping the new policy near the one that collected the data.

The holes a student fills (notebook 10), passed in as arguments; the answers live in solutions/:

====================  ===============================================================  ==============
argument              signature                                                        exercise
====================  ===============================================================  ==============
``ratio``             ``(new_log_probs (B,), old_log_probs (B,)) -> rho (B,)``           1
``surrogate``         ``(rho (B,), advantages (B,), clip_eps float) -> loss ()``          2
``diagnostics``       ``(new_log_probs (B,), old_log_probs (B,), clip_eps) ->``           3
                      ``(approx_kl (), clip_fraction ())``
====================  ===============================================================  ==============

One minibatch step minimises (SB3's ``PPO.train``; seed 002's total loss with the sign corrected)::

    L = surrogate(rho, A_norm, eps) + c_V mean((R - V_phi(s))^2) - c_H mean(H[pi_theta(.|s)])

with ``A_norm`` the minibatch's advantages standardised (SB3, ``normalize_advantage=True``).
``clip_eps=None`` in the config is "no clipping": the surrogate gets ``eps = inf``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import gymnasium as gym
import torch

from course.actor_critic import ActorCriticAgent
from course.gae import gae
from course.loop import RunResult, train
from course.rollout import OnPolicyConfig, Rollout, run_on_policy
from course.batched import ADVANTAGES_DIMS, Seedwise, BatchedAgent, flat_steps, run_seeds_batched
from course.envs import spaces


@dataclass(frozen=True)
class PPOConfig:
    """PPO's hyper-parameters; defaults are RL-Zoo's tuned CartPole-v1 PPO (rl-baselines3-zoo,
    hyperparams/ppo.yml, CartPole-v1), the rest SB3's PPO defaults."""

    n_epochs: int = 20  # M, passes over each rollout (RL-Zoo: 20)
    batch_size: int = 256  # minibatch size (RL-Zoo: 256, so one minibatch per epoch for PPO_LOOP's 8 x 32)
    lr: float = 1e-3  # Adam (RL-Zoo: lin_1e-3)
    anneal: bool = True  # lr and clip_eps fall linearly to 0 over the run's total_steps (RL-Zoo's lin_ schedules)
    gamma: float = 0.98  # RL-Zoo: 0.98
    gae_lambda: float = 0.8  # RL-Zoo: 0.8
    clip_eps: float | None = 0.2  # epsilon of the clip (RL-Zoo: lin_0.2; Schulman et al. 2017); None: no clip
    value_coef: float = 0.5  # c_V (SB3 vf_coef)
    entropy_coef: float = 0.0  # c_H (RL-Zoo: ent_coef 0.0)
    max_grad_norm: float | None = 0.5  # clip the gradient's global norm (SB3)
    normalize_advantages: bool = True  # standardise each minibatch's advantages (SB3)
    target_kl: float | None = None  # stop a rollout's epochs once approx KL > 1.5 target_kl (SB3; None: never)
    adam_eps: float = 1e-5  # SB3's on-policy policies
    hidden: tuple[int, ...] = (64, 64)  # SB3's MlpPolicy
    log_std_init: float = 0.0  # Gaussian policies: initial log std, in units of the half-width (SB3: 0)


# PPO's rollout loop, RL-Zoo's CartPole-v1: N = K = 8 workers of T = 32 steps, n_timesteps 1e5
PPO_LOOP = OnPolicyConfig(n_envs=8, n_steps=32, total_steps=100_000, eval_every=5_000)


# SB3's PPO defaults, the usual starting point on MuJoCo tasks: one worker of 2048 steps, M = 10 epochs of
# minibatches of 64, gamma 0.99, lambda 0.95, Adam at a constant 3e-4 (SB3 ppo.py; Schulman et al. 2017,
# Table 3). Notebook 10's HalfCheetah run, the grader's extended check and benchmarks/halfcheetah.py use it.
MUJOCO = PPOConfig(n_epochs=10, batch_size=64, gamma=0.99, gae_lambda=0.95, lr=3e-4, anneal=False)
MUJOCO_LOOP = OnPolicyConfig(n_envs=1, n_steps=2048, total_steps=100_000, eval_every=5_000)


class PPOAgent(ActorCriticAgent):
    """PPO-CLIP from the student's ``ratio``, ``surrogate`` and (optional) ``diagnostics``; an
    :class:`~course.rollout.OnPolicyAgent`. ``total_steps`` is the run's budget, over which
    ``config.anneal`` takes the learning rate and the clip range down to 0."""

    def __init__(self, observation_space: gym.spaces.Box, action_space: gym.Space, *, ratio: Callable,
                 surrogate: Callable, diagnostics: Callable | None = None, advantages: Callable = gae,
                 config: PPOConfig = PPOConfig(), total_steps: int = PPO_LOOP.total_steps, seed: int = 0):
        super().__init__(observation_space, action_space, hidden=config.hidden, log_std_init=config.log_std_init,
                         optimizer=functools.partial(torch.optim.Adam, lr=config.lr, eps=config.adam_eps), seed=seed)
        self.config, self.total_steps, self.advantages_fn = config, total_steps, advantages
        self.ratio_fn, self.surrogate_fn, self.diagnostics_fn = ratio, surrogate, diagnostics
        if config.target_kl is not None and diagnostics is None:
            raise ValueError("target_kl needs the diagnostics function (approx KL)")
        self.shuffle = torch.Generator().manual_seed(seed + 1)  # minibatch order, apart from action sampling
        self.done_steps = 0

    def _schedule(self) -> tuple[float, float]:
        """(lr, clip eps) for this rollout: linear decay to 0 when ``anneal``; eps = inf without clipping."""
        c = self.config
        frac = max(1.0 - self.done_steps / self.total_steps, 0.0) if c.anneal else 1.0
        eps = math.inf if c.clip_eps is None else c.clip_eps * frac
        return c.lr * frac, eps

    def update(self, rollout: Rollout) -> dict[str, float]:
        c = self.config
        lr, eps = self._schedule()
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        self.done_steps += rollout.rewards.numel()
        advantages, returns = self.advantages_fn(rollout.rewards, rollout.values, rollout.next_values,
                                                 rollout.terminated, rollout.truncated, c.gamma, c.gae_lambda)
        flat = rollout.flat()  # (B = T * N, ...)
        advantages, returns = advantages.reshape(-1), returns.reshape(-1)  # (T, N) -> (B,)
        old_log_probs = flat.log_probs  # (B,) log pi_theta_old(a | s), fixed for all M epochs
        B = len(advantages)
        stopped_at, sums = None, {"policy_loss": 0.0, "value_loss": 0.0, "entropy": 0.0}
        steps = 0
        for epoch in range(c.n_epochs):
            order = torch.randperm(B, generator=self.shuffle)
            for start in range(0, B, c.batch_size):
                idx = order[start:start + c.batch_size]  # (b,)
                dist = self.net.dist(flat.obs[idx])
                new_log_probs = dist.log_prob(flat.actions[idx])  # (b,)
                if c.target_kl is not None:  # SB3: look before each step, stop the epochs once too far
                    kl = float(self.diagnostics_fn(new_log_probs.detach(), old_log_probs[idx], eps)[0])
                    if kl > 1.5 * c.target_kl:
                        stopped_at = epoch
                        break
                adv = advantages[idx]
                if c.normalize_advantages and len(idx) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = self.surrogate_fn(self.ratio_fn(new_log_probs, old_log_probs[idx]), adv, eps)
                value_loss = ((returns[idx] - self.net.value(flat.obs[idx])) ** 2).mean()
                entropy = dist.entropy().mean()
                loss = policy_loss + c.value_coef * value_loss - c.entropy_coef * entropy
                self.step(loss, c.max_grad_norm)
                steps += 1
                for key, value in (("policy_loss", policy_loss), ("value_loss", value_loss), ("entropy", entropy)):
                    sums[key] += value.item()
            if stopped_at is not None:
                break
        logs = {key: value / max(steps, 1) for key, value in sums.items()}
        logs["epochs"] = float(c.n_epochs if stopped_at is None else stopped_at)
        logs["lr"], logs["clip_eps"] = lr, eps
        if self.diagnostics_fn is not None:  # how far this update moved the policy, on the whole rollout
            with torch.no_grad():
                new_log_probs = self.net.dist(flat.obs).log_prob(flat.actions)
                kl, clip_fraction = self.diagnostics_fn(new_log_probs, old_log_probs, eps)
            logs["approx_kl"], logs["clip_fraction"] = float(kl), float(clip_fraction)
        return logs


def train_ppo(env_id: str, *, ratio: Callable, surrogate: Callable, diagnostics: Callable | None = None,
              advantages: Callable = gae, config: PPOConfig = PPOConfig(), loop: OnPolicyConfig = PPO_LOOP,
              seed: int = 0, **run_kwargs) -> RunResult:
    """PPO on ``env_id`` with the student's functions; ``run_kwargs`` go to
    :func:`course.rollout.run_on_policy` (``callback``, ``show_progress``, ``desc``, ``env_kwargs``).
    ``result.logs`` holds, per rollout, the mean losses, ``epochs`` run, ``lr``, ``clip_eps`` and (with
    ``diagnostics``) ``approx_kl`` and ``clip_fraction`` of the updated policy against the old one."""
    make_agent = functools.partial(PPOAgent, ratio=ratio, surrogate=surrogate, diagnostics=diagnostics,
                                   advantages=advantages, config=config, total_steps=loop.total_steps, seed=seed)
    return train(run_on_policy, env_id, make_agent, loop, seed=seed, name="PPO", **run_kwargs)


# --------------------------------------------------------------------------- its seeds batched (course.batched)

class BatchedPPO(BatchedAgent):
    """:class:`course.ppo.PPOAgent`'s update for S seeds at once: each seed its own minibatch order.
    ``total_steps`` is the run's budget (per seed), over which ``config.anneal`` takes lr and clip to 0."""

    def __init__(self, env_spaces, config: PPOConfig, seeds, *, ratio: Callable, surrogate: Callable,
                 diagnostics: Callable | None = None, advantages: Callable = gae,
                 total_steps: int = PPO_LOOP.total_steps):
        if config.target_kl is not None:
            raise NotImplementedError("target_kl stops each seed's epochs at its own step; use course.ppo.train_ppo")
        super().__init__(env_spaces, config, seeds)
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=config.lr, eps=config.adam_eps)
        self.advantages = Seedwise(advantages, ADVANTAGES_DIMS, "advantages")
        self.ratio = Seedwise(ratio, (0, 0), "ratio")
        self.surrogate = Seedwise(surrogate, (0, 0, None), "surrogate")
        self.diagnostics = Seedwise(diagnostics, (0, 0, None), "diagnostics") if diagnostics is not None else None
        self.shuffles = [torch.Generator().manual_seed(seed + 1) for seed in seeds]  # minibatch order, per seed
        self.total_steps = total_steps
        self.done_steps = 0  # per seed (every seed steps the same)

    def update(self, rollout: Rollout) -> dict[str, torch.Tensor]:
        c = self.config
        frac = max(1.0 - self.done_steps / self.total_steps, 0.0) if c.anneal else 1.0  # as PPOAgent._schedule
        lr, eps = c.lr * frac, (math.inf if c.clip_eps is None else c.clip_eps * frac)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        self.done_steps += rollout.rewards[0].numel()
        advantages, returns = self.advantages(rollout.rewards, rollout.values, rollout.next_values,
                                              rollout.terminated, rollout.truncated, c.gamma, c.gae_lambda)
        obs, actions, old_log_probs = flat_steps(rollout.obs), flat_steps(rollout.actions), flat_steps(rollout.log_probs)
        advantages, returns = flat_steps(advantages), flat_steps(returns)  # (S, B)
        n_seeds, B = advantages.shape
        rows = torch.arange(n_seeds)[:, None]  # (S, 1), with a (S, b) index: each seed's own minibatch
        sums = torch.zeros(3, n_seeds, dtype=torch.float64)  # policy loss, value loss, entropy; as Python floats add
        steps = 0
        for _ in range(c.n_epochs):
            order = torch.stack([torch.randperm(B, generator=g) for g in self.shuffles])  # (S, B)
            for start in range(0, B, c.batch_size):
                idx = order[:, start:start + c.batch_size]  # (S, b)
                mb_obs = obs[rows, idx]  # (S, b, obs_dim)
                dist = self.net.dist(mb_obs)
                new_log_probs = dist.log_prob(actions[rows, idx])  # (S, b)
                adv = advantages[rows, idx]
                if c.normalize_advantages and idx.shape[1] > 1:
                    adv = (adv - adv.mean(1, keepdim=True)) / (adv.std(1, keepdim=True) + 1e-8)
                policy_loss = self.surrogate(self.ratio(new_log_probs, old_log_probs[rows, idx]), adv, eps)  # (S,)
                value_loss = ((returns[rows, idx] - self.net.value(mb_obs)) ** 2).mean(1)  # (S,)
                entropy = dist.entropy().mean(1)  # (S,)
                self.step(policy_loss + c.value_coef * value_loss - c.entropy_coef * entropy)
                steps += 1
                sums += torch.stack([policy_loss.detach(), value_loss.detach(), entropy.detach()]).double()
        logs = dict(zip(("policy_loss", "value_loss", "entropy"), sums / max(steps, 1)))
        logs["epochs"] = torch.full((n_seeds,), float(c.n_epochs))
        logs["lr"] = torch.full((n_seeds,), lr, dtype=torch.float64)
        logs["clip_eps"] = torch.full((n_seeds,), eps, dtype=torch.float64)
        if self.diagnostics is not None:  # how far this update moved each seed's policy, on its whole rollout
            with torch.no_grad():
                kl, clip_fraction = self.diagnostics(self.net.dist(obs).log_prob(actions), old_log_probs, eps)
            logs["approx_kl"], logs["clip_fraction"] = kl, clip_fraction
        return logs


def train_ppo_seeds(env_id: str, seeds: Sequence[int], *, ratio: Callable, surrogate: Callable,
                    diagnostics: Callable | None = None, advantages: Callable = gae, config: PPOConfig = PPOConfig(),
                    loop: OnPolicyConfig = PPO_LOOP, show_progress: bool = True, desc: str = "PPO",
                    env_kwargs: dict | None = None) -> list[RunResult]:
    """``[train_ppo(env_id, ..., seed=s) for s in seeds]`` (:func:`course.ppo.train_ppo`), the seeds batched."""
    agent = BatchedPPO(spaces(env_id, **(env_kwargs or {})), config, seeds, ratio=ratio, surrogate=surrogate,
                       diagnostics=diagnostics, advantages=advantages, total_steps=loop.total_steps)
    return run_seeds_batched(env_id, agent, loop, show_progress=show_progress, desc=desc, env_kwargs=env_kwargs)
