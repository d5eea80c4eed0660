"""course/loop.py: the pieces every training loop shares."""

import gymnasium as gym
import numpy as np
import pytest

from course.envs import make_env
from course.loop import (EpisodeLog, EvalSchedule, LoopConfig, Monitor, RunResult, eval_seed, evaluate,
                         random_action, run_off_policy)


def test_episode_log_keeps_each_environment_apart():
    log = EpisodeLog(n_envs=3)
    assert not log.record(np.array([1.0, 2.0, 3.0]), np.array([False, False, False]), step=3)
    assert log.record(np.array([1.0, 1.0, 1.0]), np.array([False, True, False]), step=6)
    assert log.record(np.array([1.0, 1.0, 1.0]), np.array([True, False, True]), step=9)
    assert log.returns == [3.0, 3.0, 5.0] and log.ends == [6, 9, 9]
    np.testing.assert_array_equal(log.running, [0.0, 1.0, 0.0])


def test_evaluate_an_id_is_seeded_and_reproducible():
    always_left = lambda obs: 0  # noqa: E731
    a = evaluate(always_left, "CartPole-v1", 3, seed=eval_seed(0))
    b = evaluate(always_left, "CartPole-v1", 3, seed=eval_seed(0))
    env = make_env("CartPole-v1", seed=eval_seed(0))  # the same stream, from an open environment
    assert a == b == evaluate(always_left, env, 3)
    assert 8 <= a <= 12  # pushing one way topples the pole in about ten steps


def test_monitor_evaluates_when_a_multiple_is_crossed_and_at_the_end():
    """With N environments per iteration the step jumps by N: an evaluation is due whenever
    a multiple of eval_every was reached or passed, once, and at the last step."""
    monitor = Monitor("CartPole-v1", lambda obs: 0, EvalSchedule(eval_every=10, eval_episodes=1, stop_at=None),
                      total_steps=52, seed=0, show_progress=False)
    for step in monitor.steps(13, per_iteration=4):
        assert not monitor.evaluate_if_due(step)
    result = monitor.result(agent=None)
    assert result.eval_steps.tolist() == [12, 20, 32, 40, 52]
    assert len(result.eval_clock) == 5 and result.train_seconds >= 0


def test_monitor_evaluates_the_final_policy_when_the_budget_is_not_a_multiple_of_an_iteration():
    """200 000 steps in rollouts of 2048 end at 198 656 (97 rollouts): that is the end of training,
    and its policy is evaluated, though the step never reaches total_steps."""
    monitor = Monitor("CartPole-v1", lambda obs: 0, EvalSchedule(eval_every=50_000, eval_episodes=1, stop_at=None),
                      total_steps=200_000, seed=0, show_progress=False)
    for step in monitor.steps(200_000 // 2048, per_iteration=2048):
        monitor.evaluate_if_due(step)
    assert monitor.result(agent=None).eval_steps.tolist() == [51_200, 100_352, 151_552, 198_656]


def test_monitor_stop_rule_records_the_first_step():
    monitor = Monitor("CartPole-v1", lambda obs: 0, EvalSchedule(eval_every=5, eval_episodes=1, stop_at=5.0),
                      total_steps=100, seed=0, show_progress=False)
    stopped_at = next(step for step in monitor.steps(100) if monitor.evaluate_if_due(step))
    result = monitor.result(agent=None)
    assert stopped_at == 5 and result.solved_step == 5 and result.eval_steps.tolist() == [5]


def _result(**kw):
    fields = dict(agent=None, episode_returns=np.array([10.0, 30.0, 20.0]), episode_ends=np.array([5, 12, 20]),
                  eval_steps=np.array([10, 20, 30]), eval_returns=np.array([1.0, 5.0, 3.0]), train_seconds=3.0,
                  update_seconds=1.0, eval_clock=[1.0, 2.0, 3.0])
    return RunResult(**{**fields, **kw})


def test_run_result_reads_curves_and_thresholds():
    r = _result()
    np.testing.assert_array_equal(r.returns_on_grid(np.array([0, 5, 11, 12, 25])), [0, 10, 10, 30, 20])
    assert r.first_step_above(4.0) == 20 and r.seconds_to(4.0) == 2.0
    assert r.first_step_above(6.0) is None and r.seconds_to(6.0) is None


def test_random_action_matches_the_space():
    rng = np.random.default_rng(0)
    assert random_action(gym.spaces.Discrete(3), rng) in (0, 1, 2)
    a = random_action(gym.spaces.Box(-2.0, 2.0, (2,)), rng)
    assert a.dtype == np.float32 and a.shape == (2,) and np.all(np.abs(a) <= 2)


class CountingAgent:
    """The smallest Agent: random actions, counts of what the loop asked for."""

    def __init__(self):
        self.acts, self.updates, self.episodes, self.rng = [], 0, 0, np.random.default_rng(0)

    def act(self, obs, step):
        self.acts.append(step)
        return int(self.rng.integers(2))

    def policy(self, obs):
        return 0

    def update(self, batch):
        self.updates += 1
        assert batch.obs.shape == (8, 4)
        return {"n": float(self.updates)}

    def episode_start(self):
        self.episodes += 1


def test_replay_loop_follows_its_schedule():
    agent = CountingAgent()
    config = LoopConfig(total_steps=120, buffer_size=500, batch_size=8, learning_starts=40, train_every=4,
                        gradient_steps=3, eval_every=60, eval_episodes=1)
    r = run_off_policy("CartPole-v1", agent, config, seed=0, show_progress=False)
    assert agent.acts == list(range(41, 121))  # the agent acts only after the warm-up
    assert agent.updates == (120 - 40) // 4 * 3 == len(r.logs["n"])
    assert agent.episodes == len(r.episode_returns) + 1  # one at the start, one after each episode
    assert r.eval_steps.tolist() == [60, 120] and len(r.buffer) == 120
    assert r.update_seconds <= r.train_seconds


@pytest.mark.parametrize("seed", [0, 1])
def test_replay_loop_is_reproducible(seed):
    config = LoopConfig(total_steps=60, learning_starts=60, eval_every=60, eval_episodes=1)
    a, b = (run_off_policy("CartPole-v1", CountingAgent(), config, seed=seed, show_progress=False) for _ in range(2))
    np.testing.assert_array_equal(a.buffer.action, b.buffer.action)
    np.testing.assert_array_equal(a.episode_returns, b.episode_returns)
