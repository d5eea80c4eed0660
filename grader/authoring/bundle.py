"""The student bundle: the course without solutions/ and without hidden checks.

``grader bundle OUT`` copies what a student needs -- notebooks/, course/, the
grader with its public checks, the set-up files -- and removes, with one
:mod:`ast` pass over each suite file, every check declared
``visibility="hidden"``, and from each suite's ``EQUATION_CHECKS`` the names of those checks.
Nothing else changes: the in-notebook ``check()`` then runs exactly the public checks that the
full grader runs.

Its README is the student's (``docs/student_README.md``: set-up, the notebooks, ``check()``,
handing in, ``grader doctor``), not the repository's, whose instructor and contributor sections
name commands that need what the bundle leaves out (``grader solve``, ``./dev test``). The table
of notebooks is taken from the repository's README, so that it is written once.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

from grader import REPO_ROOT
from grader.authoring.registry import SUITES_DIR, check_decorator, load_suite

SHIPPED = ("course", "grader", "notebooks", "pyproject.toml", "dev")
STUDENT_README = REPO_ROOT / "docs" / "student_README.md"


def _is_hidden(node: ast.stmt) -> bool:
    if not isinstance(node, ast.FunctionDef):
        return False
    dec = check_decorator(node)
    if dec is None:
        return False
    return any(kw.arg == "visibility" and ast.literal_eval(kw.value) == "hidden" for kw in dec.keywords)


def strip_hidden_checks(source: str) -> str:
    """``source`` without its hidden checks (decorators included)."""
    tree = ast.parse(source)
    lines = source.split("\n")
    drop: set[int] = set()
    for node in tree.body:
        if _is_hidden(node):
            start = min(d.lineno for d in node.decorator_list)
            drop.update(range(start - 1, node.end_lineno))
    kept = [line for i, line in enumerate(lines) if i not in drop]
    return "\n".join(kept)


def strip_hidden_equation_checks(source: str, public: set[tuple[str, str]]) -> str:
    """A suite's ``__init__.py`` whose ``EQUATION_CHECKS`` names only the ``public`` checks,
    ``(exercise, check name)`` pairs (the bundle has no others)."""
    tree = ast.parse(source)
    lines = source.split("\n")
    for node in tree.body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == ["EQUATION_CHECKS"]:
            declared = ast.literal_eval(node.value)
            kept = {ex: tuple(n for n in names if (ex, n) in public) for ex, names in declared.items()}
            body = "".join(f"\n    {ex!r}: {names!r}," for ex, names in kept.items())
            lines[node.lineno - 1:node.end_lineno] = f"EQUATION_CHECKS = {{{body}\n}}".split("\n")
    return "\n".join(lines)


def notebooks_table(readme: str) -> str:
    """The first Markdown table of ``readme`` (the repository's list of notebooks)."""
    lines = readme.split("\n")
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end])


def student_readme() -> str:
    table = notebooks_table((REPO_ROOT / "README.md").read_text())
    return STUDENT_README.read_text().replace("{notebooks}", table)


def write_bundle(out: Path) -> Path:
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; choose a new folder")
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", ".ipynb_checkpoints")
    for name in SHIPPED:
        src = REPO_ROOT / name
        if src.is_dir():
            shutil.copytree(src, out / name, ignore=ignore)
        else:
            out.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, out / name)
    (out / "README.md").write_text(student_readme())
    for file in (out / "grader" / SUITES_DIR.name).rglob("test_*.py"):
        file.write_text(strip_hidden_checks(file.read_text()))
    for init in (out / "grader" / SUITES_DIR.name).glob("nb*/__init__.py"):
        public = {(c.spec.exercise, c.name) for c in load_suite(init.parent.name, extended=True).checks
                  if c.spec.visibility == "public"}
        init.write_text(strip_hidden_equation_checks(init.read_text(), public))
    return out
