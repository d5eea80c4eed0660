"""The course's DQN and TD3 against Stable-Baselines3, side by side on this machine.

    .venv/bin/python benchmarks/vs_sb3.py dqn --seeds 0 1 2     # CartPole-v1, SB3: zoo settings, 50k steps
    .venv/bin/python benchmarks/vs_sb3.py td3 --seeds 0 1 2     # Pendulum-v1, SB3: zoo settings, 20k steps
    .venv/bin/python benchmarks/vs_sb3.py a2c --seeds 0 1 2     # CartPole-v1, SB3: zoo settings (8 envs), 500k steps
    .venv/bin/python benchmarks/vs_sb3.py ppo --seeds 0 1 2     # CartPole-v1, both: zoo settings (8 envs), 100k steps
    .venv/bin/python benchmarks/vs_sb3.py sac --seeds 0 1 2     # Pendulum-v1, SB3: zoo settings, 20k steps

Needs the `bench` extra (``.venv/bin/pip install -e ".[test,bench]"``). A script,
not a test: it prints wall times and their ratio, which depend on the machine.
For each seed it runs the course's agent (reference solutions, default
configuration) and then SB3's, one after the other in the same process, both
with ``torch.set_num_threads(--threads)``. Both use the protocol of
``benchmarks/sb3_runs.py``: every 1000 steps the deterministic policy plays 10
evaluation episodes on a separately seeded environment, evaluation time is kept
off the training clock, and the whole budget is trained (no early stop), so
"final" is the evaluation after the last update; "final (100)" is one more
evaluation after training, 100 episodes from the same start states for both.
The start states change with the seed (some seeds' are harder for every policy), so
the last line pairs the two sides seed by seed: final (100), course minus SB3.
The course's TD3 trains for SB3's budget (20k steps) here, not for its own
default (``OffPolicyConfig.total_steps``), so that final returns compare like with like;
the course's DQN keeps its own 20k (SB3's zoo budget is 50k), its target being
the time to 475 only.

``--config key=value ...`` overrides the course's DQNConfig / TD3Config fields
(``--config hidden=64,64 gamma=0.98``), for trying settings side by side; a key
naming a field of the loop's config (``OffPolicyConfig``: ``batch_size=256 learning_starts=100``;
``OnPolicyConfig``: ``n_envs=8``) goes to the loop.
To time the threshold alone, shorten both budgets: ``--config total_steps=7000 --sb3-steps 7000``
(neither SAC nor TD3 schedules anything on the budget, so the run up to the threshold is unchanged;
the final returns are then not the target's).

The course's A2C keeps its own budget (100k steps, 16 workers x 8 steps); SB3's A2C runs the zoo's 500k
(``--sb3-steps`` shortens it). Target (issue 10): the course A2C reaches 475 in <= 1/3 of SB3's training
time, with an equal or better final return.

The course's PPO (``PPOConfig()``, RL-Zoo's CartPole settings) and SB3's PPO with the same settings, both
100k steps. Target (issue 13): the course PPO reaches 475 in <= 1/3 of SB3's training time, with an equal or
better final return.

The course's SAC trains for SB3's budget (20k steps), like TD3. Target (issue 12): the course SAC reaches -200
in <= 1/5 of SB3's training time, with an equal or better final return. ``--sb3-units`` runs the course's SAC
with SB3's two unit conventions (critics and target entropy on actions scaled to [-1, 1]; the course's are the
environment's units); with SB3's settings as well, ``--sb3-units --config hidden=256,256 batch_size=256
learning_starts=100 tau=0.005``, it is SB3's algorithm in the course's code.

What it reports, and the targets. Wall time to a threshold on three seeds was the old target; it is noise
(one PPO run gave a ratio of 0.56, another 0.29), and at identical settings both sides pay for the same
torch operations. So, over >= 10 seeds (the default ``--seeds`` is 0..9), paired by seed:

(a) ``--cpu-per-step N``: CPU seconds per environment step at IDENTICAL settings (``IDENTICAL``: PPO as the
    zoo's CartPole entry on both sides; SAC as SB3's Pendulum settings, the course's SAC with SB3's units,
    256 x 256, batch 256, 100 random steps, tau 0.005), ``N`` steps each, no evaluation, the process's CPU
    clock around the whole run (``time.process_time``, so a loaded machine moves it less than wall time),
    after one unmeasured warm-up run of each side (torch's first calls would otherwise land on whichever side
    runs first: 2.3x on a first 2048-step PPO run).
    Target: the course <= 0.9 of SB3's, median of the per-seed ratios.
(b) the median training time to the threshold and its spread (quartiles; a seed that never reaches it
    counts as infinitely slow), each side at its own settings;
(c) the paired final (100) return difference, course minus SB3, with a two-sided sign test (exact binomial
    on the seeds that are not ties): whether one side is ahead more often than chance.
Each side runs at its own settings for (b) and (c), as above; the notebooks say why theirs differ.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))  # sb3_runs, next to this file
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # the repository: course/, solutions/

from sb3_runs import (FINAL_EPISODES, FINAL_SEED_OFFSET, ZOO_TD3_PENDULUM, RunResult,  # noqa: E402
                      sb3_a2c_cartpole, sb3_dqn_cartpole, sb3_ppo_cartpole, sb3_td3_pendulum)

from course.a2c import A2C_LOOP, A2CConfig, train_a2c  # noqa: E402
from course.dqn import DQN_LOOP, DQNConfig, train_dqn  # noqa: E402
from course.envs import spaces  # noqa: E402
from course.loop import RunResult as CourseRun  # noqa: E402
from course.loop import evaluate  # noqa: E402
from course.ppo import PPO_LOOP, PPOConfig, train_ppo  # noqa: E402
from course.replay import OffPolicyConfig, run_off_policy  # noqa: E402
from course.sac import SACAgent, SACConfig  # noqa: E402
from course.td3 import TD3Config, train_td3  # noqa: E402
from solutions import nb03_dqn, nb06_ddpg, nb07_td3, nb08_sac, nb09_a2c_gae, nb10_ppo  # noqa: E402

EVAL = dict(eval_every=1_000, eval_episodes=10)


def course_dqn(seed: int, overrides: dict, threshold: float = 475.0) -> RunResult:
    loop, overrides = _loop_and_rest(overrides, DQN_LOOP)
    r = train_dqn("CartPole-v1", target=nb03_dqn.dqn_target, loss=nb03_dqn.dqn_loss, epsilon=nb03_dqn.linear_epsilon,
                  config=replace(DQNConfig(), **overrides), loop=loop, seed=seed, show_progress=False)
    return _as_result("CartPole-v1", seed, r, threshold)


def _loop_and_rest(overrides: dict, loop, **defaults):
    """The loop's configuration for a run (``loop`` with ``defaults``, such as SB3's budget, the shared
    evaluation protocol, and any override naming a field of it), and the overrides left for the agent's config."""
    loop_fields = {f.name for f in fields(loop)}
    loop = replace(loop, **{**defaults, **EVAL, **{k: v for k, v in overrides.items() if k in loop_fields}})
    return loop, {k: v for k, v in overrides.items() if k not in loop_fields}


