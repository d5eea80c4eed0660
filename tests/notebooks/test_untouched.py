"""An untouched student notebook guides instead of crashing: run top to bottom (fast mode) before any
exercise is written, nothing raises, every cell that needs an exercise prints the one line "needs `name`
(exercise N) first" and nothing else, and every check() says the exercise is not implemented yet.

What nbval does for the solved notebooks, on the student notebooks as they are committed. Cheap: the
cells that would train are guarded, so they skip."""

import ast
import re

import nbformat
import pytest
from nbclient import NotebookClient

from grader.authoring import build
from grader.authoring.registry import suite_for_notebook

NOTEBOOKS = build.student_notebooks()
GUARD = re.compile(r"^(?:# NBVAL\w*\n)*if guide\.ready\(([\w, ]+)\):\n")


def _text(cell) -> str:
    """What a cell showed: its streams and the plain text of its results, in order."""
    parts = []
    for out in cell.outputs:
        if out.output_type == "stream":
            parts.append(out.text)
        elif out.output_type in ("execute_result", "display_data"):
            parts.append(out.data.get("text/plain", "<" + ", ".join(out.data) + ">") + "\n")
    return "".join(parts)


def _exercises_called(source: str, exercises) -> set[str]:
    try:
        tree = ast.parse(source)
    except SyntaxError:
        return set()
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id in exercises}


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_untouched_notebook_runs_and_says_what_is_missing(nb_path, monkeypatch):
    monkeypatch.setenv("COURSE_FAST", "1")  # the kernel inherits the environment
    monkeypatch.setenv("COURSE_PROGRESS", "0")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    suite = suite_for_notebook(nb_path.stem)
    number = {ex: i + 1 for i, ex in enumerate(suite.exercises)}
    nb = nbformat.read(nb_path, as_version=4)
    # raises CellExecutionError, with the cell and its traceback, if any cell raises
    NotebookClient(nb, timeout=300, kernel_name="python3",
                   resources={"metadata": {"path": str(nb_path.parent)}}).execute()
    guarded = 0
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        where = f"{nb_path.name}, cell {i + 1}"
        if cell.metadata.get("course", {}).get("exercise"):
            assert not cell.outputs, f"{where}: an exercise cell only defines its function"
            continue
        check = re.fullmatch(r"check\(\s*[\"'](\w+)[\"']\s*\)\s*", cell.source)
        if check:
            assert _text(cell) == f"{check[1]}: not implemented yet (it raises NotImplementedError)\n", where
            continue
        guard = GUARD.match(cell.source)
        called = _exercises_called(cell.source, suite.exercises)
        if guard is None:
            assert not called, f"{where} calls {sorted(called)} without `if guide.ready(...)`"
            continue
        needed = [name.strip() for name in guard[1].split(",")]
        assert set(needed) <= set(suite.exercises), f"{where}: guide.ready({guard[1]}) names a non-exercise"
        first = min(needed, key=number.get)  # all unwritten: the first by number is the one to do first
        assert _text(cell) == f"needs `{first}` (exercise {number[first]}) first\n", where
        guarded += 1
    assert guarded > 0


@pytest.mark.parametrize("nb_path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_guide_numbers_are_the_notebooks(nb_path):
    """The Guide's numbers, the stubs' messages and the "Exercise N" headings agree (the suite's order)."""
    suite = suite_for_notebook(nb_path.stem)
    nb = nbformat.read(nb_path, as_version=4)
    expected = ", ".join(f"{ex}={i + 1}" for i, ex in enumerate(suite.exercises))
    assert any(f"guide = Guide({expected})" in c.source for c in nb.cells if c.cell_type == "code")
    headings = [int(m) for c in nb.cells if c.cell_type == "markdown"
                for m in re.findall(r"^#+ Exercise (\d+)", c.source, flags=re.M)]
    assert headings == list(range(1, len(suite.exercises) + 1))
    cells = build.exercise_cells(nb, suite.exercises)
    for i, ex in enumerate(suite.exercises):
        assert f"raise NotImplementedError('exercise {i + 1}: write `{ex}`" in nb.cells[cells[ex]].source
