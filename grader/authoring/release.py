"""Release by notebook: what a release through notebook NN holds, so that no student holds an
answer before its notebook closes.

A release through NN ships notebooks 01..NN. Notebooks ``first_open``..NN are open (by default NN
alone); the ones before are closed. A course module that embodies the answer to an exercise says so
in a literal at its top level, read here with :mod:`ast` (nothing is imported)::

    ANSWERS = {"09_a2c_gae": ("gae_advantages",), "04_reinforce": ("reward_to_go",)}

It ships only once every notebook it answers is closed, and so does every course module that
imports it (directly or through another): ``course.ppo`` imports ``course.gae``, so PPO's agent
ships with notebook 10, once 04 and 09 are closed. The same release decides which course modules
the student process sees when notebook NN is graded (``course_files``), so a submission cannot call
what its own students' bundle does not hold. ``tests/grader/test_release.py`` proves the
declarations complete: no exercise of an open notebook can be answered by calling a function of the
release.
"""

from __future__ import annotations

import ast
import re
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

from grader import REPO_ROOT

COURSE_DIR = REPO_ROOT / "course"
NOTEBOOKS_DIR = REPO_ROOT / "notebooks"


def number(notebook: str) -> int:
    """``"09_a2c_gae"`` (or ``"nb09_a2c_gae"``, ``"09"``) -> 9."""
    match = re.match(r"(?:nb)?(\d\d)", notebook)
    if not match:
        raise ValueError(f"not a notebook name: {notebook!r}")
    return int(match.group(1))


def notebook_names(notebooks_dir: Path = NOTEBOOKS_DIR) -> list[str]:
    """The course's notebooks, in order: ``["01_mdp", ...]``."""
    return sorted(p.stem for p in notebooks_dir.glob("[0-9][0-9]_*.ipynb"))


def _literal(tree: ast.Module, name: str):
    for node in tree.body:
        if isinstance(node, ast.Assign) and [getattr(t, "id", None) for t in node.targets] == [name]:
            return ast.literal_eval(node.value)
    return None


@cache
def _parsed(path: Path) -> ast.Module:
    return ast.parse(path.read_text(), filename=str(path))


def declared_answers(path: Path) -> dict[str, tuple[str, ...]]:
    """A course module's ``ANSWERS``: notebook -> the exercises it answers (empty: none)."""
    declared = _literal(_parsed(path), "ANSWERS") or {}
    if not isinstance(declared, dict) or not all(
            isinstance(nb, str) and isinstance(ex, tuple) for nb, ex in declared.items()):
        raise ValueError(f"{path}: ANSWERS must be a dict of notebook name -> tuple of exercise names")
    return declared


def course_imports(path: Path, course_dir: Path = COURSE_DIR) -> set[str]:
    """The course modules (file stems) that the module at ``path`` imports, at any depth of its code."""
    found: set[str] = set()
    for node in ast.walk(_parsed(path)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "course" and len(parts) > 1 and (course_dir / f"{parts[1]}.py").is_file():
                found.add(parts[1])
    return found - {path.stem}


@dataclass
class Release:
    through: int
    first_open: int
    notebooks: list[str]
    course_modules: list[str]  # file stems of course/*.py that ship ("__init__" included)
    withheld: dict[str, str] = field(default_factory=dict)  # module -> why

    def course_files(self, course_dir: Path = COURSE_DIR) -> list[Path]:
        return [course_dir / f"{m}.py" for m in self.course_modules]


def release(through: int | str, first_open: int | str | None = None, *,
            course_dir: Path = COURSE_DIR, notebooks_dir: Path = NOTEBOOKS_DIR) -> Release:
    """The release through notebook ``through`` with notebooks ``first_open``..``through`` open."""
    through = number(f"{int(through):02d}") if isinstance(through, int) else number(through)
    first_open = through if first_open is None else (
        int(first_open) if isinstance(first_open, int) else number(first_open))
    if not 1 <= first_open <= through:
        raise ValueError(f"the first open notebook ({first_open:02d}) must be between 01 and {through:02d}")
    names = [n for n in notebook_names(notebooks_dir) if number(n) <= through]
    if notebooks_dir.is_dir() and (not names or number(names[-1]) != through):  # (Gradescope's zip has none)
        raise ValueError(f"the course has no notebook {through:02d}")
    modules = sorted(p.stem for p in course_dir.glob("*.py"))
    withheld: dict[str, str] = {}
    for m in modules:
        open_answers = [f"{nb}: {', '.join(ex)}" for nb, ex in declared_answers(course_dir / f"{m}.py").items()
                        if number(nb) >= first_open]
        if open_answers:
            withheld[m] = "answers " + "; ".join(open_answers)
    changed = True
    while changed:  # a module that imports a withheld one cannot ship either
        changed = False
        for m in modules:
            if m in withheld:
                continue
            blocked = sorted(course_imports(course_dir / f"{m}.py", course_dir) & withheld.keys())
            if blocked:
                withheld[m] = f"imports course.{blocked[0]}, which is withheld"
                changed = True
    return Release(through, first_open, names, [m for m in modules if m not in withheld], withheld)
