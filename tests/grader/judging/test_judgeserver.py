"""Warm judges (grader.judging.judgeserver) grade exactly as cold ones, hand the student process nothing secret,
and the grader falls back to cold judges when the server is gone."""

import os
import signal
import textwrap

import pytest

from grader.judging import judgeserver
from grader.authoring.registry import load_suite
from grader.judging.runner import grade

# A buggy 01 answer (ignores the reward) and a correct one: checks that fail and checks that pass.
MIXED = """
import numpy as np

def greedy_policy(mdp, V):
    return np.argmax(mdp.P @ np.where(mdp.terminal, 0, V), axis=1)

def bellman_optimality_backup(mdp, V):
    V = np.where(mdp.terminal, 0, V)
    return np.where(mdp.terminal, 0, (mdp.R + mdp.gamma * mdp.P @ V).max(axis=1))
"""

# A student function that reports, through a check's feedback, what its process can see.
SNOOP = """
import sys
import torch

def linear_epsilon(step, eps_start, eps_end, decay_steps):
    secret = sorted(m for m in sys.modules if m.startswith(("solutions", "grader.suites")))
    raise RuntimeError(f"modules={secret} torch={'torch' in sys.modules}")
"""


def _statuses(report):
    return {(e.name, c.name): (c.status, c.points) for e in report.exercises for c in e.checks}


def _write(tmp_path, name, source):
    path = tmp_path / name
    path.write_text(textwrap.dedent(source))
    return path


def test_warm_and_cold_judges_give_the_same_report(tmp_path, monkeypatch):
    path = _write(tmp_path, "01_mdp.py", MIXED)
    monkeypatch.setenv("GRADER_WARM_JUDGE", "0")
    cold = grade(path, jobs=2)
    monkeypatch.setenv("GRADER_WARM_JUDGE", "1")
    warm = grade(path, jobs=2)
    assert judgeserver._server is not None and judgeserver._server.alive(), "the warm path was not taken"
    assert _statuses(warm) == _statuses(cold)
    points, full = {e.name: e.points for e in warm.exercises}, load_suite("nb01_mdp").points_for
    assert points["bellman_optimality_backup"] == full("bellman_optimality_backup")
    assert 0 < points["greedy_policy"] < full("greedy_policy"), points


def test_the_student_process_of_a_warm_judge_holds_no_secret(tmp_path, monkeypatch):
    monkeypatch.setenv("GRADER_WARM_JUDGE", "1")
    report = grade(_write(tmp_path, "03_dqn.py", SNOOP), jobs=1)
    ex = next(e for e in report.exercises if e.name == "linear_epsilon")
    feedback = " ".join(c.feedback for c in ex.checks)
    assert "modules=[] torch=True" in feedback, feedback  # torch came warm; no suite, no solutions


def test_a_dead_server_is_replaced_and_grading_goes_on(tmp_path, monkeypatch):
    monkeypatch.setenv("GRADER_WARM_JUDGE", "1")
    path = _write(tmp_path, "01_mdp.py", MIXED)
    first = grade(path, jobs=1)
    server = judgeserver._server
    os.kill(server.proc.pid, signal.SIGKILL)
    server.proc.wait()
    again = grade(path, jobs=1)
    assert _statuses(again) == _statuses(first)
    assert judgeserver._server is not server and judgeserver._server.alive()


def test_a_new_environment_gets_a_new_server(tmp_path, monkeypatch):
    monkeypatch.setenv("GRADER_WARM_JUDGE", "1")
    path = _write(tmp_path, "01_mdp.py", MIXED)
    grade(path, jobs=1)
    server = judgeserver._server
    monkeypatch.setenv("MUJOCO_GL", "osmesa" if server.env.get("MUJOCO_GL") == "egl" else "egl")  # judges keep it
    grade(path, jobs=1)
    assert judgeserver._server is not server
    assert judgeserver._server.env["MUJOCO_GL"] == os.environ["MUJOCO_GL"]
    assert server.proc.poll() is not None, "the old server should have exited"


def test_the_backstop_kills_a_warm_judge_and_keeps_its_records(tmp_path, monkeypatch):
    from grader.judging import protocol

    monkeypatch.setenv("GRADER_WARM_JUDGE", "1")
    monkeypatch.setattr(protocol, "BACKSTOP_FACTOR", 0.0)  # the whole judge gets STARTUP_S of wall time
    monkeypatch.setattr(protocol, "STARTUP_S", 4.0)
    path = _write(tmp_path, "03_dqn.py", """
        import torch

        def dqn_target(target_net, batch, gamma):
            while True:
                pass
        """)
    ex = next(e for e in grade(path, jobs=1).exercises if e.name == "dqn_target")
    assert ex.status == "stopped" and "backstop" in ex.summary, ex.summary
    assert ex.points == 0 and {c.status for c in ex.checks} <= {"timeout", "not_run"}


@pytest.fixture(autouse=True)
def _close_server():
    yield
    if judgeserver._server is not None:
        judgeserver._server.close()
        judgeserver._server = None
