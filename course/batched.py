"""Seeds batched: S independent on-policy agents (A2C, PPO, REINFORCE) trained as one.

At a 64 x 64 network a CPU update is mostly per-operation overhead, so S seeds stacked into one
network with a leading seed dimension cost far less than S updates. Here every parameter of the
course's actor-critic (:mod:`course.networks`) gets that dimension: a layer's weight is ``(S, out,
in)`` and its forward pass one ``torch.baddbmm`` for all seeds (:mod:`course.batched_network`). Each
seed keeps everything of its own, exactly as the unbatched trainer builds it:

* its network, initialised by the unbatched agent's rule
  (:func:`course.actor_critic.actor_critic_network`: ``torch.manual_seed(seed)``, then the network),
  and its action-sampling generator (``seed``; PPO's minibatch order ``seed + 1``);
* its ``N`` environments (:func:`course.rollout.make_vector_env` with its seed: environment ``i``
  starts from ``seed + i``) and its separately seeded evaluation environment;
* its gradient: the loss that is backpropagated is the **sum** of the per-seed losses, never their
  mean, so that each seed's parameters receive the gradient of its own loss and nothing else;
* its gradient-norm clip: the global norm is taken per seed, over that seed's slices only;
* its Adam moments: one ``torch.optim.Adam`` over the stacked parameters is elementwise, so seed
  ``k``'s moments and step see only seed ``k``'s gradients.

So a batched run's seed ``k`` does not depend on the other seeds at all (tests/course/test_batched.py
perturbs one seed and checks the others bit for bit), and with ``S = 1`` it is the unbatched run.
With ``S > 1`` a seed's numbers differ from its unbatched run in the last bits (a batched matrix
product and a reduction along a dimension round differently from their unbatched forms), and
training amplifies that: results are statistically, not bitwise, those of the unbatched trainer.

The student's functions are called once per update on the stacked tensors, through
``torch.func.vmap`` (each call sees one seed's shapes). A function that vmap cannot trace (it calls
``.item()`` or ``.tolist()``, uses NumPy, fills a fresh tensor in place) is called once per seed
instead, with the same results; one line says so, the first time (:class:`Seedwise`).

The trainers live with their algorithms, each built on this module (so that a notebook's release
holds only its own algorithm: :mod:`grader.authoring.release`):

==============================================  ==============================================
:func:`course.a2c.train_a2c_seeds`              notebook 09's A2C, ``(advantages, loss[, normalize])``
:func:`course.ppo.train_ppo_seeds`              notebook 10's PPO, ``(ratio, surrogate[, diagnostics])``
:func:`course.reinforce.train_reinforce_seeds`  notebook 04's REINFORCE, ``(reward_to_go, loss[, advantages])``
==============================================  ==============================================

Each takes the unbatched trainer's arguments (the student's functions, ``config``, the rollout loop's
``loop``: an :class:`course.rollout.OnPolicyConfig`, by default the unbatched trainer's) with
``seeds`` for ``seed``, and returns one
:class:`course.loop.RunResult` per seed, in order; ``result.agent`` is a :class:`SeedAgent` (that
seed's trained network and its ``policy``). What differs: the seeds share one clock
(``train_seconds`` is the batch's), a seed that reaches ``loop.stop_at`` has its result frozen there
while the batch goes on, there is no per-rollout ``callback``, and PPO's ``target_kl`` (per-seed early
stopping of the epochs) is not batched.
"""

from __future__ import annotations

import time
import weakref
from collections.abc import Callable, Sequence

import gymnasium as gym
import numpy as np
import torch

from course.batched_network import BatchedActorCritic, SeedAgent, clip_grad_norm_per_seed, seed_networks
from course.envs import make_env
from course.loop import EpisodeLog, RunResult, eval_seed, evaluate
from course.progress import progress
from course.rollout import EnvState, OnPolicyConfig, Rollout, make_vector_env, stagger

# --------------------------------------------------------------------------- the student's functions

