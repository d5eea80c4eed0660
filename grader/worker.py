"""The sandboxed worker: runs one exercise's checks on untrusted code.

Started by :mod:`grader.sandbox` as ``python -m grader.worker`` in a fresh
temporary directory, in its own process group. Protocol:

* stdin: one JSON job ``{"suite_path", "exercise", "source", "imports",
  "results_path", "memory_mb", "cpu_s"}``;
* ``results_path``: JSON lines, written and flushed as the run goes on --
  ``{"event": "loaded"}`` or ``{"event": "load_error", "detail"}``, then one
  record per finished check (see :mod:`grader.pytest_plugin`).

The worker only reports; the grader's process validates every line and
decides the points. If the worker is killed (wall clock, memory, a crash), the
lines already written still count and the missing checks are marked as such.
"""

from __future__ import annotations

import importlib
import importlib.abc
import json
import os
import resource
import sys
from pathlib import Path


def apply_limits(memory_mb: int, cpu_s: int) -> None:
    mem = memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s + 5))
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024 * 1024,) * 2)  # no filling the disk
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


class _NoSolutions(importlib.abc.MetaPathFinder):
    """Refuses ``import solutions...`` once the reference has been loaded, so that
    a submission cannot hand in the reference answer as its own."""

    def find_spec(self, name, path=None, target=None):
        if name == "solutions" or name.startswith("solutions."):
            raise ImportError("the course's solutions cannot be imported while grading")
        return None


def load_reference(suite_path: str):
    """Import the suite's solutions module for the ``reference`` fixture, then
    take it out of reach of the student's code."""
    reference = importlib.import_module(f"solutions.{Path(suite_path).name}")
    for name in [n for n in sys.modules if n == "solutions" or n.startswith("solutions.")]:
        del sys.modules[name]
    sys.meta_path.insert(0, _NoSolutions())
    return reference


def main() -> None:
    job = json.loads(sys.stdin.read())
    apply_limits(job["memory_mb"], job["cpu_s"])
    out = open(job["results_path"], "w", buffering=1, encoding="utf-8")

    def emit(record: dict) -> None:
        out.write(json.dumps(record) + "\n")
        out.flush()

    import pytest  # after the limits: imports count against them too

    from grader.pytest_plugin import GraderPlugin, pytest_args

    reference = load_reference(job["suite_path"])
    exercise = job["exercise"]
    filename = f"<your {exercise}>"
    namespace: dict = {"__name__": "__submission__"}
    for statement in job["imports"]:
        try:
            exec(compile(statement, "<notebook imports>", "exec"), namespace)
        except BaseException:  # an import that fails in the notebook fails here too; not fatal
            pass
    try:
        exec(compile(job["source"], filename, "exec"), namespace)
    except BaseException as exc:  # noqa: BLE001 -- anything the student's cell raises
        emit({"event": "load_error", "detail": f"{type(exc).__name__}: {exc}"[:600]})
        return
    emit({"event": "loaded"})
    plugin = GraderPlugin(exercise, namespace, emit, student_file=filename, reference=reference,
                          only=set(job["checks"]))
    pytest.main(pytest_args(job["suite_path"]), plugins=[plugin])
    out.close()
    os._exit(0)  # do not wait for threads a submission may have left running


if __name__ == "__main__":
    main()