def course_td3(seed: int, overrides: dict, threshold: float = -200.0) -> RunResult:
    loop, overrides = _loop_and_rest(overrides, OffPolicyConfig(), total_steps=ZOO_TD3_PENDULUM["n_timesteps"])
    r = train_td3("Pendulum-v1", target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
                  delay_rule=nb07_td3.update_actor_now, actor_loss=nb06_ddpg.ddpg_actor_loss,
                  soft_update=nb06_ddpg.soft_update, config=replace(TD3Config(), **overrides), loop=loop,
                  seed=seed, show_progress=False)
    return _as_result("Pendulum-v1", seed, r, threshold)


def course_a2c(seed: int, overrides: dict, threshold: float = 475.0) -> RunResult:
    loop, overrides = _loop_and_rest(overrides, A2C_LOOP)
    r = train_a2c("CartPole-v1", advantages=nb09_a2c_gae.gae_advantages, loss=nb09_a2c_gae.a2c_loss,
                  config=replace(A2CConfig(), **overrides), loop=loop, seed=seed, show_progress=False)
    return _as_result("CartPole-v1", seed, r, threshold)


def course_ppo(seed: int, overrides: dict, threshold: float = 475.0) -> RunResult:
    loop, overrides = _loop_and_rest(overrides, PPO_LOOP)
    r = train_ppo("CartPole-v1", ratio=nb10_ppo.probability_ratio, surrogate=nb10_ppo.clipped_surrogate_loss,
                  config=replace(PPOConfig(), **overrides), loop=loop, seed=seed, show_progress=False)
    return _as_result("CartPole-v1", seed, r, threshold)


# rl-baselines3-zoo, hyperparams/sac.yml, entry `Pendulum-v1`: 20k steps, learning rate 1e-3; everything else
# is SB3's SAC default (256 x 256, batch 256, buffer 1e6, 100 random steps, tau 0.005, ent_coef "auto").
ZOO_SAC_PENDULUM = {"n_timesteps": 20_000, "policy": "MlpPolicy", "learning_rate": 1e-3}


