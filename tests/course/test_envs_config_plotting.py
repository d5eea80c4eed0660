import subprocess
import sys

import matplotlib.pyplot as plt
import numpy as np
import pytest

from course import budget, fast_mode
from course.envs import get_sim_state, make_env, set_sim_state
from course.plotting import percentile_band, plot_learning_curves, plot_value_grid, smooth


def test_budget_follows_the_switch(monkeypatch):
    monkeypatch.setenv("COURSE_FAST", "1")
    assert fast_mode() and budget(full=100, fast=3) == 3
    monkeypatch.setenv("COURSE_FAST", "0")
    assert not fast_mode() and budget(full=100, fast=3) == 100


def test_make_env_is_reproducible():
    def rollout():
        env = make_env("CartPole-v1", seed=3)
        obs, _ = env.reset()
        out = [obs]
        for _ in range(10):
            obs, *_ = env.step(env.action_space.sample())
            out.append(obs)
        return np.array(out)
    np.testing.assert_array_equal(rollout(), rollout())


def test_halfcheetah_is_quiet_and_writes_no_log(tmp_path):
    code = ("import course.envs as e; env = e.make_env('HalfCheetah-v5', seed=0); obs, _ = env.reset(); "
            "print(obs.dtype, obs.shape, env.action_space.shape)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["float64", "(17,)", "(6,)"]
    assert "settotalmass" not in proc.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_percentile_band_and_smooth():
    runs = np.arange(11)[:, None] * np.ones((1, 4))  # seed i has value i everywhere
    med, lo, hi = percentile_band(runs)
    assert med.tolist() == [5] * 4 and lo.tolist() == [1] * 4 and hi.tolist() == [9] * 4
    assert smooth(np.array([0.0, 2, 4, 6]), 2).tolist() == [0, 1, 3, 5]
    with pytest.raises(ValueError):
        percentile_band(np.zeros(3))


def test_plots_draw_one_line_and_band_per_curve():
    ax = plot_learning_curves({"a": np.random.rand(5, 20), "b": np.random.rand(3, 20)}, window=3)
    assert len(ax.lines) == 2 and len(ax.collections) == 2
    plt.close("all")
    ax = plot_value_grid(np.array([[1.0, np.nan], [2.0, 3.0]]), policy=np.zeros((2, 2), int))
    assert len(ax.texts) == 3
    plt.close("all")


@pytest.mark.parametrize("env_id", ["Pendulum-v1", "HalfCheetah-v5"])
def test_sim_state_round_trip(env_id):
    env = make_env(env_id, seed=0)
    env.reset()
    for _ in range(5):
        env.step(env.action_space.sample())
    state = get_sim_state(env)
    obs, *_ = env.step(env.action_space.sample() * 0)
    env.reset()
    assert np.allclose(set_sim_state(env, state), env.unwrapped._get_obs())
    again, *_ = env.step(env.action_space.sample() * 0)
    assert np.allclose(again, obs)
