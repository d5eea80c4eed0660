"""The catalogue of suites and checks, read from source without importing it.

Layout: one suite per notebook, ``grader/suites/nbNN_<name>/`` for
``notebooks/NN_<name>.ipynb`` and ``solutions/nbNN_<name>.py``. The suite's
``__init__.py`` declares ``EXERCISES`` (in notebook order) and ``EQUATION_CHECKS`` (per
exercise, the checks that test its equation: see :func:`partial_credit` in :mod:`grader.judging.runner`),
and may set ``MEMORY_LIMIT_MB``; its ``test_*.py`` files hold ``@check``-decorated tests.

Every check of an exercise is either a check of its *equation* (the values it computes, what
carries a gradient and what stays fixed) or of a *property* around it (shapes, inputs left
unchanged, ties, the rng used, side effects, a training run). ``EQUATION_CHECKS`` names the
first kind; every other check is of the second. A learning check (``after_others=True``) is
always a property check: it runs only after every other check passed.

The grader's own process reads all of this with :mod:`ast`: deciding points
never requires importing (let alone running) anything a submission touches,
and the same parse lets the student bundle drop the hidden checks.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from functools import cache
from pathlib import Path

from grader.checks import DEFAULT_TIMEOUT_S, CheckSpec, extended_tier

SUITES_DIR = Path(__file__).resolve().parent.parent / "suites"
DEFAULT_MEMORY_LIMIT_MB = 3072


@dataclass(frozen=True)
class Check:
    name: str  # the test function's name, unique among its exercise's checks
    file: Path
    spec: CheckSpec


@dataclass(frozen=True)
class Suite:
    key: str  # "nb01_mdp": the suite folder and the solutions module
    exercises: tuple[str, ...]
    checks: tuple[Check, ...]
    memory_limit_mb: int
    equation_checks: tuple[tuple[str, tuple[str, ...]], ...] = ()  # (exercise, check names): EQUATION_CHECKS

    @property
    def notebook(self) -> str:
        """The notebook's file stem, "01_mdp"."""
        return self.key[2:]

    @property
    def path(self) -> Path:
        return SUITES_DIR / self.key

    def checks_for(self, exercise: str) -> tuple[Check, ...]:
        return tuple(c for c in self.checks if c.spec.exercise == exercise)

    def equation_checks_for(self, exercise: str) -> tuple[str, ...]:
        """The names of the checks that test ``exercise``'s equation (the others test properties)."""
        return dict(self.equation_checks).get(exercise, ())

    def points_for(self, exercise: str) -> float:
        return sum(c.spec.points for c in self.checks_for(exercise))

    @property
    def total_points(self) -> float:
        return sum(c.spec.points for c in self.checks)


def _literal_assignments(tree: ast.Module) -> dict[str, object]:
    out = {}
    for node in tree.body:
        if isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name):
            try:
                out[node.targets[0].id] = ast.literal_eval(node.value)
            except ValueError:
                pass
    return out


def check_decorator(node: ast.FunctionDef) -> ast.Call | None:
    """The ``@check(...)`` call decorating ``node``, if any."""
    for dec in node.decorator_list:
        if isinstance(dec, ast.Call) and isinstance(dec.func, ast.Name) and dec.func.id == "check":
            return dec
    return None


def parse_checks(file: Path) -> list[Check]:
    tree = ast.parse(file.read_text(), filename=str(file))
    checks = []
    for node in tree.body:
        if not isinstance(node, ast.FunctionDef):
            continue
        dec = check_decorator(node)
        if dec is None:
            continue
        try:
            kwargs = {kw.arg: ast.literal_eval(kw.value) for kw in dec.keywords}
        except ValueError as err:
            raise ValueError(f"{file}:{node.lineno}: @check arguments must be literals") from err
        kwargs.setdefault("timeout", DEFAULT_TIMEOUT_S)
        checks.append(Check(node.name, file, CheckSpec(**kwargs)))
    return checks


def load_suite(key: str, extended: bool | None = None) -> Suite:
    """The suite ``key`` with the checks of the standard tier, and of the extended tier too when
    ``extended`` (default: :func:`grader.checks.extended_tier`, i.e. ``GRADER_EXTENDED``)."""
    return _load_suite(key, extended_tier() if extended is None else bool(extended))


@cache
def _load_suite(key: str, extended: bool) -> Suite:
    folder = SUITES_DIR / key
    init = folder / "__init__.py"
    if not init.is_file():
        raise KeyError(f"no grader suite {key!r} (looked for {init})")
    meta = _literal_assignments(ast.parse(init.read_text()))
    exercises = tuple(meta["EXERCISES"])
    every = [c for f in sorted(folder.glob("test_*.py")) for c in parse_checks(f)]  # both tiers
    checks = [c for c in every if extended or c.spec.tier == "standard"]
    names = [(c.spec.exercise, c.name) for c in checks]
    if len(set(names)) != len(names):
        raise ValueError(f"suite {key}: check names must be unique within an exercise")
    unknown = {c.spec.exercise for c in checks} - set(exercises)
    if unknown:
        raise ValueError(f"suite {key}: checks for undeclared exercises {sorted(unknown)}")
    order = {ex: i for i, ex in enumerate(exercises)}
    checks.sort(key=lambda c: order[c.spec.exercise])  # stable: file order within an exercise
    equations = _equation_checks(key, meta.get("EQUATION_CHECKS"), exercises, every)
    return Suite(key, exercises, tuple(checks), int(meta.get("MEMORY_LIMIT_MB", DEFAULT_MEMORY_LIMIT_MB)),
                 equations)


def _equation_checks(key: str, declared, exercises: tuple[str, ...], checks: list[Check]
                     ) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``EQUATION_CHECKS`` validated: a dict literal with one entry per exercise, each naming checks
    of that exercise (either tier) that are not learning checks. (The student bundle keeps only
    the public names, so an entry may be empty there; tests/grader/authoring/test_registry.py holds the
    repository's suites to at least one equation check per exercise.)"""
    if not isinstance(declared, dict) or set(declared) != set(exercises):
        raise ValueError(f"suite {key}: EQUATION_CHECKS must be a dict literal with one entry per exercise "
                         f"of EXERCISES, each a tuple of the checks that test its equation")
    out = []
    for ex in exercises:
        names = tuple(declared[ex])
        if not all(isinstance(n, str) for n in names) or len(set(names)) != len(names):
            raise ValueError(f"suite {key}: EQUATION_CHECKS[{ex!r}] must be a tuple of distinct check names")
        own = {c.name: c for c in checks if c.spec.exercise == ex}
        unknown = [n for n in names if n not in own]
        if unknown:
            raise ValueError(f"suite {key}: EQUATION_CHECKS[{ex!r}] names no check of {ex}: {unknown}")
        learning = [n for n in names if own[n].spec.after_others]
        if learning:
            raise ValueError(f"suite {key}: EQUATION_CHECKS[{ex!r}] names learning checks {learning}: "
                             "they run only after every other check passed, so they are property checks")
        out.append((ex, names))
    return tuple(out)


def suite_keys() -> list[str]:
    return sorted(p.name for p in SUITES_DIR.iterdir() if (p / "__init__.py").is_file())


def suite_for_notebook(stem: str, extended: bool | None = None) -> Suite | None:
    """The suite of notebook ``stem`` ("01_mdp"), or None."""
    key = "nb" + stem
    return load_suite(key, extended) if key in suite_keys() else None
