"""A busy machine costs no correct answer a point.

Checks are budgeted in environment steps and in CPU time of the student's own code, not in wall
time; the wall-clock backstop (``BACKSTOP_FACTOR`` x the budget) is far beyond what load brings.
These tests grade with one CPU-burning process per core running beside the grader: the solved
notebook 07 and the correct alternatives of two exercises with a learning check get full marks,
and an infinite loop still costs only its exercise, ended by its CPU budget (not the backstop).
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor

import pytest

from grader.authoring import build
from grader.authoring.registry import load_suite
from grader.judging.runner import grade
from test_buggy_answers import CORRECT, PRELUDES


def _learning_exercises() -> set[tuple[str, str]]:
    out = set()
    for nb in build.student_notebooks():
        suite = load_suite("nb" + nb.stem)
        out |= {(nb.stem, c.spec.exercise) for c in suite.checks if c.spec.after_others}
    return out


# The mechanism is one for every suite (CPU time of the student's code, training budgeted in steps), so two
# learning exercises prove it: DQN's (a replay loop) and TD3's (the most expensive check per step). Grading every
# notebook's learning alternatives beside the burners would halve the whole suite's speed for minutes.
UNDER_LOAD = {"dqn_target", "td3_target"}
LEARNING_ALTERNATIVES = [c for c in CORRECT if (c[0], c[1]) in _learning_exercises() and c[1] in UNDER_LOAD]


@pytest.fixture(scope="module")
def burners():
    """One busy loop per core, for the duration of the module."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2)]
    yield procs
    for p in procs:
        p.kill()
        p.wait()


@pytest.fixture(scope="module")
def graded_under_load(burners, tmp_path_factory):
    root = tmp_path_factory.mktemp("load")
    nb07 = next(p for p in build.student_notebooks() if p.stem == "07_td3")
    jobs = [("solved 07", build.write_solved([nb07], root / "solved")[0], None)]
    for i, (notebook, exercise, source) in enumerate(LEARNING_ALTERNATIVES):
        path = root / str(i) / f"{notebook}.py"
        path.parent.mkdir()
        path.write_text(PRELUDES[notebook] + textwrap.dedent(source))
        jobs.append((f"{exercise} alternative", path, exercise))
    loop = root / "loop" / "01_mdp.py"
    loop.parent.mkdir()
    loop.write_text("import numpy as np\n\n" + build.solution_sources(load_suite("nb01_mdp"))["policy_evaluation"] +
                    "\n\ndef bellman_optimality_backup(mdp, V):\n    while True:\n        pass\n")
    jobs.append(("infinite loop", loop, None))
    assert all(burner.poll() is None for burner in burners)

    def run(job):
        title, path, _ = job
        return title, grade(path, jobs=1)

    with ThreadPoolExecutor(max_workers=2) as pool:
        reports = dict(pool.map(run, jobs))
    assert all(burner.poll() is None for burner in burners), "the burners must run throughout"
    return {title: (reports[title], exercise) for title, _, exercise in jobs}


def test_there_are_learning_alternatives_to_grade():
    assert {e for _, e, _ in LEARNING_ALTERNATIVES} >= {"dqn_target", "td3_target"}


def test_solved_notebook_07_gets_full_marks_on_a_busy_machine(graded_under_load):
    report, _ = graded_under_load["solved 07"]
    failing = [(e.name, c.name, c.status, c.feedback) for e in report.exercises for c in e.checks if c.status != "passed"]
    assert not failing and report.points == report.possible > 0


@pytest.mark.parametrize("notebook, exercise, source", LEARNING_ALTERNATIVES,
                         ids=[f"{c[1]}-alternative" for c in LEARNING_ALTERNATIVES])
def test_correct_alternative_gets_full_marks_on_a_busy_machine(graded_under_load, notebook, exercise, source):
    report, _ = graded_under_load[f"{exercise} alternative"]
    ex = next(e for e in report.exercises if e.name == exercise)
    assert ex.points == ex.possible > 0, [(c.name, c.status, c.feedback) for c in ex.checks if c.status != "passed"]


def test_an_infinite_loop_costs_only_its_exercise_and_is_ended_by_its_cpu_budget(graded_under_load):
    report, _ = graded_under_load["infinite loop"]
    by = {e.name: e for e in report.exercises}
    assert by["policy_evaluation"].points == by["policy_evaluation"].possible > 0
    loop = by["bellman_optimality_backup"]
    assert loop.points == 0
    timeouts = [c for c in loop.checks if c.status == "timeout"]
    assert len(timeouts) == 1 and "CPU time" in timeouts[0].feedback and "backstop" not in timeouts[0].feedback
    assert all(c.status == "not_run" for c in loop.checks if c is not timeouts[0])
