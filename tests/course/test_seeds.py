"""course.seeds.run_seeds: seeds on every core, with the numbers of one after the other."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from course.a2c import A2C_LOOP, A2CConfig, train_a2c
from course.seeds import SeedError, default_jobs, run_seeds
from solutions.nb09_a2c_gae import a2c_loss, gae_advantages

LOOP = replace(A2C_LOOP, n_envs=4, n_steps=5, total_steps=1_000, eval_every=500, eval_episodes=1)


def _same(a, b) -> bool:
    return np.array_equal(a.eval_returns, b.eval_returns) and np.array_equal(a.episode_returns, b.episode_returns) \
        and all(torch.equal(p, q) for p, q in zip(a.agent.net.parameters(), b.agent.net.parameters()))


def test_workers_give_the_sequential_numbers_bit_for_bit_with_a_closure_as_train():
    scale = {"lr": A2CConfig().lr}  # a closure over the caller's state, as a notebook cell would write it

    def train(seed):
        start = (np.random.rand(), torch.rand(1).item())  # the global random state each seed starts from
        np.random.seed(seed)  # ... which this train then spoils for whatever runs after it
        r = train_a2c("CartPole-v1", advantages=gae_advantages, loss=a2c_loss,
                      config=A2CConfig(lr=scale["lr"]), loop=LOOP, seed=seed, show_progress=False)
        return r, start

    sequential = run_seeds(train, [0, 1, 2], jobs=1, show_progress=False)
    parallel = run_seeds(train, [0, 1, 2], jobs=2, show_progress=False)
    assert all(_same(a[0], b[0]) and a[1] == b[1] for a, b in zip(sequential, parallel))
    assert len({r[1] for r in sequential + parallel}) == 1  # every seed started from the caller's global state
    assert not _same(parallel[0][0], parallel[1][0])  # and the seeds differ


def test_a_lambda_and_an_agent_holding_the_callers_functions_come_back():
    results = run_seeds(lambda s: train_a2c("CartPole-v1", advantages=lambda *a, **k: gae_advantages(*a, **k),
                                            loss=a2c_loss, loop=LOOP, seed=s, show_progress=False),
                        [3, 4], jobs=2, show_progress=False)
    assert [len(r.eval_returns) for r in results] == [2, 2]


@pytest.mark.parametrize("jobs", [1, 2])
def test_a_failing_seed_is_named_with_the_callers_line(jobs):
    def train(seed):
        if seed == 7:
            raise ValueError("bad seed")  # the line the report must name
        return seed

    with pytest.raises(SeedError) as info:
        run_seeds(train, [5, 6, 7, 8], jobs=jobs, show_progress=False)
    assert info.value.seed == 7
    assert "seed 7: ValueError: bad seed" in str(info.value) and 'raise ValueError("bad seed")' in str(info.value)


def test_jobs_default_to_the_cores_but_one_under_xdist_and_course_jobs_bounds_them(monkeypatch):
    monkeypatch.delenv("COURSE_JOBS", raising=False)
    monkeypatch.setenv("PYTEST_XDIST_WORKER", "gw0")
    assert default_jobs(10) == 1
    monkeypatch.delenv("PYTEST_XDIST_WORKER")
    assert default_jobs(1) == 1 and default_jobs(64) >= 1
    monkeypatch.setenv("COURSE_JOBS", "3")
    assert default_jobs(10) == 3 and default_jobs(2) == 2