class _UnitActionCritic(torch.nn.Module):
    """A twin critic that sees actions rescaled from the box to [-1, 1], as SB3's critics do (SB3 stores
    and learns on the squashed action before it is scaled to the box); the parameters are the wrapped
    critic's, so its optimizer and the soft update are unchanged."""

    def __init__(self, critic: torch.nn.Module, center: torch.Tensor, half_width: torch.Tensor):
        super().__init__()
        self.inner = critic
        self.register_buffer("center", center)
        self.register_buffer("half_width", half_width)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.inner(obs, (action - self.center) / self.half_width)


def course_sac(seed: int, overrides: dict, threshold: float = -200.0, sb3_units: bool = False) -> RunResult:
    loop, overrides = _loop_and_rest(overrides, OffPolicyConfig(), total_steps=ZOO_SAC_PENDULUM["n_timesteps"])
    return _as_result("Pendulum-v1", seed, _course_sac_run(seed, overrides, loop, sb3_units), threshold)


def _course_sac_run(seed: int, overrides: dict, loop: OffPolicyConfig, sb3_units: bool = False) -> CourseRun:
    """``sb3_units``: the course's SAC with SB3's two unit conventions, which its own (environment units,
    as notebook 08 teaches) differ from: the critics see actions in [-1, 1], and the target entropy -dim(A)
    is meant for [-1, 1] actions, i.e. -dim(A) + sum_j log half_width_j for the environment's actions."""
    env_id = "Pendulum-v1"
    overrides = {k: v for k, v in overrides.items() if k not in {f.name for f in fields(OffPolicyConfig)}}
    observation_space, action_space = spaces(env_id)
    config = replace(SACConfig(), **overrides)
    center = torch.as_tensor((action_space.high + action_space.low) / 2, dtype=torch.float32)
    half_width = torch.as_tensor((action_space.high - action_space.low) / 2, dtype=torch.float32)
    if sb3_units:
        if "target_entropy" in overrides:
            raise ValueError("--sb3-units sets the target entropy; leave target_entropy out of --config")
        config = replace(config, target_entropy=float(-action_space.shape[0] + torch.log(half_width).sum()))
    agent = SACAgent(observation_space, action_space, sample=nb08_sac.squashed_gaussian_sample,
                     target=nb08_sac.soft_target, actor_loss=nb08_sac.sac_actor_loss,
                     temperature_loss=nb08_sac.temperature_loss, soft_update=nb06_ddpg.soft_update,
                     config=config, seed=seed)
    if sb3_units:
        agent.critic = _UnitActionCritic(agent.critic, center, half_width)
        agent.critic_target = _UnitActionCritic(agent.critic_target, center, half_width)
    return run_off_policy(env_id, agent, loop, seed=seed, show_progress=False)


def sb3_sac_pendulum(seed: int, total_steps: int = 20_000, eval_every: int = 1_000, eval_episodes: int = 10,
                     threshold: float = -200.0, threads: int | None = None) -> RunResult:
    from sb3_runs import _run, _zoo_kwargs
    from stable_baselines3 import SAC
    from stable_baselines3.common.env_util import make_vec_env

    if threads is not None:
        torch.set_num_threads(threads)
    env = make_vec_env("Pendulum-v1", n_envs=1, seed=seed)
    model = SAC(ZOO_SAC_PENDULUM["policy"], env, seed=seed, verbose=0, device="cpu", **_zoo_kwargs(ZOO_SAC_PENDULUM))
    return _run(model, "Pendulum-v1", seed, total_steps, eval_every, eval_episodes, threshold)


def _as_result(env_id: str, seed: int, run: CourseRun, threshold: float) -> RunResult:
    """A course run in sb3_runs' format, with its policy's final 100-episode return."""
    final_100 = evaluate(run.agent.policy, env_id, FINAL_EPISODES, seed=seed + FINAL_SEED_OFFSET)
    return RunResult("course", seed, run.first_step_above(threshold), run.seconds_to(threshold),
                     float(run.eval_returns[-1]), run.train_seconds,
                     list(zip(map(int, run.eval_steps), map(float, run.eval_returns))), final_100)


def _override(text: str) -> tuple[str, object]:
    """``key=value`` -> (key, value): ints, floats, booleans and comma-separated tuples of ints."""
    key, value = text.split("=", 1)
    if "," in value:
        return key, tuple(int(v) for v in value.split(",") if v)
    if value in ("True", "False"):
        return key, value == "True"
    try:
        return key, int(value)
    except ValueError:
        return key, float(value)


