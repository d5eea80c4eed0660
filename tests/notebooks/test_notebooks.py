"""The committed student notebooks: clean, wired to their suite, in sync with solutions/."""

import re

import nbformat
import pytest

from grader.authoring import build
from grader.judging.extract import Status, read_submission
from grader.authoring.registry import suite_for_notebook

NOTEBOOKS = build.student_notebooks()
ids = [p.stem for p in NOTEBOOKS]


@pytest.fixture(params=NOTEBOOKS, ids=ids)
def nb_path(request):
    return request.param


def test_valid_and_without_outputs(nb_path):
    nb = nbformat.read(nb_path, as_version=4)
    nbformat.validate(nb)
    dirty = [i + 1 for i, c in enumerate(nb.cells) if c.cell_type == "code" and (c.outputs or c.execution_count)]
    assert not dirty, f"cells {dirty} carry outputs: clear them before committing"
    assert nb.metadata["course"]["notebook"] == nb_path.stem
    assert nb.metadata["kernelspec"]["name"] == "python3"


def test_stubs_match_solutions(nb_path):
    assert build.stub_drift(nb_path) == [], "run `./dev grader stubs --write`"


def test_every_exercise_cell_is_tagged_and_self_checked(nb_path):
    nb = nbformat.read(nb_path, as_version=4)
    suite = suite_for_notebook(nb_path.stem)
    tagged = {c.metadata.get("course", {}).get("exercise") for c in nb.cells if c.cell_type == "code"}
    assert set(suite.exercises) <= tagged
    code = "\n".join(c.source for c in nb.cells if c.cell_type == "code")
    for ex in suite.exercises:
        assert re.search(rf"check\(\s*[\"']{ex}[\"']\s*\)", code), f"no check('{ex}') cell"


def test_each_exercise_cell_runs_alone_with_the_notebooks_imports(nb_path):
    """What the grader does: the imports of the notebook, then the exercise cell."""
    suite = suite_for_notebook(nb_path.stem)
    sub = read_submission(nb_path, suite.exercises)
    namespace: dict = {}
    for statement in sub.imports:
        exec(statement, namespace)
    nb = nbformat.read(nb_path, as_version=4)
    cells = build.exercise_cells(nb, suite.exercises)
    for ex in suite.exercises:
        assert sub.exercises[ex].status is Status.NOT_IMPLEMENTED
        exec(nb.cells[cells[ex]].source, namespace)  # e.g. annotations need their imports
        with pytest.raises(NotImplementedError):
            namespace[ex](*[None] * namespace[ex].__code__.co_argcount)


def test_compared_outputs_have_a_reference(nb_path):
    """A cell marked for output comparison carries its expected text, and the
    solved notebook turns that text into the output nbval compares."""
    nb = nbformat.read(nb_path, as_version=4)
    solved = build.solved_notebook(nb_path)
    for cell, solved_cell in zip(nb.cells, solved.cells):
        if cell.cell_type == "code" and cell.source.startswith("# NBVAL_CHECK_OUTPUT"):
            expected = cell.metadata.get("course", {}).get("expected_stdout")
            assert expected, "an NBVAL_CHECK_OUTPUT cell needs metadata course.expected_stdout"
            assert solved_cell.outputs[0].text == expected and solved_cell.execution_count
