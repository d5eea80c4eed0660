"""The student bundle: the course without solutions/ and without hidden checks.

``grader bundle OUT`` copies what a student needs -- notebooks/, course/, the
grader with its public checks, the set-up files -- and removes, with one
:mod:`ast` pass over each suite file, every check declared
``visibility="hidden"``. Nothing else changes: the in-notebook ``check()``
then runs exactly the public checks that the full grader runs.
"""

from __future__ import annotations

import ast
import shutil
from pathlib import Path

from grader.registry import SUITES_DIR, check_decorator

REPO_ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ("course", "grader", "notebooks", "pyproject.toml", "dev", "README.md")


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
    for file in (out / "grader" / SUITES_DIR.name).rglob("test_*.py"):
        file.write_text(strip_hidden_checks(file.read_text()))
    return out