def _seconds(results: list[RunResult]) -> list[float]:
    return [math.inf if r.seconds_to_threshold is None else r.seconds_to_threshold for r in results]


def quartiles(x: list[float]) -> tuple[float, float, float]:
    """The 25th, 50th and 75th percentiles (inclusive method; infinities sort last)."""
    if len(x) < 2:
        return (x[0],) * 3
    q1, q2, q3 = statistics.quantiles(sorted(x), n=4, method="inclusive") if all(map(math.isfinite, x)) else \
        _quartiles_with_inf(sorted(x))
    return q1, q2, q3


def _quartiles_with_inf(x: list[float]) -> tuple[float, float, float]:
    n = len(x)

    def at(q):  # linear interpolation between order statistics, infinite if either neighbour is
        pos = q * (n - 1)
        lo, hi = math.floor(pos), math.ceil(pos)
        if not (math.isfinite(x[lo]) and math.isfinite(x[hi])):
            return math.inf
        return x[lo] + (x[hi] - x[lo]) * (pos - lo)

    return at(0.25), at(0.5), at(0.75)


def sign_test(diffs: list[float]) -> tuple[int, int, float]:
    """(ahead, behind, p): the seeds where the first side is ahead and behind (ties dropped) and the
    two-sided exact binomial p-value of that split under 'either side is ahead with probability 1/2'."""
    ahead, behind = sum(d > 0 for d in diffs), sum(d < 0 for d in diffs)
    n, k = ahead + behind, min(ahead, behind)
    if n == 0:
        return 0, 0, 1.0
    p = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return ahead, behind, min(1.0, 2 * p)


# (a): identical settings on both sides, by algorithm: the course's config overrides (agent and loop), and
# whether the course's SAC takes SB3's unit conventions. PPOConfig() and PPO_LOOP are the zoo's CartPole entry.
IDENTICAL = {
    "ppo": ({}, {}),
    "sac": ({"hidden": (256, 256), "batch_size": 256, "learning_starts": 100, "tau": 0.005}, {"sb3_units": True}),
}


