"""The proxy between the judge and the student process: what a check sees is what the student's
function did, no more and no less, and nothing the student process sends can do more than fail.

These tests start student processes directly (no judge, no pytest around them)."""

from __future__ import annotations

import inspect
import math
import textwrap
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest
import torch

from course.dqn import DQN_LOOP, train_dqn
from course.networks import Actor, QNetwork, TwinCritic
from course.replay import Batch, OffPolicyConfig
from course.td3 import TD3Config, train_td3
from grader.judging.protocol import CheckTimeout, StudentError
from grader.judging.proxies import Functions
from grader.judging.studentproc import StudentProcess
from solutions import nb03_dqn, nb06_ddpg, nb07_td3


def _remote(source: str, name: str, imports=("import numpy as np", "import torch"), cpu_s: float = 30,
            wall_s: float | None = None):
    student = StudentProcess(name, textwrap.dedent(source), list(imports), memory_mb=3072, cpu_s=cpu_s)
    event = student.start()
    assert event["event"] == "loaded", event
    student.begin_check(cpu_s)
    wall = 10 * cpu_s if wall_s is None else wall_s
    return student, getattr(Functions(student, lambda: wall), name)


@pytest.fixture
def remote():
    started = []

    def make(source, name, **kw):
        student, fn = _remote(source, name, **kw)
        started.append(student)
        return fn

    yield make
    for s in started:
        s.stop()


def _batch(n=8, obs_dim=4, discrete=True):
    g = torch.Generator().manual_seed(0)
    action = torch.randint(0, 2, (n,), generator=g) if discrete else torch.rand(n, 1, generator=g)
    return Batch(torch.randn(n, obs_dim, generator=g), action, torch.randn(n, generator=g),
                 torch.randn(n, obs_dim, generator=g), torch.zeros(n), torch.zeros(n))


def test_in_place_changes_come_back_and_returned_arguments_are_the_judges_own(remote):
    fn = remote("""
        def f(Q, rng, net):
            Q[0, 1] += 5.0
            rng.random()
            with torch.no_grad():
                net.weight.mul_(2.0)
            return Q
        """, "f")
    Q, rng, net = np.zeros((2, 2)), np.random.default_rng(3), torch.nn.Linear(2, 1)
    w = net.weight.detach().clone()
    expected_rng = np.random.default_rng(3)
    expected_rng.random()
    out = fn(Q, rng, net)
    assert out is Q and Q[0, 1] == 5.0
    assert rng.random() == expected_rng.random()  # the generator advanced exactly as in the student's call
    assert torch.equal(net.weight.detach(), 2 * w)


def test_a_replaced_parameter_and_autograd_recorded_updates_are_visible(remote):
    fn = remote("""
        def f(target, online):
            target.weight = torch.nn.Parameter(online.weight.detach().clone())
            target.bias.add_(online.bias)   # outside no_grad: autograd records it
        """, "f")
    target, online = torch.nn.Linear(2, 1).requires_grad_(False), torch.nn.Linear(2, 1)
    before = target.weight
    fn(target, online)
    assert target.weight is not before and torch.equal(target.weight.detach(), online.weight.detach())
    assert target.bias.requires_grad and target.bias.grad_fn is not None


def test_a_returned_loss_carries_exactly_the_students_gradient(remote):
    fn = remote(inspect.getsource(nb03_dqn.dqn_loss), "dqn_loss", imports=("import torch", "import torch.nn.functional as F"))
    q_net, batch, y = QNetwork(4, 2, (16,)), _batch(), torch.randn(8)
    loss = fn(q_net, batch, y)
    assert loss.requires_grad and loss.ndim == 0
    loss.backward()
    got = [p.grad.clone() for p in q_net.parameters()]
    q_net.zero_grad(set_to_none=True)
    expected = nb03_dqn.dqn_loss(q_net, batch, y)
    expected.backward()
    assert abs(loss.item() - expected.item()) < 1e-7
    assert all(torch.allclose(g, p.grad, atol=1e-7) for g, p in zip(got, q_net.parameters()))


def test_a_detached_loss_sends_no_gradient(remote):
    fn = remote("""
        def f(net, x):
            return net(x).mean().detach()
        """, "f")
    net = torch.nn.Linear(3, 1)
    loss = fn(net, torch.randn(4, 3))
    assert not loss.requires_grad


def test_what_is_not_plain_data_comes_back_as_a_named_placeholder(remote):
    fn = remote("""
        class Sneaky:
            def __eq__(self, other):
                return True
        def f(x):
            return Sneaky()
        """, "f")
    out = fn(np.zeros(3))
    assert type(out).__name__ == "Sneaky" and out != np.zeros(3).tolist()


def test_the_students_exception_comes_back_with_its_line(remote):
    fn = remote("""
        def f(x):
            y = x + 1
            raise ValueError("no")
        """, "f")
    with pytest.raises(StudentError, match="ValueError: no") as err:
        fn(1)
    assert err.value.line == 4


