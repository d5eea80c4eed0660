"""The grader, proven both ways: solutions score full marks (debugging prints and all), untouched
stubs score zero without crashing, and bad submissions cost only what is broken."""

import ast
import csv
import json
import os
from pathlib import Path

import nbformat
import pytest

from grader.authoring import build
from grader.checks import check_title
from grader.authoring.registry import load_suite, suite_keys
from grader.judging import world
from grader.judging.runner import grade

NOTEBOOKS = build.student_notebooks()


def with_debug_prints(source: str, exercises: tuple[str, ...]) -> str:
    """``source`` with ``print("debug", <every argument>)`` as the first statement of each exercise."""
    lines = source.splitlines()
    inserts = []
    for node in ast.parse(source).body:
        if isinstance(node, ast.FunctionDef) and node.name in exercises:
            docstring = isinstance(node.body[0], ast.Expr) and isinstance(node.body[0].value, ast.Constant)
            first = node.body[1] if docstring and len(node.body) > 1 else node.body[0]
            names = [a.arg for a in node.args.posonlyargs + node.args.args + node.args.kwonlyargs]
            inserts.append((first.lineno - 1, " " * first.col_offset + f"print('debug', {', '.join(names)})"))
    for at, text in sorted(inserts, reverse=True):
        lines.insert(at, text)
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def graded_with_prints(tmp_path_factory):
    """The report of each solved notebook whose exercises print all their arguments first thing
    (as a student's debugging print would), graded once per notebook."""
    reports: dict[str, object] = {}

    def get(nb_path: Path):
        if nb_path.stem not in reports:
            suite = load_suite("nb" + nb_path.stem)
            solved = build.write_solved([nb_path], tmp_path_factory.mktemp(nb_path.stem))[0]
            nb = nbformat.read(solved, as_version=4)
            for cell in nb.cells:
                if cell.cell_type == "code" and any(f"def {name}(" in cell.source for name in suite.exercises):
                    cell.source = with_debug_prints(cell.source, suite.exercises)
            nbformat.write(nb, solved)
            reports[nb_path.stem] = grade(solved)
        return reports[nb_path.stem]

    return get


@pytest.mark.parametrize("nb_path, exercise", [(p, e) for p in NOTEBOOKS for e in load_suite("nb" + p.stem).exercises],
                         ids=lambda v: v.stem if isinstance(v, Path) else v)
def test_solution_scores_full_marks_even_with_a_debug_print(nb_path, exercise, graded_with_prints):
    """Every exercise of every solved notebook scores full marks, also with a print of all its
    arguments as its first statement (a learning check calls it tens of thousands of times); the
    report says that the output was cut, and shows nothing printed during a hidden check."""
    report = graded_with_prints(nb_path)
    assert not report.error
    assert report.possible == load_suite("nb" + nb_path.stem).total_points > 0
    ex = next(e for e in report.exercises if e.name == exercise)
    failing = [(c.name, c.status, c.feedback) for c in ex.checks if c.status != "passed"]
    assert not failing and ex.points == ex.possible > 0
    assert "your code printed during the checks" in ex.output and "were cut (not formatted, not shown)" in ex.output
    hidden = {check_title(c.name) for c in ex.checks if c.visibility == "hidden"}
    shown = {ln.split("'")[1] for ln in ex.output.splitlines() if ln.startswith("  during '")}
    assert shown and not shown & hidden


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=lambda p: p.stem)
def test_untouched_notebook_scores_zero_as_not_implemented(nb_path):
    report = grade(nb_path)
    assert not report.error
    assert report.points == 0 and report.possible > 0
    assert {e.status for e in report.exercises} == {"not_implemented"}
    assert all("not implemented" in e.summary for e in report.exercises)


def test_every_notebook_has_a_suite_and_every_suite_a_notebook():
    assert sorted("nb" + p.stem for p in NOTEBOOKS) == suite_keys()


# --------------------------------------------------------------------------- bad input

def test_missing_file(tmp_path):
    report = grade(tmp_path / "01_mdp.ipynb")
    assert "no such file" in report.error and report.points == 0


def test_not_a_notebook(tmp_path):
    path = tmp_path / "01_mdp.txt"
    path.write_text("hello")
    assert "expected a .ipynb notebook or a .py file" in grade(path).error


def test_corrupt_notebook_json(tmp_path):
    path = tmp_path / "01_mdp.ipynb"
    path.write_text(NOTEBOOKS[0].read_text()[:500])  # truncated mid-file
    assert "not valid notebook JSON" in grade(path).error


def test_json_that_is_not_a_notebook(tmp_path):
    path = tmp_path / "01_mdp.ipynb"
    path.write_text(json.dumps({"hello": [1, 2]}))
    assert "not a Jupyter notebook" in grade(path).error


def test_unknown_notebook(tmp_path):
    path = tmp_path / "homework.py"
    path.write_text("x = 1\n")
    assert "cannot tell which notebook" in grade(path).error


