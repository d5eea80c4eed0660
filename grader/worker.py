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

import json
import resource
import sys


def apply_limits(memory_mb: int, cpu_s: int) -> None:
    mem = memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s + 5))
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024 * 1024,) * 2)  # no filling the disk
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def main() -> None:
    job = json.loads(sys.stdin.read())
    apply_limits(job["memory_mb"], job["cpu_s"])
    out = open(job["results_path"], "w", buffering=1, encoding="utf-8")

    def emit(record: dict) -> None:
        out.write(json.dumps(record) + "\n")
        out.flush()

    import pytest  # after the limits: imports count against them too

    from grader.pytest_plugin import GraderPlugin, pytest_args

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
    plugin = GraderPlugin(exercise, namespace, emit, student_file=filename)
    pytest.main(pytest_args(job["suite_path"]), plugins=[plugin])


if __name__ == "__main__":
    main()
