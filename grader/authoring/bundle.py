"""The student bundle: the course without solutions/ and without hidden checks.

``grader bundle OUT`` copies what a student needs -- notebooks/, course/, the
grader with its public checks, the set-up files -- and removes, with one
:mod:`ast` pass over each suite file, every check declared
``visibility="hidden"``, and from each suite's ``EQUATION_CHECKS`` the names of those checks.
Nothing else changes: the in-notebook ``check()`` then runs exactly the public checks that the
full grader runs.

``grader bundle OUT --through NN`` is the release through notebook NN (:mod:`grader.authoring.release`):
notebooks 01..NN and their suites, and only the course modules that answer no exercise of a
notebook still open (``--open-from KK``: notebooks KK..NN are open; by default NN alone). Without
``--through`` the bundle is the release through the last notebook.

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
from grader.authoring.release import Release, notebook_names, number, release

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


def student_readme(through: int | None = None) -> str:
    """The student's README, its table of notebooks cut after notebook ``through``."""
    rows = notebooks_table((REPO_ROOT / "README.md").read_text()).split("\n")
    head, body = rows[:2], rows[2:]
    if through is not None:
        body = [row for row in body if int(row.split("|")[1]) <= through]
    return STUDENT_README.read_text().replace("{notebooks}", "\n".join(head + body))


def _released(rel: Release, name: str, path: Path) -> bool:
    """Whether ``path`` (under the shipped folder ``name``) belongs to the release."""
    if name == "notebooks" and path.suffix == ".ipynb":
        return path.stem in rel.notebooks
    if name == "course" and path.suffix == ".py" and path.parent == REPO_ROOT / "course":
        return path.stem in rel.course_modules
    if name == "grader" and path.parent == SUITES_DIR and path.name[:2] == "nb":
        return number(path.name) <= rel.through
    return True


def write_bundle(out: Path, through: int | None = None, first_open: int | None = None) -> Path:
    out = Path(out)
    if out.exists():
        raise FileExistsError(f"{out} exists; choose a new folder")
    rel = release(number(notebook_names()[-1]) if through is None else through, first_open)
    junk = shutil.ignore_patterns("__pycache__", "*.pyc", ".ipynb_checkpoints")

    for name in SHIPPED:
        src = REPO_ROOT / name
        if src.is_dir():
            def ignore(folder, names, name=name):
                return set(junk(folder, names)) | {
                    n for n in names if not _released(rel, name, Path(folder) / n)}
            shutil.copytree(src, out / name, ignore=ignore)
        else:
            out.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, out / name)
    (out / "README.md").write_text(student_readme(rel.through))
    for file in (out / "grader" / SUITES_DIR.name).rglob("test_*.py"):
        file.write_text(strip_hidden_checks(file.read_text()))
    for init in (out / "grader" / SUITES_DIR.name).glob("nb*/__init__.py"):
        public = {(c.spec.exercise, c.name) for c in load_suite(init.parent.name, extended=True).checks
                  if c.spec.visibility == "public"}
        init.write_text(strip_hidden_equation_checks(init.read_text(), public))
    return out