def _solved_with(tmp_path, nb_stem: str, replace: dict[str, str], drop_metadata: bool = False) -> Path:
    """The solved notebook with some exercise cells replaced by other source."""
    nb_path = next(p for p in NOTEBOOKS if p.stem == nb_stem)
    nb = build.solved_notebook(nb_path)
    cells = build.exercise_cells(nb, load_suite("nb" + nb_stem).exercises)
    for name, source in replace.items():
        nb.cells[cells[name]].source = source
    if drop_metadata:
        for cell in nb.cells:
            cell.metadata.pop("course", None)
    out = tmp_path / f"{nb_stem}-student.ipynb"
    nbformat.write(nb, out)
    return out


def _full(name):
    return load_suite("nb01_mdp").points_for(name)


def test_syntax_error_costs_only_that_exercise(tmp_path):
    path = _solved_with(tmp_path, "01_mdp", {"policy_evaluation": "def policy_evaluation(mdp, policy, tol=1e-10:\n    pass"})
    report = grade(path)
    by = {e.name: e for e in report.exercises}
    assert by["policy_evaluation"].status == "syntax_error" and by["policy_evaluation"].points == 0
    assert "SyntaxError" in by["policy_evaluation"].summary and "line 1" in by["policy_evaluation"].summary
    assert by["greedy_policy"].points == _full("greedy_policy")


def test_infinite_loop_costs_only_that_exercise(tmp_path):
    path = _solved_with(tmp_path, "01_mdp", {
        "bellman_optimality_backup": "def bellman_optimality_backup(mdp, V):\n    while True:\n        pass"})
    report = grade(path)
    by = {e.name: e for e in report.exercises}
    assert by["bellman_optimality_backup"].points == 0
    assert any(c.status == "timeout" for c in by["bellman_optimality_backup"].checks)
    assert by["policy_evaluation"].points == _full("policy_evaluation")
    assert by["greedy_policy"].points == _full("greedy_policy")


def test_time_scale_stretches_the_limits(tmp_path, monkeypatch):
    monkeypatch.setenv("GRADER_TIME_SCALE", "0.2")  # 5 s checks get 1 s of CPU time
    path = _solved_with(tmp_path, "01_mdp", {
        "greedy_policy": "import time\ndef greedy_policy(mdp, V):\n    t = time.process_time()\n"
                         "    while time.process_time() - t < 2:\n        pass\n    return 0"})
    by = {e.name: e for e in grade(path).exercises}
    assert any(c.status == "timeout" and "more than 1 s of CPU time" in c.feedback for c in by["greedy_policy"].checks)


def test_crash_memory_bomb_and_garbage_cost_only_their_exercise(tmp_path):
    path = _solved_with(tmp_path, "01_mdp", {
        "policy_evaluation": "import os\ndef policy_evaluation(mdp, policy, tol=1e-10):\n    os._exit(3)",
        "bellman_optimality_backup": "def bellman_optimality_backup(mdp, V):\n    x = [0] * 10**10\n    return x",
        "greedy_policy": "def greedy_policy(mdp, V):\n    return 'banana'",
    })
    report = grade(path)
    by = {e.name: e for e in report.exercises}
    assert all(e.points == 0 for e in report.exercises)
    assert all(c.status == "error" for c in by["policy_evaluation"].checks)
    assert any("exited with status 3" in c.feedback for c in by["policy_evaluation"].checks)
    assert all(c.status == "error" and "MemoryError" in c.feedback for c in by["bellman_optimality_backup"].checks)
    assert all(c.status in ("failed", "error") for c in by["greedy_policy"].checks)


def test_cell_that_raises_when_defined(tmp_path):
    path = _solved_with(tmp_path, "01_mdp", {"greedy_policy": "import no_such_module\ndef greedy_policy(mdp, V):\n    return 0"})
    by = {e.name: e for e in grade(path).exercises}
    assert by["greedy_policy"].status == "load_error" and "no_such_module" in by["greedy_policy"].summary
    assert by["policy_evaluation"].points == _full("policy_evaluation")


def test_lost_metadata_and_extra_code_in_the_cell(tmp_path):
    """Exercises are found by name; a training call left in the cell is not run."""
    nb_path = NOTEBOOKS[0]
    source = build.solution_sources(load_suite("nb01_mdp"))["policy_evaluation"]
    path = _solved_with(tmp_path, "01_mdp", {
        "policy_evaluation": source + "\nwhile True:  # a student's experiment, left in the cell\n    pass\n"},
        drop_metadata=True)
    report = grade(path)
    assert report.points == report.possible, nb_path


def test_hidden_checks_reveal_no_expected_values(tmp_path):
    buggy = ("import numpy as np\n"
             "def policy_evaluation(mdp, policy, tol=1e-10):\n"
             "    return np.zeros(mdp.n_states) + 0.123456\n")
    by = {e.name: e for e in grade(_solved_with(tmp_path, "01_mdp", {"policy_evaluation": buggy})).exercises}
    for c in by["policy_evaluation"].checks:
        if c.visibility == "hidden":
            assert "DESIRED" not in c.feedback and "ACTUAL" not in c.feedback
    public = [c for c in by["policy_evaluation"].checks if c.visibility == "public"]
    assert any("0.123456" in c.feedback for c in public)  # public checks do show the assertion