def test_a_forged_answer_written_to_the_channel_is_only_an_answer(remote):
    """The student's own process may write whatever it likes to its answer pipe: it is read as
    that call's answer (here garbage), never as a record or a verdict."""
    fn = remote("""
        import os, sys, json, struct
        def f(x):
            head = json.dumps({"ok": True, "value": {"t": "nd", "dtype": "float64", "shape": [1000], "b": [0, 8]}}).encode()
            os.write(int(sys.argv[2]), struct.pack("<II", len(head), 8) + head + b"12345678")
            os._exit(0)
        """, "f")
    with pytest.raises(StudentError, match="could not be read"):
        fn(1)


def test_cpu_budget_ends_a_busy_loop(remote):
    fn = remote("""
        def f(x):
            while True:
                pass
        """, "f", cpu_s=1, wall_s=math.inf)  # no wall-clock backstop: the CPU budget alone ends it, however loaded the machine
    with pytest.raises(CheckTimeout, match="more than 1 s of CPU time"):
        fn(1)


def test_a_sleeping_function_is_ended_by_the_backstop_not_the_cpu_budget():
    student, _ = _remote("""
        import time
        def f(x):
            time.sleep(60)
        """, "f", cpu_s=1)
    fn = getattr(Functions(student, lambda: 1.0), "f")  # a 1 s backstop for this test
    try:
        with pytest.raises(CheckTimeout, match="backstop"):
            fn(1)
    finally:
        student.stop()


def _same_runs(a, b) -> bool:
    return np.array_equal(a.eval_returns, b.eval_returns) and a.solved_step == b.solved_step


def test_dqn_trained_through_the_proxy_is_bit_identical_to_in_process():
    """The module cache sends the target network only when its version counter moved: a stale
    copy would change the run. 2000 steps: 1000 of updates and ten hard target copies."""
    torch.set_num_threads(1)
    loop = replace(DQN_LOOP, total_steps=2000, eval_every=500, eval_episodes=2)
    student, remote_target = _remote(inspect.getsource(nb03_dqn.dqn_target), "dqn_target", imports=("import torch",),
                                     cpu_s=120)
    try:
        args = ("CartPole-v1",)
        kw = dict(loss=nb03_dqn.dqn_loss, epsilon=nb03_dqn.linear_epsilon, loop=loop, seed=1, show_progress=False)
        here = train_dqn(*args, target=nb03_dqn.dqn_target, **kw)
        there = train_dqn(*args, target=remote_target, **kw)
    finally:
        student.stop()
    assert _same_runs(here, there)
    assert torch.equal(torch.cat([p.flatten() for p in here.agent.q_net.parameters()]),
                       torch.cat([p.flatten() for p in there.agent.q_net.parameters()]))


def test_td3_trained_through_the_proxy_is_bit_identical_to_in_process():
    """TD3's target networks change at every update (soft updates): every call re-sends them."""
    torch.set_num_threads(1)
    source = inspect.getsource(nb07_td3.td3_target)
    student, remote_target = _remote(source, "td3_target", imports=("import torch",), cpu_s=120)
    loop = OffPolicyConfig(total_steps=1400, eval_every=700, eval_episodes=1)
    kw = dict(critic_loss=nb07_td3.twin_critic_loss, delay_rule=nb07_td3.update_actor_now,
              actor_loss=nb06_ddpg.ddpg_actor_loss, soft_update=nb06_ddpg.soft_update, config=TD3Config(), loop=loop,
              seed=0, show_progress=False)
    try:
        here = train_td3("Pendulum-v1", target=nb07_td3.td3_target, **kw)
        there = train_td3("Pendulum-v1", target=remote_target, **kw)
    finally:
        student.stop()
    assert _same_runs(here, there)


def test_hooks_on_judge_modules_see_the_students_calls(remote):
    fn = remote("""
        def f(actor, critic, obs):
            return critic.q1(obs, actor(obs)).mean()
        """, "f")
    space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    actor, critic = Actor(3, space, (8,)), TwinCritic(3, 1, (8,))
    seen = []
    critic.q1.register_forward_pre_hook(lambda m, args: seen.append(args[1].detach().clone()))
    obs = torch.randn(5, 3)
    fn(actor, critic, obs)
    assert len(seen) == 1 and torch.allclose(seen[0], actor(obs).detach())


def test_a_module_with_an_empty_parameter_slot_is_not_reported_as_changed():
    """``Linear(bias=False)`` holds None in its ``bias`` slot: reading it is no change in place."""
    student = StudentProcess("f", "def f(net, x):\n    return net(x)\n", ["import torch"], memory_mb=3072, cpu_s=30)
    assert student.start()["event"] == "loaded"
    student.begin_check(30)
    try:
        functions = Functions(student, lambda: 300)
        net, x = torch.nn.Linear(2, 1, bias=False), torch.ones(3, 2)
        out = functions.f(net, x)
        assert torch.allclose(out, net(x)) and net.bias is None
        assert functions.forbidden_changes() == []
    finally:
        student.stop()
