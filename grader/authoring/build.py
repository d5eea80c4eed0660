"""One source for every answer: stubs and solved notebooks from ``solutions/``.

* The stub of an exercise is its reference solution's signature and docstring
  followed by ``raise NotImplementedError("exercise N: ...")``, a message that
  names the exercise and what to do (N is its place in the suite's
  ``EXERCISES``, the notebook's numbering); the student notebook's exercise
  cell must be exactly that (``grader stubs`` and the test suite fail on
  drift, ``grader stubs --write`` repairs it).
* The solved notebook is the student notebook with every exercise cell
  replaced by the reference function's full source.

An exercise cell is found by its metadata ``{"course": {"exercise": NAME}}``
or, failing that, by a top-level ``def NAME`` in the cell.
"""

from __future__ import annotations

import ast
import importlib
import inspect
from pathlib import Path

import nbformat

from grader import REPO_ROOT
from grader.authoring.registry import Suite, suite_for_notebook

NOTEBOOKS_DIR = REPO_ROOT / "notebooks"


def solution_sources(suite: Suite) -> dict[str, str]:
    """The source of each exercise's reference function, by name."""
    module = importlib.import_module(f"solutions.{suite.key}")
    return {name: inspect.getsource(getattr(module, name)).rstrip() + "\n" for name in suite.exercises}


def stub_from_solution(source: str, number: int | None = None) -> str:
    """Signature and docstring of ``source``'s function, then ``raise NotImplementedError(...)`` with
    a message for the student who calls it before writing it (exercise ``number``)."""
    tree = ast.parse(source)
    fn = tree.body[0]
    if not isinstance(fn, ast.FunctionDef) or ast.get_docstring(fn) is None:
        raise ValueError("an exercise solution must be a function with a docstring")
    lines = source.split("\n")
    doc_end = fn.body[0].end_lineno  # the docstring is the first statement
    head = "\n".join(lines[:doc_end])
    indent = " " * fn.body[0].col_offset
    exercise = f"exercise {number}" if number else "this exercise"
    message = f"{exercise}: write `{fn.name}` in place of this line, run its cell, then check(\"{fn.name}\")"
    return f"{head}\n{indent}raise NotImplementedError({message!r})\n"


def _suite_of(nb_path: Path) -> Suite:
    suite = suite_for_notebook(Path(nb_path).stem)
    if suite is None:
        raise KeyError(f"{nb_path}: no grader suite for this notebook")
    return suite


def exercise_cells(nb, exercises: tuple[str, ...]) -> dict[str, int]:
    """Index of the cell holding each exercise (metadata first, then a top-level def)."""
    cells: dict[str, int] = {}
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "code":
            continue
        tagged = cell.metadata.get("course", {}).get("exercise")
        if tagged in exercises:
            cells[tagged] = i
            continue
        try:
            tree = ast.parse(cell.source)
        except SyntaxError:
            continue
        for node in tree.body:
            if isinstance(node, ast.FunctionDef) and node.name in exercises and node.name not in cells:
                cells[node.name] = i
    return cells


def _replace_exercises(nb_path: Path, make_source) -> nbformat.NotebookNode:
    nb = nbformat.read(nb_path, as_version=4)
    suite = _suite_of(nb_path)
    sources = solution_sources(suite)
    cells = exercise_cells(nb, suite.exercises)
    missing = set(suite.exercises) - set(cells)
    if missing:
        raise ValueError(f"{nb_path}: no exercise cell for {sorted(missing)}")
    for name, i in cells.items():
        nb.cells[i].source = make_source(sources[name], suite.exercises.index(name) + 1).rstrip("\n")
        nb.cells[i].metadata.setdefault("course", {})["exercise"] = name
    return nb


def solved_notebook(nb_path: Path) -> nbformat.NotebookNode:
    """Exercise cells filled in from solutions/, and reference outputs attached.

    A student notebook carries no outputs. A cell whose printed output CI should
    compare keeps the expected text in its metadata, ``{"course":
    {"expected_stdout": "..."}}``, and starts with ``# NBVAL_CHECK_OUTPUT``; here
    that text becomes the cell's stored output, which nbval compares (after
    tests/nbval_sanitize.cfg) with what the cell prints.
    """
    nb = _replace_exercises(nb_path, lambda src, number: src)
    for cell in nb.cells:
        expected = cell.metadata.get("course", {}).get("expected_stdout") if cell.cell_type == "code" else None
        if expected is not None:
            if not cell.source.startswith("# NBVAL_CHECK_OUTPUT"):
                raise ValueError(f"{nb_path}: a cell with expected_stdout must start with # NBVAL_CHECK_OUTPUT")
            cell.outputs = [nbformat.v4.new_output("stream", name="stdout", text=expected)]
            cell.execution_count = 1
    return nb


def stubbed_notebook(nb_path: Path) -> nbformat.NotebookNode:
    return _replace_exercises(nb_path, stub_from_solution)


def write_solved(nb_paths, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for nb_path in nb_paths:
        nb = solved_notebook(Path(nb_path))
        nb.metadata.setdefault("course", {})["solved"] = True
        target = out_dir / Path(nb_path).name
        nbformat.write(nb, target)
        written.append(target)
    return written


def stub_drift(nb_path: Path) -> list[str]:
    """Exercise cells whose text differs from the stub generated from solutions/."""
    current = nbformat.read(nb_path, as_version=4)
    expected = stubbed_notebook(nb_path)
    suite = _suite_of(nb_path)
    cells = exercise_cells(current, suite.exercises)
    return [name for name, i in cells.items() if current.cells[i].source != expected.cells[i].source]


def write_stubs(nb_path: Path) -> None:
    nb = stubbed_notebook(nb_path)
    nbformat.write(nb, nb_path)


def student_notebooks() -> list[Path]:
    return sorted(p for p in NOTEBOOKS_DIR.glob("[0-9][0-9]_*.ipynb"))

