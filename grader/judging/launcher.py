"""Start one exercise's judge and read back what it reports.

The judge (:mod:`grader.judging.judge`) is trusted code: it runs the checks and the reference, and it
starts the student process, the only place where submitted code runs. This side adds the last
line of defence: a wall-clock backstop for the whole judge (``BACKSTOP_FACTOR`` times the sum
of the checks' CPU budgets, plus start-up), after which the judge's process group is killed, and
a strict reading of the judge's records (known checks, known statuses, clipped strings).

A judge is forked by the grading process's judge server (:mod:`grader.judging.judgeserver`), which has
already imported torch and pytest, or, if that is off or fails, started as a fresh interpreter.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from grader.judging import protocol
from grader.judging.judgeserver import ServedJudge, served_judge
from grader.judging.reaper import kill_uid, uid_for_judge
from grader.judging.spawn import child_env
from grader.judging.protocol import Event
from grader.judging.world import remove_leftovers



@dataclass
class JudgeOutcome:
    loaded: bool = False  # the student's cell was executed without raising
    load_error: str = ""  # why it was not (the student's exception, or the sandbox's failure)
    sandbox_error: bool = False  # the student process could not be locked in: the grader's problem
    records: list[dict] = field(default_factory=list)  # validated check records
    stopped: str = ""  # "" if the judge finished; otherwise why it did not
    backstop: bool = False  # the grader's wall-clock backstop ended it (the check then running timed out)
    printed: dict | None = None  # what the student's code printed during the checks (grader.judging.printed)


def run_judge(suite_path: Path, exercise: str, source: str, imports: list[str], check_names: set[str], *,
              cpu_s: float, memory_mb: int, time_scale: float = 1.0) -> JudgeOutcome:
    """``cpu_s``: the sum of the checks' CPU budgets (already scaled by ``time_scale``)."""
    job = protocol.Job(str(suite_path), exercise, source, imports, sorted(check_names), memory_mb, cpu_s, time_scale)
    deadline = protocol.BACKSTOP_FACTOR * cpu_s + protocol.STARTUP_S
    with tempfile.TemporaryDirectory(prefix="grader-judge-") as tmp:
        env = _judge_env(tmp)
        # warm: forked by this process's judge server, with torch and pytest imported (grader.judging.judgeserver)
        proc = served_judge(_judge_env(""), tmp, env)
        if proc is None:  # cold: a fresh interpreter
            proc = subprocess.Popen([sys.executable, "-m", "grader.judging.judge"], stdin=subprocess.PIPE,
                                    stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, cwd=tmp, env=env,
                                    start_new_session=True)
        stopped, backstop = "", False
        try:
            out, _ = proc.communicate(job.to_json().encode(), timeout=deadline)
        except subprocess.TimeoutExpired:
            stopped, backstop = f"stopped after {deadline:.0f} s of wall time (the grader's backstop)", True
            _kill_group(proc)
            out, _ = proc.communicate()
        finally:
            _kill_group(proc)
            if os.geteuid() == 0:  # anything the student process left, even if the judge died first
                remove_leftovers(proc.pid)
                kill_uid(uid_for_judge(proc.pid))
        if not stopped and proc.returncode != 0:
            stopped = _describe_exit(proc.returncode)
        event, records = protocol.parse_records(out or b"", check_names)
    outcome = JudgeOutcome(records=records, stopped=stopped, backstop=backstop, printed=protocol.parse_output(out or b""))
    if event is not None:
        outcome.loaded = event["event"] == Event.LOADED
        outcome.sandbox_error = event["event"] == Event.SANDBOX_ERROR
        outcome.load_error = event["detail"] if not outcome.loaded else ""
    return outcome


def _judge_env(tmp: str) -> dict[str, str]:
    return child_env(tmp, PYTEST_DISABLE_PLUGIN_AUTOLOAD="1", GRADER_JUDGE_LOG=str(Path(tmp) / "judge.log"))


def _kill_group(proc: subprocess.Popen | ServedJudge) -> None:
    if isinstance(proc, ServedJudge) and proc.poll() is not None:
        return  # reaped by the judge server already: its pid, and so its group's id, may be reused now
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    proc.wait()


def _describe_exit(code: int) -> str:
    if code < 0:
        return f"the grader's judge process was killed ({signal.Signals(-code).name})"
    return f"the grader's judge process exited with status {code}"
