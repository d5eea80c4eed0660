"""Run one exercise's checks in a worker process, with limits, and read back
what it reports -- as untrusted data.

Limits: a wall-clock deadline enforced from here (the whole process group is
killed), and, inside the worker, an address-space limit (memory), a CPU-time
limit, a file-size limit and per-check alarms (see :mod:`grader.worker`).

What comes back is JSON lines in a file the worker writes. Every line is
validated here -- known check names only, statuses from a fixed set, strings
clipped -- and nothing is ever unpickled or executed.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from grader.pytest_plugin import DETAIL_CHARS, STATUSES

REPO_ROOT = Path(__file__).resolve().parent.parent
STARTUP_S = 10.0  # interpreter + pytest + numpy imports, with room for a loaded machine
MAX_RESULT_BYTES = 1 << 20
MAX_RECORDS = 2000


@dataclass
class WorkerOutcome:
    loaded: bool = False  # the student's cell was executed without raising
    load_error: str = ""
    records: list[dict] = field(default_factory=list)  # validated check records
    stopped: str = ""  # "" if the worker finished; otherwise why it did not


def run_worker(suite_path: Path, exercise: str, source: str, imports: list[str], check_names: set[str], *,
               timeout_s: float, memory_mb: int) -> WorkerOutcome:
    with tempfile.TemporaryDirectory(prefix="grader-") as tmp:
        results = Path(tmp) / "results.jsonl"
        job = {"suite_path": str(suite_path), "exercise": exercise, "source": source, "imports": imports,
               "checks": sorted(check_names), "results_path": str(results), "memory_mb": memory_mb, "cpu_s": int(timeout_s) + 5}
        deadline = timeout_s + STARTUP_S
        log = Path(tmp) / "worker.log"
        with open(log, "wb") as log_file:
            proc = subprocess.Popen([sys.executable, "-m", "grader.worker"], stdin=subprocess.PIPE,
                                    stdout=log_file, stderr=subprocess.STDOUT, cwd=tmp,
                                    env=_worker_env(tmp), start_new_session=True)
            stopped = ""
            try:
                proc.communicate(json.dumps(job).encode(), timeout=deadline)
            except subprocess.TimeoutExpired:
                stopped = f"stopped after {deadline:.0f} s of wall time (an infinite loop?)"
            finally:
                _kill_group(proc)
        if not stopped and proc.returncode != 0:
            stopped = _describe_exit(proc.returncode, log)
        outcome = _read_results(results, check_names)
        outcome.stopped = stopped
        return outcome


def _worker_env(tmp: str) -> dict[str, str]:
    keep = ("PATH", "LANG", "LC_ALL", "VIRTUAL_ENV", "COURSE_FAST", "MUJOCO_GL", "GRADER_TIME_SCALE")
    env = {k: v for k, v in os.environ.items() if k in keep}
    env.update(PYTHONPATH=str(REPO_ROOT), HOME=tmp, TMPDIR=tmp, PYTHONDONTWRITEBYTECODE="1",
               PYTEST_DISABLE_PLUGIN_AUTOLOAD="1", MPLBACKEND="Agg", COURSE_PROGRESS="0",
               OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    for k in ("OPENBLAS_CORETYPE", "OPENBLAS_L2_SIZE"):  # machine-specific BLAS fixes, see env docs
        if k in os.environ:
            env[k] = os.environ[k]
    return env


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def _describe_exit(code: int, log: Path) -> str:
    if code < 0:
        name = signal.Signals(-code).name
        why = {"SIGXCPU": "used up its CPU time", "SIGSEGV": "crashed (segmentation fault)",
               "SIGKILL": "was killed (out of memory?)", "SIGXFSZ": "wrote too much output"}.get(name, name)
        return f"the worker {why}"
    tail = log.read_bytes()[-300:].decode("utf-8", "replace").strip().splitlines()
    last = tail[-1] if tail else ""
    if "MemoryError" in last:
        return "the worker ran out of memory"
    return f"the worker exited with status {code}" + (f" ({last[:200]})" if last else "")


def _read_results(path: Path, check_names: set[str]) -> WorkerOutcome:
    outcome = WorkerOutcome()
    if not path.exists():
        return outcome
    with open(path, "rb") as f:
        raw = f.read(MAX_RESULT_BYTES)
    for line in raw.decode("utf-8", "replace").splitlines()[:MAX_RECORDS]:
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not isinstance(rec, dict):
            continue
        if rec.get("event") == "loaded":
            outcome.loaded = True
        elif rec.get("event") == "load_error":
            outcome.load_error = _text(rec.get("detail"))
        elif rec.get("check") in check_names and rec.get("status") in STATUSES:
            outcome.records.append({"check": rec["check"], "status": rec["status"],
                                    "detail": _text(rec.get("detail")), "hint": rec.get("hint") is True})
    return outcome


def _text(value) -> str:
    return value[:DETAIL_CHARS] if isinstance(value, str) else ""
