"""Find a submission's exercises without running any of it.

A submission is a notebook (``.ipynb``) or a Python file. Its code is cut into
chunks -- a notebook's code cells, a Python file's top-level blocks -- and each
chunk is parsed (never executed) to find the top-level ``def`` of every
exercise. An exercise cell is recognised by its name, so a student who loses the
cell's metadata (copy-paste into a new cell, another editor) loses nothing.

What the student process later runs for an exercise is the *definitions* of its chunk
only: imports, ``def``/``class`` statements and assignments of literal
constants. Anything else in that cell -- a test call, a training loop -- is
dropped, and so is every other cell except its import statements, which are
collected (as text) so that ``np`` and friends mean what they meant in the
notebook.
"""

from __future__ import annotations

import ast
import json
import re
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path


class Status(str, Enum):
    FOUND = "found"
    MISSING = "missing"  # no definition of this exercise anywhere
    NOT_IMPLEMENTED = "not_implemented"  # still the stub: raise NotImplementedError
    SYNTAX_ERROR = "syntax_error"


@dataclass(frozen=True)
class Exercise:
    name: str
    status: Status
    source: str = ""  # definitions to execute (FOUND only)
    where: str = ""  # "cell 7" / "lines 10-42", for messages
    error: str = ""  # the syntax error, for SYNTAX_ERROR


@dataclass
class Submission:
    path: Path
    exercises: dict[str, Exercise] = field(default_factory=dict)
    imports: list[str] = field(default_factory=list)  # import statements found in any chunk
    notebook: str | None = None  # the notebook id found in metadata ("01_mdp"), if any


class SubmissionError(Exception):
    """The file cannot be read as a submission at all (missing, not a notebook, corrupt)."""


@dataclass(frozen=True)
class _Chunk:
    source: str
    where: str
    first_line: int  # 1-based line of the chunk in the file (1 for a cell)
    tagged: str | None = None  # exercise name from cell metadata, if any


_MAGIC = re.compile(r"^\s*[%!]")
_DEF = re.compile(r"^(?:async\s+)?def\s+([A-Za-z_]\w*)\s*\(", re.MULTILINE)
_KEEP = (ast.Import, ast.ImportFrom, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)


MAX_SUBMISSION_BYTES = 64 << 20  # a notebook with its outputs (plots included) is a few MB


def read_submission(path: Path, exercises: tuple[str, ...]) -> Submission:
    """Parse ``path`` and locate each of ``exercises``; raises SubmissionError, and nothing else,
    whatever the file holds (the file is the student's: deep nesting, huge numbers, pathological
    code). A cell that cannot be parsed costs the exercises it defines, as a syntax error does."""
    return parse_submission(path).locate(exercises)


@dataclass
class ParsedFile:
    """A submission read and cut into chunks, before its exercises are located: what a batch's
    plan learns the notebook from and the grading step then uses, so that each file is parsed once."""

    path: Path
    notebook: str | None  # the notebook id found in metadata, if any
    chunks: list[_Chunk]

    def locate(self, exercises: tuple[str, ...]) -> Submission:
        sub = Submission(self.path, notebook=self.notebook)
        found: dict[str, Exercise] = {}
        for chunk in self.chunks:
            _scan(chunk, exercises, found, sub.imports)
        for name in exercises:
            sub.exercises[name] = found.get(name, Exercise(name, Status.MISSING))
        return sub


def parse_submission(path: Path) -> ParsedFile:
    """Read ``path`` and cut it into chunks (see :func:`read_submission`); raises SubmissionError only."""
    path = Path(path)
    if not path.exists():
        raise SubmissionError(f"{path}: no such file")
    if not path.is_file():
        raise SubmissionError(f"{path}: not a file")
    if path.stat().st_size > MAX_SUBMISSION_BYTES:
        raise SubmissionError(f"{path}: {path.stat().st_size >> 20} MB, larger than any notebook "
                              f"({MAX_SUBMISSION_BYTES >> 20} MB); clear its outputs and hand it in again")
    try:
        text = path.read_text(encoding="utf-8")
    except (UnicodeDecodeError, OSError) as err:
        raise SubmissionError(f"{path}: cannot be read as UTF-8 text ({err.__class__.__name__})") from err
    notebook = None
    if path.suffix == ".ipynb":
        chunks, notebook = _notebook_chunks(path, text)
    elif path.suffix == ".py":
        chunks = _python_chunks(text)
    else:
        raise SubmissionError(f"{path}: expected a .ipynb notebook or a .py file")
    return ParsedFile(path, notebook, chunks)