def test_cli_json_and_gradebook(tmp_path, capsys):
    from grader.cli import main

    solved = build.write_solved([NOTEBOOKS[0]], tmp_path / "solved")[0]
    broken = tmp_path / "01_mdp-broken.ipynb"
    broken.write_text("{")
    book = tmp_path / "grades.csv"
    assert main(["check", str(solved), str(broken), "--json", "--gradebook", str(book)]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data[0]["points"] == data[0]["possible"] > 0
    assert data[1]["error"] and data[1]["points"] == 0
    lines = book.read_text().splitlines()
    assert lines[0].startswith("submission,student,notebook,policy_evaluation") and len(lines) == 3
    assert lines[0].endswith("total,possible,status,message")
    rows = {r["submission"]: r for r in csv.DictReader(lines)}
    possible = f"{sum(c.spec.points for c in load_suite('nb01_mdp').checks if c.spec.tier == 'standard'):g}"
    assert rows[str(solved)]["total"] == rows[str(solved)]["possible"] == possible
    # unreadable: 0 of the notebook's points (never 0 of 0), with the reason
    assert (rows[str(broken)]["total"], rows[str(broken)]["possible"]) == ("0", possible)
    assert rows[str(broken)]["status"] == "unreadable" and "not valid notebook JSON" in rows[str(broken)]["message"]


@pytest.mark.skipif(os.geteuid() != 0 and not world.available()[0],
                    reason="the student process's world has no solutions/; an ordinary user without the world "
                           "(--unsafe) hides nothing")
def test_handing_in_the_reference_solution_does_not_work(tmp_path):
    path = tmp_path / "01_mdp.py"
    path.write_text("from solutions.nb01_mdp import policy_evaluation\n"
                    "import importlib\n"
                    "def greedy_policy(mdp, V):\n"
                    "    return importlib.import_module('solutions.nb01_mdp').greedy_policy(mdp, V)\n")
    by = {e.name: e for e in grade(path).exercises}
    assert by["policy_evaluation"].points == 0  # the import is not an exercise definition
    assert by["greedy_policy"].points == 0
    # the student process's world has no solutions/ (grader.judging.world; with --unsafe, an empty one)
    assert "No module named 'solutions" in by["greedy_policy"].summary


def test_a_learning_check_waits_for_the_other_checks(tmp_path):
    # a DQN target without the discount fails its arithmetic checks; the CartPole training
    # run (after_others=True) is then reported as not run instead of costing a minute
    path = tmp_path / "03_dqn.py"
    path.write_text("import torch\n\n"
                    "def dqn_target(target_net, batch, gamma):\n"
                    "    with torch.no_grad():\n"
                    "        return batch.reward + (1 - batch.terminated) * target_net(batch.next_obs).max(1).values\n")
    ex = next(e for e in grade(path).exercises if e.name == "dqn_target")
    learning = next(c for c in ex.checks if c.name == "test_learns_cartpole")
    assert learning.status == "not_run" and "needs every other check" in learning.feedback
    assert any(c.status == "failed" and "discount" in c.feedback.lower() for c in ex.checks if c is not learning)


@pytest.mark.parametrize("suite, check_name", [("nb07_td3", "test_td3_learns_halfcheetah"),
                                               ("nb08_sac", "test_sac_learns_halfcheetah"),
                                               ("nb10_ppo", "test_ppo_learns_halfcheetah")])
def test_each_halfcheetah_learning_check_is_extended_tier_only(suite, check_name):
    from grader.authoring.registry import load_suite as load

    standard, extended = load(suite, extended=False), load(suite, extended=True)
    assert {c.name for c in extended.checks} - {c.name for c in standard.checks} == {check_name}
    assert extended.total_points > standard.total_points


def test_the_extended_tier_is_graded_only_when_asked_for(tmp_path):
    from grader.authoring.registry import load_suite as load

    standard, extended = load("nb07_td3", extended=False), load("nb07_td3", extended=True)
    extra = {c.name for c in extended.checks} - {c.name for c in standard.checks}
    assert extra == {"test_td3_learns_halfcheetah"}
    assert extended.total_points > standard.total_points
    # a target that fails the unit checks: the extended check is selected, then not run (after_others)
    path = tmp_path / "07_td3.py"
    path.write_text("import torch\n\ndef td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, "
                    "noise_clip, action_low, action_high):\n    return batch.reward\n")
    by_tier = {}
    for flag in (False, True):
        report = grade(path, extended=flag)
        by_tier[flag] = {c.name: c for e in report.exercises if e.name == "td3_target" for c in e.checks}
    assert "test_td3_learns_halfcheetah" not in by_tier[False]
    assert "needs every other check" in by_tier[True]["test_td3_learns_halfcheetah"].feedback


def test_in_notebook_check_reports_failed_assertions_without_grader_internals():
    from grader import check

    def linear_epsilon(step, eps_start, eps_end, decay_steps):
        return 0.5

    report = check("linear_epsilon", {"linear_epsilon": linear_epsilon})
    assert report.total > 0 and report.passed == 0 and "FAIL" in repr(report)
    assert "object at 0x" not in repr(report) and "where" not in repr(report)
