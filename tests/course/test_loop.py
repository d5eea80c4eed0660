"""course/loop.py: the pieces every training loop shares."""

import numpy as np
import pytest

from course.ddpg import train_ddpg
from course.envs import make_env
from course.loop import EpisodeLog, EvalSchedule, Monitor, RunResult, eval_seed, evaluate
from course.replay import OffPolicyConfig
from course.sac import SACConfig, train_sac
from course.td3 import TD3Config, train_td3
from solutions import nb06_ddpg, nb07_td3, nb08_sac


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


@pytest.mark.parametrize("algo", ["ddpg", "td3", "sac"])
def test_trainers_build_their_networks_for_the_runs_env_kwargs(algo):
    """env_kwargs that change the observation space (HalfCheetah with its x position: 18 dimensions, not 17)
    reach the networks as well as the environments (course.loop.train makes the agent for them)."""
    holes = {
        "ddpg": (train_ddpg, dict(ou_step=nb06_ddpg.ou_noise_step, soft_update=nb06_ddpg.soft_update,
                                  critic_target=nb06_ddpg.ddpg_critic_target, actor_loss=nb06_ddpg.ddpg_actor_loss)),
        "td3": (train_td3, dict(target=nb07_td3.td3_target, critic_loss=nb07_td3.twin_critic_loss,
                                delay_rule=nb07_td3.update_actor_now, actor_loss=nb06_ddpg.ddpg_actor_loss,
                                soft_update=nb06_ddpg.soft_update, config=TD3Config(hidden=(16, 16)))),
        "sac": (train_sac, dict(sample=nb08_sac.squashed_gaussian_sample, target=nb08_sac.soft_target,
                                actor_loss=nb08_sac.sac_actor_loss, temperature_loss=nb08_sac.temperature_loss,
                                soft_update=nb06_ddpg.soft_update, config=SACConfig(hidden=(16, 16)))),
    }
    train, kwargs = holes[algo]
    loop = OffPolicyConfig(total_steps=40, learning_starts=20, batch_size=8, eval_every=40, eval_episodes=1)
    r = train("HalfCheetah-v5", **kwargs, loop=loop, seed=0, show_progress=False,
              env_kwargs={"exclude_current_positions_from_observation": False, "max_episode_steps": 20})
    assert r.buffer.obs.shape[1] == 18 and len(r.eval_returns) == 1
