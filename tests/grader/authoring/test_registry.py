"""The catalogue read from source agrees with the code, and every exercise is
wired end to end: checks (public and hidden), a solution, a notebook cell."""

import importlib
import inspect

import pytest

from grader.authoring import build
from grader.checks import CheckSpec, check
from grader.authoring.registry import load_suite, suite_keys

SUITES = [load_suite(k) for k in suite_keys()]


@pytest.mark.parametrize("suite", SUITES, ids=lambda s: s.key)
def test_ast_catalogue_matches_the_decorators(suite):
    for c in suite.checks:
        module = importlib.import_module(f"grader.suites.{suite.key}.{c.file.stem}")
        assert getattr(module, c.name).__check__ == c.spec


@pytest.mark.parametrize("suite", SUITES, ids=lambda s: s.key)
def test_every_exercise_has_public_and_hidden_checks_and_a_solution(suite):
    solutions = importlib.import_module(f"solutions.{suite.key}")
    for ex in suite.exercises:
        kinds = {c.spec.visibility for c in suite.checks_for(ex)}
        assert kinds == {"public", "hidden"}, ex
        fn = getattr(solutions, ex)
        assert inspect.getdoc(fn), f"{ex}: the docstring is the student's spec"
        assert all(c.spec.message.strip() for c in suite.checks_for(ex))


def test_exercise_names_are_unique_across_the_course():
    names = [ex for s in SUITES for ex in s.exercises]
    assert len(names) == len(set(names))  # check("name") in a notebook must be unambiguous


@pytest.mark.parametrize("suite", SUITES, ids=lambda s: s.key)
def test_public_checks_do_not_use_the_solutions(suite):
    """The student bundle ships public checks without solutions/."""
    for c in suite.checks:
        if c.spec.visibility == "public":
            module = importlib.import_module(f"grader.suites.{suite.key}.{c.file.stem}")
            params = inspect.signature(getattr(module, c.name)).parameters
            assert "reference" not in params, c.name


@pytest.mark.parametrize("suite", SUITES, ids=lambda s: s.key)
def test_a_notebook_suite_stays_within_a_minute(suite):
    assert sum(c.spec.timeout for c in suite.checks) <= 60 * len(suite.exercises)


def test_check_rejects_bad_declarations():
    with pytest.raises(ValueError):
        check(exercise="x", points=1, visibility="secret", message="m")
    with pytest.raises(ValueError):
        check(exercise="x", points=0, visibility="public", message="m")
    spec = check(exercise="x", points=1, visibility="public", message="m")(lambda: None).__check__
    assert spec == CheckSpec("x", 1.0, "public", "m")


def test_stubs_are_signature_docstring_and_raise():
    src = build.solution_sources(load_suite("nb01_mdp"))["greedy_policy"]
    stub = build.stub_from_solution(src)
    assert stub.startswith("def greedy_policy(mdp: TabularMDP, V: np.ndarray) -> np.ndarray:")
    assert build.stub_from_solution(src, 3).rstrip().endswith(
        """raise NotImplementedError('exercise 3: write `greedy_policy` in place of this line, run its cell, """
        """then check("greedy_policy")')""")
    assert "argmax" not in stub.split('"""')[-1]  # no solution code after the docstring


@pytest.mark.parametrize("suite", [load_suite(k, extended=True) for k in suite_keys()], ids=lambda s: s.key)
def test_every_exercise_declares_the_checks_of_its_equation(suite):
    """EQUATION_CHECKS (grader/judging/runner.py: partial_credit): at least one check of the standard tier
    per exercise tests its equation, so that every answer is held to the rule."""
    for ex in suite.exercises:
        standard = {c.name for c in suite.checks_for(ex) if c.spec.tier == "standard"}
        assert set(suite.equation_checks_for(ex)) & standard, f"{suite.key} {ex}: no equation check"


def test_equation_checks_are_validated():
    from grader.authoring.registry import _equation_checks

    suite = load_suite("nb01_mdp")
    good = dict(suite.equation_checks)
    checks = list(suite.checks)
    assert _equation_checks("nb01_mdp", good, suite.exercises, checks) == suite.equation_checks
    for bad in (None, {**good, "extra": ()}, {k: v for k, v in good.items() if k != "greedy_policy"},
                {**good, "greedy_policy": ("test_no_such_check",)},
                {**good, "greedy_policy": ("test_terminal_states",)}):  # a check of another exercise
        with pytest.raises(ValueError):
            _equation_checks("nb01_mdp", bad, suite.exercises, checks)
    q = load_suite("nb02_tabular_q_learning")
    learning = {**dict(q.equation_checks), "sarsa_update": ("test_learns_safe_cliff_path",)}
    with pytest.raises(ValueError, match="learning checks"):
        _equation_checks("nb02", learning, q.exercises, list(q.checks))