def cpu_per_step(algo: str, seed: int, steps: int, threads: int) -> tuple[float, float]:
    """CPU seconds per environment step of the course and of SB3, one run each of ``steps`` steps at
    identical settings, without evaluations."""
    overrides, extra = IDENTICAL[algo]
    tick = time.process_time()
    if algo == "ppo":
        loop = replace(PPO_LOOP, total_steps=steps, eval_every=10 ** 9, eval_episodes=1)
        train_ppo("CartPole-v1", ratio=nb10_ppo.probability_ratio, surrogate=nb10_ppo.clipped_surrogate_loss,
                  config=PPOConfig(), loop=loop, seed=seed, show_progress=False)
    else:
        _course_sac_run(seed, overrides, replace(OffPolicyConfig(), **{k: v for k, v in overrides.items()
                                                                     if k in {f.name for f in fields(OffPolicyConfig)}},
                                                 total_steps=steps, eval_every=10 ** 9, eval_episodes=1), **extra)
    course = (time.process_time() - tick) / steps
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.env_util import make_vec_env
    from sb3_runs import ZOO_PPO_CARTPOLE, _zoo_kwargs

    torch.set_num_threads(threads)
    tick = time.process_time()
    if algo == "ppo":
        env = make_vec_env("CartPole-v1", n_envs=ZOO_PPO_CARTPOLE["n_envs"], seed=seed)
        kwargs = {k: v for k, v in _zoo_kwargs(ZOO_PPO_CARTPOLE).items() if k != "n_envs"}
        lr, clip = kwargs.pop("learning_rate"), kwargs.pop("clip_range")
        model = PPO("MlpPolicy", env, seed=seed, verbose=0, device="cpu", learning_rate=lambda r: r * lr,
                    clip_range=lambda r: r * clip, **kwargs)
    else:
        env = make_vec_env("Pendulum-v1", n_envs=1, seed=seed)
        model = SAC("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **_zoo_kwargs(ZOO_SAC_PENDULUM))
    model.learn(total_timesteps=steps)
    env.close()
    return course, (time.process_time() - tick) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("algo", choices=["dqn", "td3", "a2c", "ppo", "sac"])
    parser.add_argument("--sb3-steps", type=int, default=None,
                        help="a2c, td3, sac: SB3's budget (default: the zoo's)")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads for both")
    parser.add_argument("--config", nargs="*", default=[], metavar="KEY=VALUE",
                        help="override fields of the course's agent config (DQNConfig, TD3Config, ...) "
                             "or of its loop's (OffPolicyConfig, OnPolicyConfig)")
    parser.add_argument("--only", choices=["course", "sb3"], help="run one side only")
    parser.add_argument("--sb3-units", action="store_true",
                        help="sac: the course's SAC with SB3's unit conventions (critic and target entropy "
                             "on actions in [-1, 1]; see course_sac)")
    parser.add_argument("--cpu-per-step", type=int, metavar="N",
                        help="ppo, sac: (a) only, CPU seconds per environment step at identical settings, N steps a run")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    if args.cpu_per_step:
        if args.algo not in IDENTICAL:
            parser.error(f"--cpu-per-step: identical settings are defined for {', '.join(IDENTICAL)} only")
        ratios = []
        cpu_per_step(args.algo, 10 ** 6, 512, args.threads)  # warm-up, unmeasured: torch's first calls cost either side
        for seed in args.seeds:
            ours, theirs = cpu_per_step(args.algo, seed, args.cpu_per_step, args.threads)
            ratios.append(ours / theirs)
            print(f"seed {seed}: CPU ms per environment step, course {1e3 * ours:.3f}, sb3 {1e3 * theirs:.3f}, "
                  f"ratio {ours / theirs:.3f}", flush=True)
        q1, q2, q3 = quartiles(ratios)
        print(f"(a) CPU per step, course / sb3 at identical settings, over {len(ratios)} seeds: median {q2:.3f} "
              f"(quartiles {q1:.3f}-{q3:.3f}); target <= 0.9: {'met' if q2 <= 0.9 else 'NOT met'}")
        return
    overrides = dict(map(_override, args.config))
    ours, theirs = {"dqn": (course_dqn, sb3_dqn_cartpole), "td3": (course_td3, sb3_td3_pendulum),
                    "a2c": (course_a2c, sb3_a2c_cartpole), "ppo": (course_ppo, sb3_ppo_cartpole),
                    "sac": (course_sac, sb3_sac_pendulum)}[args.algo]
    sb3_kwargs = {"total_steps": args.sb3_steps} if args.algo in ("a2c", "td3", "sac") and args.sb3_steps else {}
    course_kwargs = {"sb3_units": True} if args.sb3_units else {}
    if args.sb3_units and args.algo != "sac":
        parser.error("--sb3-units is for sac")
    sides = (("course", lambda seed: ours(seed, overrides, **course_kwargs)),
             ("sb3", lambda seed: theirs(seed, threads=args.threads, **sb3_kwargs)))

    results: dict[str, list[RunResult]] = {"course": [], "sb3": []}
    for seed in args.seeds:
        for name, run in sides:
            if args.only not in (None, name):
                continue
            r = run(seed)
            results[name].append(r)
            secs = "never" if r.seconds_to_threshold is None else f"{r.seconds_to_threshold:6.1f} s"
            print(f"{name:>6} seed {seed}: threshold reached at step {r.steps_to_threshold} after {secs} "
                  f"of training; final return {r.final_return:7.1f}, final (100) {r.final_return_100:7.1f}; "
                  f"{r.curve[-1][0]} steps in {r.train_seconds:.1f} s", flush=True)

    print()
    results = {name: rs for name, rs in results.items() if rs}
    for name, rs in results.items():
        q1, q2, q3 = quartiles(_seconds(rs))
        reached = sum(r.seconds_to_threshold is not None for r in rs)
        print(f"{name:>6}: (b) time to threshold, median {q2:.1f} s (quartiles {q1:.1f}-{q3:.1f}), reached by "
              f"{reached} of {len(rs)} seeds; median final return {statistics.median(r.final_return for r in rs):.1f}, "
              f"median final (100) {statistics.median(r.final_return_100 for r in rs):.1f}")
    if len(results) == 2:
        med = {name: quartiles(_seconds(rs))[1] for name, rs in results.items()}
        if math.isfinite(med["sb3"]) and med["sb3"] > 0:
            print(f"        ratio of the medians, course / sb3 (time to threshold): {med['course'] / med['sb3']:.3f}")
        # a seed's final (100) episodes start from the same states for both sides, so the per-seed
        # difference compares the policies on equal terms; between seeds, the start states differ
        diffs = [c.final_return_100 - s.final_return_100 for c, s in zip(results["course"], results["sb3"])]
        ahead, behind, p = sign_test(diffs)
        print("(c) final (100), course - sb3, per seed: " + ", ".join(f"{d:+.1f}" for d in diffs)
              + f"; median {statistics.median(diffs):+.1f}; course ahead on {ahead}, behind on {behind}, "
              f"tied on {len(diffs) - ahead - behind}; sign test p = {p:.3f}")

if __name__ == "__main__":
    main()
