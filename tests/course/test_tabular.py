import itertools

import numpy as np

from course.envs import make_env
from course.tabular import TDConfig, Transition, greedy_path, greedy_return, run_td_control


def _recorder(log):
    def update(Q, t, *rest):
        log.append((t, rest))
        return 0.0
    return update


def _always(action):
    return lambda q, eps, rng: action


def test_loop_passes_truncation_apart_from_termination():
    env = make_env("CliffWalking-v1", seed=0, max_episode_steps=5)
    log = []
    run_td_control(env, _recorder(log), _always(0), TDConfig(n_episodes=2), show_progress=False)
    ts = [t for t, _ in log]
    assert len(ts) == 10 and all(isinstance(t, Transition) for t in ts)
    assert [t.truncated for t in ts] == [False] * 4 + [True] + [False] * 4 + [True]
    assert not any(t.terminated for t in ts)


def test_loop_reports_termination_at_the_goal():
    env = make_env("CliffWalking-v1", seed=0, max_episode_steps=100)
    log = []
    path = itertools.chain([0] + [1] * 11 + [2], itertools.repeat(0))  # up, right x 11, down: optimal
    run_td_control(env, _recorder(log), lambda q, e, r: next(path), TDConfig(n_episodes=1), show_progress=False)
    assert log[-1][0].terminated and not log[-1][0].truncated and log[-1][0].next_state == 47


def test_sarsa_passes_the_action_it_then_takes():
    env = make_env("CliffWalking-v1", seed=0, max_episode_steps=20)
    log, rng_actions = [], np.random.default_rng(0)
    act = lambda q, eps, rng: int(rng_actions.integers(4))  # noqa: E731
    run_td_control(env, _recorder(log), act, TDConfig(n_episodes=1), sarsa=True, show_progress=False)
    for (t, (a2, _, _)), (t_next, _) in zip(log, log[1:]):
        assert t_next.action == a2 and t_next.state == t.next_state


def test_greedy_helpers_follow_the_table():
    env = make_env("CliffWalking-v1", seed=0, max_episode_steps=50)
    Q = np.zeros((48, 4))
    Q[36, 0] = 1  # up from the start
    Q[24:35, 1] = 1  # then right along row 2
    Q[35, 2] = 1  # down to row 3 at the last column
    assert greedy_path(env, Q)[:3] == [36, 24, 25]
    assert greedy_return(env, Q) == -13


def test_epsilon_schedule_decays_linearly():
    from course.tabular import _epsilon_at

    cfg = TDConfig(n_episodes=11, epsilon=1.0, epsilon_decay_to=0.0)
    assert [round(_epsilon_at(cfg, e), 2) for e in (0, 5, 10)] == [1.0, 0.5, 0.0]