def _notebook_chunks(path: Path, text: str) -> tuple[list[_Chunk], str | None]:
    try:
        nb = json.loads(text)
    except json.JSONDecodeError as err:
        raise SubmissionError(f"{path}: not valid notebook JSON (line {err.lineno}: {err.msg}); "
                              "was the file truncated or edited by hand?") from err
    except (RecursionError, MemoryError, ValueError) as err:  # nested too deeply; a number too long to read
        raise SubmissionError(f"{path}: not a notebook (its JSON cannot be read: {type(err).__name__})") from None
    if not isinstance(nb, dict) or not isinstance(nb.get("cells"), list):
        raise SubmissionError(f"{path}: JSON, but not a Jupyter notebook (no list of cells)")
    chunks = []
    for i, cell in enumerate(nb["cells"]):
        if not isinstance(cell, dict) or cell.get("cell_type") != "code":
            continue
        src = cell.get("source", "")
        src = "".join(s for s in src if isinstance(s, str)) if isinstance(src, list) else \
            src if isinstance(src, str) else ""
        meta = cell.get("metadata") if isinstance(cell.get("metadata"), dict) else {}
        course = meta.get("course") if isinstance(meta.get("course"), dict) else {}
        tagged = course.get("exercise") if isinstance(course.get("exercise"), str) else None
        chunks.append(_Chunk(src, f"cell {i + 1}", 1, tagged))
    meta = nb.get("metadata") if isinstance(nb.get("metadata"), dict) else {}
    course = meta.get("course") if isinstance(meta.get("course"), dict) else {}
    notebook = course.get("notebook") if isinstance(course.get("notebook"), str) else None
    return chunks, notebook


def _python_chunks(text: str) -> list[_Chunk]:
    """The whole file if it parses; otherwise its top-level blocks, so that a
    syntax error costs only the block it is in."""
    try:
        ast.parse(text)
        return [_Chunk(text, "the file", 1)]
    except (SyntaxError, RecursionError, MemoryError, ValueError):
        pass
    lines = text.splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines)
              if line.strip() and not line[0].isspace() and not line.startswith(("#", ")", "]", "}"))
              and not (i > 0 and lines[i - 1].startswith("@"))]
    if not starts or starts[0] != 0:
        starts.insert(0, 0)
    bounds = list(zip(starts, starts[1:] + [len(lines)]))
    return [_Chunk("".join(lines[a:b]), f"lines {a + 1}-{b}", a + 1) for a, b in bounds]


def _scan(chunk: _Chunk, exercises: tuple[str, ...], found: dict[str, Exercise], imports: list[str]) -> None:
    source = "\n".join("pass" if _MAGIC.match(line) else line for line in chunk.source.split("\n"))
    try:
        tree = ast.parse(source)
    except (SyntaxError, RecursionError, MemoryError, ValueError) as err:  # ValueError: a null byte
        if isinstance(err, SyntaxError):
            line = (err.lineno or 1) + chunk.first_line - 1
            why = f"SyntaxError: {err.msg} (line {line})"
        else:
            why = f"SyntaxError: the code cannot be parsed ({type(err).__name__}: nested too deeply or too long?)"
        named = set(_DEF.findall(chunk.source)) | ({chunk.tagged} if chunk.tagged else set())
        for name in named & set(exercises):
            found[name] = Exercise(name, Status.SYNTAX_ERROR, where=chunk.where, error=why)
        return
    imports.extend(ast.get_source_segment(source, n) for n in tree.body
                   if isinstance(n, (ast.Import, ast.ImportFrom)))
    defined = {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))}
    wanted = set(defined) & set(exercises)
    if not wanted:
        return
    lines = source.split("\n")
    kept = [n for n in tree.body if isinstance(n, _KEEP) or _is_constant_assignment(n)]
    code = "\n".join(_with_decorators(lines, n) for n in kept)  # the cell's definitions, shared by its exercises
    for name in wanted:
        status = Status.NOT_IMPLEMENTED if _is_stub(defined[name]) else Status.FOUND
        found[name] = Exercise(name, status, code, chunk.where)


def _with_decorators(lines: list[str], node: ast.stmt) -> str:
    start = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])
    return "\n".join(lines[start - 1:node.end_lineno])


def _is_constant_assignment(node: ast.stmt) -> bool:
    if isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
        try:
            ast.literal_eval(node.value)
            return True
        except ValueError:
            return False
    return False


def _is_stub(fn: ast.FunctionDef) -> bool:
    """True if the body is (docstring,) ``raise NotImplementedError`` and nothing else."""
    body = fn.body
    if body and isinstance(body[0], ast.Expr) and isinstance(getattr(body[0], "value", None), ast.Constant) \
            and isinstance(body[0].value.value, str):
        body = body[1:]
    body = [n for n in body if not isinstance(n, ast.Pass)]
    if len(body) != 1 or not isinstance(body[0], ast.Raise) or body[0].exc is None:
        return False
    exc = body[0].exc.func if isinstance(body[0].exc, ast.Call) else body[0].exc
    return isinstance(exc, ast.Name) and exc.id == "NotImplementedError"
