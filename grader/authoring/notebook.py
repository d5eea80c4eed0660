"""``check("name")``: a student's self-check inside the notebook.

Runs the *public* checks of one exercise on the function defined in the
notebook, in the notebook's own process (no sandbox: it is the student's own
kernel, and an infinite loop there can be interrupted as usual), and prints a
short pass/fail list with the teaching message of each failure. The same
check definitions, hidden ones included, are what ``grader check`` runs.

No points here, so no rule of partial credit either; but where a public check of the exercise's
equation failed, a public property check that passed says that it will count only once the
equation is right (:func:`grader.judging.runner.partial_credit`), so that the student fixes that first.
"""

from __future__ import annotations

import builtins
import contextlib
import io
import sys

from grader.checks import check_title
from grader.judging.printed import KEEP_BYTES, CappedPrint, describe
from grader.authoring.registry import Suite, load_suite, suite_keys


def _suite_of(exercise: str) -> Suite:
    for key in suite_keys():
        suite = load_suite(key)
        if exercise in suite.exercises:
            return suite
    raise KeyError(f"no exercise called {exercise!r}; check the spelling")


class CheckReport:
    """What ``check`` returns; shown as text in the notebook."""

    def __init__(self, exercise: str, lines: list[str], passed: int, total: int):
        self.exercise, self.lines, self.passed, self.total = exercise, lines, passed, total

    @property
    def ok(self) -> bool:
        return self.total > 0 and self.passed == self.total

    def __repr__(self) -> str:
        return "\n".join(self.lines)


def check(exercise: str, namespace: dict | None = None) -> CheckReport:
    """Run the public checks of ``exercise`` on the function of that name in
    ``namespace`` (default: the notebook's globals)."""
    import pytest

    from grader.judging.pytest_plugin import GraderPlugin, pytest_args

    suite = _suite_of(exercise)
    if namespace is None:
        namespace = vars(sys.modules["__main__"])
    if exercise not in namespace:
        return CheckReport(exercise, [f"{exercise}: not defined yet -- run its cell first"], 0, 0)
    records: list[dict] = []
    plugin = GraderPlugin(exercise, namespace, records.append, public_only=True)
    printed: list[str] = []  # what the student's function prints: the first KEEP_BYTES, then only counted
    capped = CappedPrint(KEEP_BYTES, sink=printed.append)
    real_print, builtins.print = builtins.print, capped
    try:
        with contextlib.redirect_stdout(_Discard()), contextlib.redirect_stderr(_Discard()):
            pytest.main(pytest_args(str(suite.path)) + ["-s"], plugins=[plugin])
    finally:
        builtins.print = real_print
    output = []
    if capped.formatted or capped.skipped:
        output = ["  " + ln for ln in describe({"bytes": capped.formatted, "hidden_bytes": 0, "skipped_prints": capped.skipped,
                           "shown": [["the public checks", "".join(printed)[:KEEP_BYTES]]]})]
    specs = {c.name: c.spec for c in suite.checks_for(exercise)}
    by_name: dict[str, str] = {}
    detail: dict[str, str] = {}
    for rec in records:
        if by_name.get(rec["check"], "passed") == "passed":
            by_name[rec["check"]] = rec["status"]
            detail[rec["check"]] = rec["detail"]
    if by_name and all(s == "not_implemented" for s in by_name.values()):
        return CheckReport(exercise, [f"{exercise}: not implemented yet (it raises NotImplementedError)"],
                           0, len(by_name))
    lines, passed = [], 0
    equation = set(suite.equation_checks_for(exercise))
    wrong = any(by_name[n] != "passed" for n in equation & set(by_name))
    for name, status in by_name.items():
        title = check_title(name)
        if status == "passed":
            passed += 1
            later = "  (counts once your values are right: see the failures)" if wrong and name not in equation else ""
            lines.append(f"  ok    {title}{later}")
        else:
            lines.append(f"  FAIL  {title}: {specs[name].message}")
            if detail[name]:
                lines.append("        " + detail[name].replace("\n", "\n        "))
    head = f"{exercise}: {passed}/{len(by_name)} public checks passed"
    if passed == len(by_name):
        head += " (the grader also runs hidden checks on more cases)"
    else:
        lines += _doctor_hint([detail[n] for n, st in by_name.items() if st != "passed"])
    return CheckReport(exercise, [head, *lines, *output], passed, len(by_name))


class _Discard(io.TextIOBase):
    """A stream that takes everything and keeps nothing (pytest's own output, direct writes)."""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        return len(text)


def _doctor_hint(details: list[str]) -> list[str]:
    """A pointer to ``grader doctor`` when a failure smells of a version clash: an error naming a
    module of gymnasium/torch/numpy/mujoco that does not exist, or installed versions that are
    not the pinned ones (cheap: package metadata only; the doctor itself runs the rollouts)."""
    from grader.doctor import smells_like_version_clash, version_differences

    try:
        differ = version_differences()
    except Exception:  # noqa: BLE001 -- a hint must never break the self-check
        differ = []
    if not differ and not any(smells_like_version_clash(d) for d in details):
        return []
    why = f" ({'; '.join(differ)})" if differ else ""
    return [f"  This may be a version clash{why}: an API that differs between versions of "
            "gymnasium, torch or numpy. Run `./dev grader doctor` (or `grader doctor`) in a terminal "
            "to see what differs from the course's set-up."]
