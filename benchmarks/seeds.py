"""Seeds across cores and seeds batched: wall time of the same seeds one after the other, through
course.seeds.run_seeds, and (on-policy) through course.batched.

    .venv/bin/python benchmarks/seeds.py [--seeds 4] [--jobs N] [--steps 20000] [a2c dqn td3]
    .venv/bin/python benchmarks/seeds.py network          # baddbmm vs functional_call + vmap, 64 x 64
    .venv/bin/python benchmarks/seeds.py per-seed [--updates 40]   # batched cost per seed, S = 1, 4, 8, 16
    .venv/bin/python benchmarks/seeds.py nb09 nb10 [--scale 0.25]  # the notebooks' multi-seed experiments
    .venv/bin/python benchmarks/seeds.py stats [--seeds 10]        # batched vs unbatched: the same statistics?
                                            # (stats-a2c, stats-ppo: one algorithm)

``a2c``, ``dqn``, ``td3`` run twice, side by side in this process: ``COURSE_JOBS=1`` (the sequential
path) and ``--jobs`` workers (default: the cores). It prints both wall times, their ratio, and whether
the results agree bit for bit (they must: run_seeds promises the sequential numbers).

``per-seed`` times one update of an unbatched agent and of S batched seeds on the same rollout, and a
whole training run of one unbatched seed and of S batched seeds, interleaved so that both see the same
load, in CPU time (steadier than wall time on a shared machine), and prints the batched cost per seed
over one unbatched seed's. ``nb09``
and ``nb10`` time notebook 09's workers experiment (20 seeds x 3 settings) and notebook 10's epochs
experiment (10 seeds x 2 arms) sequentially, through run_seeds, batched (one batched run per setting)
and batched with the settings spread over run_seeds; ``--scale`` shrinks every run's steps (1: the full
mode's). ``stats`` compares the batched and the unbatched trainer's final returns over ``--seeds`` seeds.
On a loaded machine every time moves; compare ratios only within one run.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from course.a2c import A2C_LOOP, A2CAgent, A2CConfig, BatchedA2C, train_a2c, train_a2c_seeds  # noqa: E402
from course.batched_network import BatchedActorCritic, seed_networks  # noqa: E402
from course.dqn import DQN_LOOP, train_dqn  # noqa: E402
from course.envs import spaces  # noqa: E402
from course.ppo import PPO_LOOP, BatchedPPO, PPOAgent, PPOConfig, train_ppo, train_ppo_seeds  # noqa: E402
from course.replay import OffPolicyConfig  # noqa: E402
from course.rollout import EnvState, OnPolicyConfig, Rollout, RolloutBuffer, collect, make_vector_env  # noqa: E402
from course.seeds import default_jobs, run_seeds  # noqa: E402
from course.td3 import TD3Config, train_td3  # noqa: E402
from solutions import nb03_dqn, nb06_ddpg, nb07_td3, nb09_a2c_gae, nb10_ppo  # noqa: E402


def experiments(steps: int) -> dict:
    return {
        "a2c": lambda seed: train_a2c("CartPole-v1", advantages=nb09_a2c_gae.gae_advantages, loss=nb09_a2c_gae.a2c_loss,
                                      loop=replace(A2C_LOOP, total_steps=steps), seed=seed, show_progress=False),
        "dqn": lambda seed: train_dqn("CartPole-v1", target=nb03_dqn.dqn_target, loss=nb03_dqn.dqn_loss,
                                      epsilon=nb03_dqn.linear_epsilon, loop=replace(DQN_LOOP, total_steps=steps // 4),
                                      seed=seed, show_progress=False),
        "td3": lambda seed: train_td3(
            "Pendulum-v1", target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
            delay_rule=nb07_td3.update_actor_now, actor_loss=nb06_ddpg.ddpg_actor_loss, soft_update=nb06_ddpg.soft_update,
            config=TD3Config(), loop=OffPolicyConfig(total_steps=steps // 8), seed=seed, show_progress=False),
    }


def load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.1f} (1 min), {five:.1f} (5 min) on {os.cpu_count()} cores"


# ----------------------------------------------------------------------------- seeds batched (course.batched)

# A2C runs with A2CConfig()'s hyper-parameters; a PPO setting is (PPOConfig, loop), an A2C setting its loop


def a2c_seeds(seeds, loop: OnPolicyConfig):
    return train_a2c_seeds("CartPole-v1", seeds, advantages=nb09_a2c_gae.gae_advantages, loss=nb09_a2c_gae.a2c_loss,
                           loop=loop, show_progress=False)


def a2c_one(seed, loop: OnPolicyConfig):
    return train_a2c("CartPole-v1", advantages=nb09_a2c_gae.gae_advantages, loss=nb09_a2c_gae.a2c_loss, loop=loop,
                     seed=seed, show_progress=False)


def ppo_seeds(seeds, setting: tuple[PPOConfig, OnPolicyConfig]):
    config, loop = setting
    return train_ppo_seeds("CartPole-v1", seeds, ratio=nb10_ppo.probability_ratio,
                           surrogate=nb10_ppo.clipped_surrogate_loss, diagnostics=nb10_ppo.ppo_diagnostics,
                           config=config, loop=loop, show_progress=False)


def ppo_one(seed, setting: tuple[PPOConfig, OnPolicyConfig]):
    config, loop = setting
    return train_ppo("CartPole-v1", ratio=nb10_ppo.probability_ratio, surrogate=nb10_ppo.clipped_surrogate_loss,
                     diagnostics=nb10_ppo.ppo_diagnostics, config=config, loop=loop, seed=seed, show_progress=False)


def loop_of(setting) -> OnPolicyConfig:
    return setting[1] if isinstance(setting, tuple) else setting


def cpu() -> float:
    """CPU seconds of this process and of its waited-for children (run_seeds' workers): on a machine shared
    with other jobs a far steadier clock than wall time, which also counts the waits for a core."""
    t = os.times()
    return time.process_time() + t.children_user + t.children_system


def timed(fn, repeats: int) -> float:
    """CPU milliseconds per call of ``fn``, after one call to warm up."""
    fn()
    tick = cpu()
    for _ in range(repeats):
        fn()
    return (cpu() - tick) / repeats * 1e3


def network(repeats: int = 200) -> None:
    """One PPO minibatch step's network work (two 64 x 64 tanh MLPs, 256 observations, forward, backward) for
    S seeds: stacked parameters through torch.baddbmm (course.batched) vs torch.func.functional_call under vmap."""
    from torch.func import functional_call, vmap

    obs_space, act_space = spaces("CartPole-v1")
    print(f"network: forward + backward of actor and critic, minibatch 256, CPU ms per call ({load()})")
    for S in (2, 4, 8, 16):  # S = 1 runs nn.Linear's own kernel in course.batched_network
        nets = seed_networks(obs_space, act_space, PPOConfig(), range(S))
        batched = BatchedActorCritic(nets)
        template = nets[0]
        stacked = {name: p.detach().clone().requires_grad_() for name, p in zip(batched.names, batched.stacked)}
        obs, actions = torch.randn(S, 256, 4), torch.randint(0, 2, (S, 256))

        def by_baddbmm():
            (batched.dist(obs).log_prob(actions).mean(1) + batched.value(obs).pow(2).mean(1)).sum().backward()

        def one(params, o, a):
            logits = functional_call(template.actor, {k[6:]: v for k, v in params.items() if k.startswith("actor.")}, (o,))
            value = functional_call(template.critic, {k[7:]: v for k, v in params.items() if k.startswith("critic.")}, (o,))
            return torch.distributions.Categorical(logits=logits, validate_args=False).log_prob(a).mean() + value.pow(2).mean()

        def by_vmap():
            vmap(one)(stacked, obs, actions).sum().backward()

        times = {"baddbmm": [], "vmap": []}
        for _ in range(3):  # interleaved, the best of three: both see the same load
            times["baddbmm"].append(timed(by_baddbmm, repeats))
            times["vmap"].append(timed(by_vmap, repeats))
        a, b = min(times["baddbmm"]), min(times["vmap"])
        print(f"  S = {S:2d}: baddbmm {a:.2f} ms, functional_call + vmap {b:.2f} ms, ratio vmap / baddbmm {b / a:.2f}")


def one_rollout(agent, loop: OnPolicyConfig):
    """One real CartPole rollout of ``agent`` (N x T steps), cloned out of the reused buffer."""
    envs = make_vector_env("CartPole-v1", loop.n_envs, 0)
    state = EnvState(envs.reset()[0])
    buffer = RolloutBuffer(loop.n_steps, loop.n_envs, 4)
    rollout = collect(envs, state, buffer, agent.act, agent.value, agent.to_env)
    envs.close()
    return Rollout(*(x.clone() for x in rollout))


def per_seed(updates: int, repeats: int) -> None:
    """Batched cost per seed over one unbatched seed's, S = 1, 4, 8, 16, for A2C and PPO on CartPole: one
    update alone (the issue's table), and a whole training run of ``updates`` updates (environments included)."""
    a2c_loop = replace(A2C_LOOP, total_steps=updates * 128, eval_every=10 ** 9, eval_episodes=1)
    ppo_loop = replace(PPO_LOOP, total_steps=updates * 256, eval_every=10 ** 9, eval_episodes=1)
    env_spaces = spaces("CartPole-v1")
    cases = {
        "A2C": (lambda: A2CAgent(*env_spaces, advantages=nb09_a2c_gae.gae_advantages, loss=nb09_a2c_gae.a2c_loss),
                lambda S: BatchedA2C(env_spaces, A2CConfig(), range(S), advantages=nb09_a2c_gae.gae_advantages,
                                     loss=nb09_a2c_gae.a2c_loss),
                a2c_one, a2c_seeds, a2c_loop),
        "PPO": (lambda: PPOAgent(*env_spaces, ratio=nb10_ppo.probability_ratio, surrogate=nb10_ppo.clipped_surrogate_loss,
                                 diagnostics=nb10_ppo.ppo_diagnostics, total_steps=ppo_loop.total_steps),
                lambda S: BatchedPPO(env_spaces, PPOConfig(), range(S), ratio=nb10_ppo.probability_ratio,
                                     surrogate=nb10_ppo.clipped_surrogate_loss, diagnostics=nb10_ppo.ppo_diagnostics,
                                     total_steps=ppo_loop.total_steps),
                ppo_one, ppo_seeds, (PPOConfig(), ppo_loop)),
    }
    print(f"per-seed cost of the batched trainer, CPU time, CartPole ({load()})")
    for name, (make_one, make_batched, train_one, train_batched, config) in cases.items():
        alone_agent = make_one()
        loop = loop_of(config)
        rollout = one_rollout(alone_agent, loop)
        n = repeats if name == "A2C" else max(1, repeats // 20)  # PPO's update is M = 20 minibatch steps
        print(f"  {name} (N = {loop.n_envs}, T = {loop.n_steps}; training runs of {updates} updates):")
        for S in (1, 4, 8, 16):
            batched_agent = make_batched(S)
            stacked = Rollout(*(x.expand(S, *x.shape).clone() for x in rollout))  # (S, T, N, ...)
            alone, together, run_alone, run_together = [], [], [], []
            for _ in range(2):  # interleaved, the best of two: both see the same load
                alone.append(timed(lambda: alone_agent.update(rollout), n))
                together.append(timed(lambda: batched_agent.update(stacked), n))
                tick = cpu()
                train_one(0, config)
                run_alone.append(cpu() - tick)
                tick = cpu()
                train_batched(list(range(S)), config)
                run_together.append(cpu() - tick)
            a, b, ra, rb = min(alone), min(together), min(run_alone), min(run_together)
            print(f"    S = {S:2d}: update {b:7.2f} ms for {S:2d} seeds = {b / S:6.2f} ms per seed-update, "
                  f"{b / S / a:.2f} x one seed's {a:.2f} ms; whole run per seed {rb / S / ra:.2f} x one seed's "
                  f"{ra:.2f} CPU-s")


def notebook_experiments(name: str, scale: float, jobs: int) -> None:
    """Notebook 09's workers experiment or notebook 10's epochs experiment: sequential, run_seeds, batched
    (each setting's seeds in one batched run), batched with the settings on run_seeds."""
    if name == "nb09":
        n_updates, T = max(1, round(300 * scale)), A2C_LOOP.n_steps
        settings = {"16 workers": replace(A2C_LOOP, n_envs=16, total_steps=n_updates * 16 * T, eval_every=10 ** 9),
                    "1 worker, same updates": replace(A2C_LOOP, n_envs=1, total_steps=n_updates * T,
                                                      eval_every=10 ** 9),
                    "1 worker, same interactions": replace(A2C_LOOP, n_envs=1, total_steps=n_updates * 16 * T,
                                                           eval_every=10 ** 9)}
        n_seeds, one, batch = 20, a2c_one, a2c_seeds
    else:
        total = max(256, round(60_000 * scale))
        loop = replace(PPO_LOOP, total_steps=total, eval_every=10 ** 9)
        settings = {"M = 10": (PPOConfig(n_epochs=10, batch_size=64), loop), "M = 1": (PPOConfig(n_epochs=1), loop)}
        n_seeds, one, batch = 10, ppo_one, ppo_seeds
    tasks = [(k, s) for k in settings for s in range(n_seeds)]
    print(f"{name}: {len(settings)} settings x {n_seeds} seeds, steps x {scale} of the full mode's ({load()})")
    runs = {
        "sequential": lambda: run_seeds(lambda t: one(t[1], settings[t[0]]), tasks, jobs=1, show_progress=False),
        f"run_seeds, {jobs} jobs": lambda: run_seeds(lambda t: one(t[1], settings[t[0]]), tasks, jobs=jobs,
                                                     show_progress=False),
        "batched": lambda: [r for k in settings for r in batch(list(range(n_seeds)), settings[k])],
        f"batched, settings on run_seeds ({jobs} jobs)": lambda: [
            r for rs in run_seeds(lambda k: batch(list(range(n_seeds)), settings[k]), list(settings), jobs=jobs,
                                  show_progress=False) for r in rs],
    }
    times, cpus = {}, {}
    for label, fn in runs.items():
        tick, cpu_tick = time.perf_counter(), cpu()
        fn()
        times[label], cpus[label] = time.perf_counter() - tick, cpu() - cpu_tick
    for label in runs:
        print(f"  {label:44s} wall {times[label]:7.1f} s = {times[label] / times['sequential']:.2f} of sequential; "
              f"CPU {cpus[label]:7.1f} s = {cpus[label] / cpus['sequential']:.2f} of sequential")
    print(f"  ({load()} at the end)")


def stats(n_seeds: int, jobs: int, only: str | None = None) -> None:
    """Batched vs unbatched (run_seeds over course.a2c / course.ppo) on CartPole at about notebook 09's and
    10's fast-mode budgets: the final evaluation return (5 episodes) and the training return over the last
    third, per seed; their median and spread."""
    cases = {"A2C": (a2c_one, a2c_seeds, replace(A2C_LOOP, total_steps=150 * 128, eval_every=10 ** 9)),
             "PPO": (ppo_one, ppo_seeds, (PPOConfig(), replace(PPO_LOOP, total_steps=24_000, eval_every=10 ** 9)))}
    print(f"batched vs unbatched, {n_seeds} seeds each, CartPole ({load()})")
    for name, (one, batch, config) in cases.items():
        if only is not None and name.lower() != only:
            continue
        total_steps = loop_of(config).total_steps
        late = np.linspace(total_steps * 2 / 3, total_steps, 50).astype(int)
        unbatched = run_seeds(lambda s: one(s, config), range(n_seeds), jobs=jobs, show_progress=False)
        batched = batch(list(range(n_seeds)), config)
        print(f"  {name}, {total_steps} steps:")
        summary = {}
        for label, rs in (("unbatched", unbatched), ("batched", batched)):
            final = np.array([r.eval_returns[-1] for r in rs])
            train = np.array([r.returns_on_grid(late).mean() for r in rs])
            for what, v in (("final evaluation return", final), ("training return, last third", train)):
                summary.setdefault(what, []).append(v)
                q10, q25, q50, q75, q90 = np.percentile(v, [10, 25, 50, 75, 90])
                print(f"    {label:9s} {what:28s} median {q50:6.1f}, IQR [{q25:6.1f}, {q75:6.1f}], "
                      f"10-90% [{q10:6.1f}, {q90:6.1f}], per seed {np.round(v).astype(int).tolist()}")
        for what, (a, b) in summary.items():
            gap, se, p = median_gap(a, b)
            print(f"    {what}: unbatched minus batched medians {gap:+.1f}, its standard error {se:.1f}, "
                  f"permutation p = {p:.2f} (the same distribution: p well above 0.05, the gap within 2 SE)")


def median_gap(a: np.ndarray, b: np.ndarray, permutations: int = 20_000) -> tuple[float, float, float]:
    """median(a) - median(b); its standard error from the seeds' spread (each median's 1.25 std / sqrt(n));
    and the two-sided permutation p-value of that gap (the seeds' labels shuffled)."""
    gap = float(np.median(a) - np.median(b))
    se = float(np.hypot(1.25 * a.std(ddof=1) / np.sqrt(len(a)), 1.25 * b.std(ddof=1) / np.sqrt(len(b))))
    pooled, rng = np.concatenate([a, b]), np.random.default_rng(0)
    shuffled = np.stack([rng.permutation(pooled) for _ in range(permutations)])
    gaps = np.median(shuffled[:, :len(a)], axis=1) - np.median(shuffled[:, len(a):], axis=1)
    return gap, se, float(np.mean(np.abs(gaps) >= abs(gap)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("names", nargs="*", default=["a2c", "dqn", "td3"])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--jobs", type=int, default=default_jobs())
    parser.add_argument("--steps", type=int, default=20_000, help="A2C's steps; DQN gets a quarter, TD3 an eighth")
    parser.add_argument("--updates", type=int, default=40, help="per-seed: updates per run")
    parser.add_argument("--repeats", type=int, default=200, help="per-seed: A2C updates timed (PPO: a 20th)")
    parser.add_argument("--scale", type=float, default=1.0, help="nb09/nb10: fraction of the full mode's steps")
    args = parser.parse_args()
    torch.set_num_threads(1)
    found = experiments(args.steps)
    print(f"{args.seeds} seeds, {args.jobs} workers")
    for name in args.names:
        if name == "network":
            network()
            continue
        if name == "per-seed":
            per_seed(args.updates, args.repeats)
            continue
        if name in ("nb09", "nb10"):
            notebook_experiments(name, args.scale, args.jobs)
            continue
        if name.startswith("stats"):  # stats: A2C and PPO; stats-a2c, stats-ppo: one of them
            stats(args.seeds, args.jobs, name.partition("-")[2] or None)
            continue
        times, results = {}, {}
        for jobs in (1, args.jobs):
            tick = time.perf_counter()
            results[jobs] = run_seeds(found[name], range(args.seeds), jobs=jobs, show_progress=False)
            times[jobs] = time.perf_counter() - tick
        same = all(np.array_equal(a.eval_returns, b.eval_returns) and np.array_equal(a.episode_returns, b.episode_returns)
                   for a, b in zip(results[1], results[args.jobs]))
        print(f"{name}: sequential {times[1]:.1f} s, {args.jobs} workers {times[args.jobs]:.1f} s, "
              f"ratio {times[args.jobs] / times[1]:.2f}; results bit for bit equal: {same}")


if __name__ == "__main__":
    main()
