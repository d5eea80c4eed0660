"""The catalogue read from source agrees with the code, and every exercise is
wired end to end: checks (public and hidden), a solution, a notebook cell."""

import importlib
import inspect

import pytest

from grader import build
from grader.checks import CheckSpec, check
from grader.registry import load_suite, suite_keys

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