_TOLD: weakref.WeakSet = weakref.WeakSet()  # functions already reported as called once per seed


class Seedwise:
    """``fn`` applied to each seed's slice of its arguments, the results stacked: ``in_dims[j]`` is 0
    for an argument with a leading seed dimension and None for one shared by all seeds (a float).

    First through ``torch.func.vmap`` (one call for all seeds); if vmap cannot run ``fn``, from then
    on one call per seed, and one printed line says so, once per function."""

    def __init__(self, fn: Callable, in_dims: tuple[int | None, ...], name: str):
        self.fn, self.in_dims, self.name = fn, in_dims, name
        self.vmapped = torch.func.vmap(fn, in_dims=in_dims)
        self.per_seed = False

    def __call__(self, *args):
        n_seeds = next(a.shape[0] for a, d in zip(args, self.in_dims) if d == 0)
        if not self.per_seed and n_seeds > 1:  # one seed: the plain call is cheaper than vmap's dispatch
            try:
                return self.vmapped(*args)
            except Exception as exc:  # noqa: BLE001 -- any failure to trace: call it seed by seed
                self.per_seed = True
                self._tell(exc)
        outs = [self.fn(*(a[k] if d == 0 else a for a, d in zip(args, self.in_dims))) for k in range(n_seeds)]
        if isinstance(outs[0], tuple):
            return tuple(torch.stack(parts) for parts in zip(*outs))
        return torch.stack(outs)

    def _tell(self, exc: Exception) -> None:
        try:
            if self.fn in _TOLD:
                return
            _TOLD.add(self.fn)
        except TypeError:  # not weak-referenceable (a builtin): say it every time
            pass
        reason = str(exc).strip().splitlines()[0][:120] if str(exc).strip() else ""
        print(f"{self.name} ({getattr(self.fn, '__name__', 'function')}) does not run under torch.func.vmap "
              f"({type(exc).__name__}: {reason}); calling it once per seed instead (same results, slower)")


# --------------------------------------------------------------------------- the batched agents

class BatchedAgent:
    """What the three agents share: the stacked network, per-seed generators, acting, clipping."""

    def __init__(self, env_spaces: tuple[gym.Space, gym.Space], config, seeds: Sequence[int]):
        self.observation_space, self.action_space = env_spaces
        self.config, self.seeds = config, list(seeds)
        self.net = BatchedActorCritic(seed_networks(*env_spaces, config, seeds))
        self.generators = [torch.Generator().manual_seed(seed) for seed in seeds]  # action sampling, per seed

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """obs (S, N, obs_dim) -> actions (S, N) or (S, N, act_dim), log-probabilities (S, N), values (S, N);
        each seed samples from its own generator, as its unbatched agent would."""
        dist = self.net.dist(obs)
        if self.net.discrete:
            probs = dist.probs  # (S, N, n_actions)
            actions = torch.stack([torch.multinomial(probs[k], 1, generator=g).squeeze(-1)
                                   for k, g in enumerate(self.generators)])
        else:
            base = dist.base_dist
            loc, scale = base.loc, base.scale.expand_as(base.loc)  # (S, N, act_dim)
            actions = torch.stack([loc[k] + scale[k] * torch.randn(loc[k].shape, generator=g)
                                   for k, g in enumerate(self.generators)])
        return actions, dist.log_prob(actions), self.net.value(obs)

    def to_env(self, actions: torch.Tensor) -> np.ndarray:
        """One seed's sampled actions as its vector environment takes them (clipped to the box)."""
        if self.net.discrete:
            return actions.numpy()
        return np.clip(actions.numpy(), self.action_space.low, self.action_space.high)

    def seed_agent(self, k: int) -> SeedAgent:
        return SeedAgent(self.net.seed_network(k), self.action_space)

    def step(self, losses: torch.Tensor) -> None:
        """One optimiser step for all seeds from their losses (S,): the sum's gradient is each seed's own."""
        self.optimizer.zero_grad(set_to_none=True)
        losses.sum().backward()  # never the mean over seeds: that would scale every gradient by 1/S
        if self.config.max_grad_norm is not None:
            clip_grad_norm_per_seed(list(self.net.parameters()), self.config.max_grad_norm)
        self.optimizer.step()


