"""What the trust boundary costs: a call into the student process versus the same call in-process.

    .venv/bin/python benchmarks/grader_proxy.py [--calls 500]

A script, not a test: it prints milliseconds per call and their ratio, measured side by side on the
machine at hand, for the calls the learning checks make thousands of times (the DQN and TD3 targets
on the course's 128x128 networks and a batch of 64) and for a loss whose gradient comes back; then
(``--learning``) each learning check's first training run, with the reference answer called in-process
and through the student process, with the check's own budget and seed.
"""

from __future__ import annotations

import argparse
import inspect
import time

import gymnasium as gym
import numpy as np
import torch

from course.networks import Actor, QNetwork, TwinCritic
from course.replay import Batch
from grader.judging.proxies import Functions
from grader.judging.studentproc import StudentProcess
from solutions import nb03_dqn, nb07_td3


def _batch(obs_dim: int, act_dim: int | None, n: int = 64) -> Batch:
    g = torch.Generator().manual_seed(0)
    action = torch.randint(0, 2, (n,), generator=g) if act_dim is None else torch.rand(n, act_dim, generator=g) * 2 - 1
    return Batch(torch.randn(n, obs_dim, generator=g), action, torch.randn(n, generator=g),
                 torch.randn(n, obs_dim, generator=g), (torch.rand(n, generator=g) < 0.1).float(),
                 torch.zeros(n))


def _time(fn, calls: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - t0) / calls * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=500)
    parser.add_argument("--learning", action="store_true", help="also time the learning checks' training runs")
    options = parser.parse_args()
    calls = options.calls
    torch.set_num_threads(1)
    space = gym.spaces.Box(-2.0, 2.0, (1,), np.float32)
    dqn_batch, td3_batch = _batch(4, None), _batch(3, 1)
    q_net, actor, critic = QNetwork(4, 2, (128, 128)), Actor(3, space, (128, 128)), TwinCritic(3, 1, (128, 128))
    eps = torch.randn(64, 1)
    std, clip, low, high = torch.tensor([0.4]), torch.tensor([1.0]), torch.tensor([-2.0]), torch.tensor([2.0])
    cases = [
        ("dqn_target (QNetwork 128x128, B=64)", nb03_dqn, "dqn_target", (q_net, dqn_batch, 0.99)),
        ("td3_target (Actor + TwinCritic 128x128, B=64)", nb07_td3, "td3_target",
         (td3_batch, actor, critic, 0.99, eps, std, clip, low, high)),
        ("dqn_loss + backward (QNetwork 128x128, B=64)", nb03_dqn, "dqn_loss",
         (q_net, dqn_batch, torch.randn(64))),
    ]
    print(f"{'call':48s} {'in-process':>11s} {'proxied':>9s} {'overhead':>9s} {'ratio':>6s}   ({calls} calls each)")
    for title, module, name, args in cases:
        fn = getattr(module, name)
        source = "import torch\nimport torch.nn.functional as F\n\n" + inspect.getsource(fn)
        student = StudentProcess(name, source, [], memory_mb=4096, cpu_s=600)
        student.start()
        student.begin_check(600)
        remote = getattr(Functions(student, lambda: 600.0), name)

        def run(f):
            out = f(*args)
            if name == "dqn_loss":
                out.backward()
            return out

        local_ms = _time(lambda: run(fn), calls)
        remote_ms = _time(lambda: run(remote), calls)
        student.stop()
        print(f"{title:48s} {local_ms:8.3f} ms {remote_ms:6.3f} ms {remote_ms - local_ms:6.3f} ms {remote_ms / local_ms:5.1f}x")
    if options.learning:
        learning_runs()


def learning_runs() -> None:
    from dataclasses import replace

    from course.ddpg import train_ddpg
    from course.dqn import DQN_LOOP, train_dqn
    from course.td3 import train_td3
    from grader.suites.continuous import PENDULUM, pendulum_loop
    from solutions import nb06_ddpg

    runs = {
        "dqn_target": (nb03_dqn, lambda t: train_dqn(
            "CartPole-v1", target=t, loss=nb03_dqn.dqn_loss, epsilon=nb03_dqn.linear_epsilon,
            loop=replace(DQN_LOOP, total_steps=10_000, stop_at=475.0), seed=1, show_progress=False)),
        "ddpg_critic_target": (nb06_ddpg, lambda t: train_ddpg(
            PENDULUM, ou_step=nb06_ddpg.ou_noise_step, soft_update=nb06_ddpg.soft_update, critic_target=t,
            actor_loss=nb06_ddpg.ddpg_actor_loss, loop=pendulum_loop(5_000), seed=0, show_progress=False)),
        "td3_target": (nb07_td3, lambda t: train_td3(
            PENDULUM, target=t, critic_loss=nb07_td3.twin_critic_loss, delay_rule=nb07_td3.update_actor_now,
            actor_loss=nb06_ddpg.ddpg_actor_loss, soft_update=nb06_ddpg.soft_update, loop=pendulum_loop(6_000), seed=0,
            show_progress=False)),
    }
    print(f"\n{'learning check (first seed)':48s} {'in-process':>11s} {'proxied':>9s} {'ratio':>6s}  solved at step")
    for name, (module, train) in runs.items():
        fn = getattr(module, name)
        student = StudentProcess(name, "import torch\n\n" + inspect.getsource(fn), [], memory_mb=4096, cpu_s=600)
        student.start()
        student.begin_check(600)
        t0 = time.perf_counter()
        here = train(fn)
        local_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        there = train(getattr(Functions(student, lambda: 6000.0), name))
        remote_s = time.perf_counter() - t0
        student.stop()
        same = np.array_equal(here.eval_returns, there.eval_returns)
        print(f"{name:48s} {local_s:9.1f} s {remote_s:7.1f} s {remote_s / local_s:5.2f}x  "
              f"{here.solved_step}{'' if same else '  (runs differ!)'}")


if __name__ == "__main__":
    main()