def flat_steps(x: torch.Tensor) -> torch.Tensor:
    return x.reshape(x.shape[0], -1, *x.shape[3:])  # (S, T, N, ...) -> (S, T * N, ...)


ADVANTAGES_DIMS = (0, 0, 0, 0, 0, None, None)  # rewards, values, next_values, terminated, truncated; gamma, lam


# --------------------------------------------------------------------------- the batched loop

@torch.no_grad()
def collect_seeds(envs: Sequence[gym.vector.VectorEnv], states: Sequence[EnvState], n_steps: int,
                  agent: BatchedAgent, on_step: Callable[[int, int, np.ndarray, np.ndarray], None]) -> Rollout:
    """:func:`course.rollout.collect` for S seeds: ``n_steps`` steps of every seed's vector environment
    with one batched forward pass per step; returns a Rollout whose fields are ``(S, T, N, ...)``.
    ``on_step(k, t, rewards (N,), ended (N,))`` sees seed k's step t."""
    S, T, N = len(envs), n_steps, envs[0].num_envs
    obs_dim = envs[0].single_observation_space.shape[0]
    action_shape = envs[0].single_action_space.shape
    discrete = action_shape == ()
    buf_obs = torch.zeros(S, T, N, obs_dim)
    buf_actions = torch.zeros(S, T, N, *action_shape, dtype=torch.int64 if discrete else torch.float32)
    log_probs, values, rewards, terminated, truncated, next_values = (torch.zeros(S, T, N) for _ in range(6))
    finals: list[list[tuple[int, int, np.ndarray]]] = [[] for _ in range(S)]  # per seed, (t, i, s_{t+1})
    for t in range(T):
        obs = torch.as_tensor(np.stack([s.obs for s in states]), dtype=torch.float32)  # (S, N, obs_dim)
        actions, lp, v = agent.act(obs)
        buf_obs[:, t], buf_actions[:, t], log_probs[:, t], values[:, t] = obs, actions, lp, v
        for k, (env, state) in enumerate(zip(envs, states)):
            next_obs, r, term, trunc, info = env.step(agent.to_env(actions[k]))
            rewards[k, t] = torch.as_tensor(r, dtype=torch.float32)
            terminated[k, t] = torch.as_tensor(term, dtype=torch.float32)
            truncated[k, t] = torch.as_tensor(trunc, dtype=torch.float32)
            ended = term | trunc
            for i in np.flatnonzero(ended):  # SAME_STEP autoreset: next_obs[i] already starts the next episode
                finals[k].append((t, int(i), info["final_obs"][i]))
            on_step(k, t, r, ended)
            state.obs = next_obs
    # V(s_{t+1}) as course.rollout.collect: the next row, then the last row and the real final observations
    next_values[:, :-1] = values[:, 1:]
    next_values[:, -1] = agent.net.value(torch.as_tensor(np.stack([s.obs for s in states]), dtype=torch.float32))
    most = max(len(f) for f in finals)
    if most:
        padded = np.zeros((S, most, obs_dim), dtype=np.float32)  # (S, E_max, obs_dim), each seed's E_k first
        for k, f in enumerate(finals):
            if f:
                padded[k, :len(f)] = np.stack([x[2] for x in f])
        final_values = agent.net.value(torch.as_tensor(padded))  # (S, E_max)
        for k, f in enumerate(finals):
            if f:
                rows, cols, _ = zip(*f)
                next_values[k, list(rows), list(cols)] = final_values[k, :len(f)]
    return Rollout(buf_obs, buf_actions, log_probs, values, rewards, terminated, truncated, next_values)


def run_seeds_batched(env_id: str, agent: BatchedAgent, loop: OnPolicyConfig = OnPolicyConfig(), *,
                      show_progress: bool = True, desc: str = "training",
                      env_kwargs: dict | None = None) -> list[RunResult]:
    """The rollout loop (:func:`course.rollout.run_on_policy`, with the same ``loop``) for the S seeds of
    ``agent`` at once: collect, one update for all, evaluate each seed on its own environment
    (``eval_seed(seed)``) at the same steps as the unbatched loop. A seed whose evaluation reaches
    ``loop.stop_at`` keeps the result of that moment; the batch stops once every seed has."""
    n_envs, n_steps, total_steps = loop.n_envs, loop.n_steps, loop.total_steps
    env_kwargs = env_kwargs or {}
    seeds = agent.seeds
    envs = [make_vector_env(env_id, n_envs, seed, **env_kwargs) for seed in seeds]
    states = []
    for env, seed in zip(envs, seeds):
        obs, _ = env.reset()  # each sub-environment's first reset is seeded (make_vector_env)
        states.append(EnvState(obs))
        stagger(env, states[-1], loop.stagger, np.random.default_rng(seed))
    eval_envs = [make_env(env_id, seed=eval_seed(seed), **env_kwargs) for seed in seeds]
    episodes = [EpisodeLog(n_envs) for _ in seeds]
    logs: list[dict[str, list[float]]] = [{} for _ in seeds]
    evals: list[list[tuple[int, float, float]]] = [[] for _ in seeds]  # (step, return, train seconds)
    results: list[RunResult | None] = [None] * len(seeds)
    per_iteration = n_envs * n_steps
    iterations = total_steps // per_iteration
    last_step, next_eval = iterations * per_iteration, loop.eval_every
    train_seconds = update_seconds = 0.0
    done_steps = 0

    def on_step(k, t, rewards, ended):
        if results[k] is None:  # the environment step reached with row t, as run_on_policy counts them
            episodes[k].record(rewards, ended, done_steps + (t + 1) * n_envs)

    def finish(k, solved: bool) -> RunResult:
        steps, returns, clock = (list(x) for x in zip(*evals[k])) if evals[k] else ([], [], [])
        return RunResult(agent.seed_agent(k), np.array(episodes[k].returns), np.array(episodes[k].ends, dtype=np.int64),
                         np.array(steps, dtype=np.int64), np.array(returns), train_seconds, update_seconds,
                         steps[-1] if solved else None, clock[-1] if solved else None, None,
                         {key: list(v) for key, v in logs[k].items()}, clock)

    bar = progress(range(1, iterations + 1), desc=f"{desc}, {len(seeds)} seeds") if show_progress else None
    tick = time.perf_counter()
    for i in bar if bar is not None else range(1, iterations + 1):
        step = i * per_iteration
        rollout = collect_seeds(envs, states, n_steps, agent, on_step)
        done_steps = step  # the steps before the next rollout
        start = time.perf_counter()
        values = {key: v.tolist() for key, v in agent.update(rollout).items()}  # key -> S numbers
        update_seconds += time.perf_counter() - start
        for k in range(len(seeds)):
            if results[k] is None:
                for key, v in values.items():
                    logs[k].setdefault(key, []).append(v[k])
        if step < next_eval and step < min(total_steps, last_step):
            continue
        while next_eval <= step:
            next_eval += loop.eval_every
        train_seconds += time.perf_counter() - tick  # evaluations off the clock
        for k in range(len(seeds)):
            if results[k] is None:
                score = evaluate(agent.seed_agent(k).policy, eval_envs[k], loop.eval_episodes)
                evals[k].append((step, score, train_seconds))
                if loop.stop_at is not None and score >= loop.stop_at:
                    results[k] = finish(k, solved=True)
        tick = time.perf_counter()
        if all(r is not None for r in results):
            break
    train_seconds += time.perf_counter() - tick
    for env in (*envs, *eval_envs):
        env.close()
    if bar is not None:
        bar.close()
    return [r if r is not None else finish(k, solved=False) for k, r in enumerate(results)]
