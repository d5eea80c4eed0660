"""Batches: files, globs and folders in; every submission a row; a flat pool that uses the
cores; a gradebook that survives a kill.

The batch is notebook 01 (its whole suite grades in a few seconds): solved, buggy, a .py
answer, an untouched stub and a corrupt file.
"""

import csv
import io
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import nbformat
import pytest

from grader.authoring import build
from grader.cohort import batch as batch_module
from grader.cohort.batch import discover, grade_batch, plan
from grader.cli import main
from grader.cohort.gradebook import Gradebook, read_rows
from grader.cohort.progress import Progress
from grader.authoring.registry import load_suite

REPO = Path(__file__).resolve().parents[3]
NB01 = REPO / "notebooks" / "01_mdp.ipynb"
SUITE = load_suite("nb01_mdp")
UNMASKED = """import numpy as np

def policy_evaluation(mdp, policy, tol=1e-10):
    V = np.zeros(mdp.n_states)
    while True:
        V_new = np.sum(policy * (mdp.R + mdp.gamma * mdp.P @ V), axis=1)
        if np.max(np.abs(V_new - V)) < tol:
            return V_new
        V = V_new
"""


def _write_batch(folder: Path) -> dict[str, Path]:
    folder.mkdir(parents=True)
    solved = build.solved_notebook(NB01)
    paths = {}
    for name in ("ann", "cat"):
        paths[name] = folder / f"01_mdp-{name}.ipynb"
        nbformat.write(solved, paths[name])
    buggy = build.solved_notebook(NB01)
    buggy.cells[build.exercise_cells(buggy, SUITE.exercises)["policy_evaluation"]].source = UNMASKED
    paths["ben"] = folder / "01_mdp-ben.ipynb"
    nbformat.write(buggy, paths["ben"])
    sources = build.solution_sources(SUITE)
    paths["dan"] = folder / "dan_01_mdp.py"
    paths["dan"].write_text("import numpy as np\n\n" + "\n\n".join(sources.values()))
    paths["eve"] = folder / "01_mdp-eve.ipynb"
    paths["eve"].write_text(NB01.read_text())
    paths["zed"] = folder / "01_mdp-zed.ipynb"
    paths["zed"].write_text(NB01.read_text()[:300])
    return paths


def _rows(book: Path) -> dict[str, dict]:
    return {r["submission"]: r for r in read_rows(book)[1]}


class Overlap:
    """``grade_exercise`` wrapped: the most calls ever in progress at once. With ``meet=2`` the first two
    calls wait for each other before grading, so a pool that runs two exercises at once shows 2 however
    fast or loaded the machine is, and one that runs them one at a time shows 1 (the wait gives up after
    ``timeout`` seconds, which only a failing pool ever reaches)."""

    def __init__(self, inner, meet: int = 1, timeout: float = 120.0):
        self.inner, self.meet = inner, meet
        self.barrier = threading.Barrier(meet, timeout=timeout) if meet > 1 else None
        self.lock = threading.Lock()
        self.calls = self.now = self.most = 0

    def __call__(self, *args, **kwargs):
        with self.lock:
            index, self.calls = self.calls, self.calls + 1
            self.now += 1
            self.most = max(self.most, self.now)
        try:
            if self.barrier is not None and index < self.meet:
                try:
                    self.barrier.wait()
                except threading.BrokenBarrierError:
                    pass
            return self.inner(*args, **kwargs)
        finally:
            with self.lock:
                self.now -= 1


def _check_counting(folder: Path, book: Path, jobs: int) -> Overlap:
    """``grader check folder --jobs N`` with the batch's exercises counted (:class:`Overlap`)."""
    overlap = Overlap(batch_module.grade_exercise, meet=jobs)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(batch_module, "grade_exercise", overlap)
        assert main(["check", str(folder), "--gradebook", str(book), "--jobs", str(jobs), "--brief"]) == 0
    return overlap


@pytest.fixture(scope="module")
def batch(tmp_path_factory):
    """The batch, and a clean run of it on 2 jobs (its gradebook, and how many exercises ran at once)."""
    root = tmp_path_factory.mktemp("batch")
    paths = _write_batch(root / "subs")
    book = root / "clean.csv"
    overlap = _check_counting(root / "subs", book, jobs=2)
    return {"root": root, "paths": paths, "book": book, "overlap_2_jobs": overlap}


# --------------------------------------------------------------------------- finding submissions

def test_files_globs_and_folders(tmp_path):
    (tmp_path / "a" / "deep").mkdir(parents=True)
    (tmp_path / "a" / ".ipynb_checkpoints").mkdir()
    (tmp_path / "empty").mkdir()
    for rel in ("a/01_mdp-x.ipynb", "a/deep/02_tabular_q_learning-y.py", "a/notes.txt",
                "a/.ipynb_checkpoints/01_mdp-x-checkpoint.ipynb", "b-01_mdp.ipynb"):
        (tmp_path / rel).write_text("{}")
    files, messages = discover([str(tmp_path / "a"), str(tmp_path / "*.ipynb"), str(tmp_path / "a/01_mdp-x.ipynb"),
                                str(tmp_path / "empty"), str(tmp_path / "zz*.py"), str(tmp_path / "gone.ipynb")])
    names = [f.name for f in files]
    # recursive, .ipynb and .py only, no checkpoint copies, each file once, a missing file kept (it gets a row)
    assert names == ["01_mdp-x.ipynb", "02_tabular_q_learning-y.py", "b-01_mdp.ipynb", "gone.ipynb"]
    assert len(messages) == 2
    assert "empty: no .ipynb or .py file in this folder" in messages[0]
    assert "zz*.py: no .ipynb or .py file matches this pattern" in messages[1]


def test_students_and_duplicates(tmp_path):
    for rel in ("01_mdp-alice.ipynb", "alice_01_mdp.py", "bob/01_mdp.ipynb", "01_mdp-carol.ipynb", "essay.py"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("{}")
    items = {it.path.name if it.path.parent == tmp_path else it.path.parent.name + "/" + it.path.name: it
             for it in plan([str(tmp_path)]).items}
    assert items["bob/01_mdp.ipynb"].student == "bob" and not items["bob/01_mdp.ipynb"].duplicate_of
    assert items["01_mdp-alice.ipynb"].student == items["alice_01_mdp.py"].student == "alice"
    assert items["01_mdp-alice.ipynb"].duplicate_of == (str(tmp_path / "alice_01_mdp.py"),)
    assert not items["01_mdp-carol.ipynb"].duplicate_of
    assert items["essay.py"].suite is None


def test_a_student_folder_wins_over_the_name_in_the_file(tmp_path):
    """A file name is the student's to choose; the folder per student is the instructor's export."""
    for rel in ("Alice Smith_123/bob-01_mdp.ipynb", "Alice Smith_123/notes/01_mdp.py", "01_mdp-carol.ipynb"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("{}")
    students = {it.path.name: it.student for it in plan([str(tmp_path)]).items}
    assert students == {"bob-01_mdp.ipynb": "Alice Smith_123", "01_mdp.py": "Alice Smith_123",
                        "01_mdp-carol.ipynb": "carol"}
    assert plan([str(tmp_path / "Alice Smith_123" / "bob-01_mdp.ipynb")]).items[0].student == "bob"  # named alone


def test_every_submission_gets_a_row_with_a_clear_message(tmp_path, capsys):
    (tmp_path / "subs").mkdir()
    (tmp_path / "empty").mkdir()
    (tmp_path / "subs" / "01_mdp-amy.ipynb").write_text(NB01.read_text()[:200])  # corrupt
    (tmp_path / "subs" / "01_mdp-bo.ipynb").write_text(NB01.read_text())  # stub
    (tmp_path / "subs" / "bo-01_mdp.py").write_text("def greedy_policy(mdp, V):\n    raise NotImplementedError\n")
    (tmp_path / "subs" / "essay.py").write_text("print('hello')\n")
    book = tmp_path / "book.csv"
    assert main(["check", str(tmp_path / "subs"), str(tmp_path / "empty"), "--gradebook", str(book), "--brief"]) == 0
    err = capsys.readouterr().err
    assert "empty: no .ipynb or .py file" in err
    rows = _rows(book)
    assert len(rows) == 4
    amy = rows[str(tmp_path / "subs" / "01_mdp-amy.ipynb")]
    assert (amy["status"], amy["total"], amy["possible"]) == ("unreadable", "0", f"{SUITE.total_points:g}")
    assert "not valid notebook JSON" in amy["message"]
    for name in ("01_mdp-bo.ipynb", "bo-01_mdp.py"):
        row = rows[str(tmp_path / "subs" / name)]
        assert row["status"] == "duplicate" and row["student"] == "bo" and "keep one" in row["message"]
    essay = rows[str(tmp_path / "subs" / "essay.py")]
    assert essay["status"] == "unknown_notebook" and "cannot tell which notebook" in essay["message"]


def test_usage_errors_exit_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["check", str(tmp_path / "empty")]) == 2
    assert "nothing to grade" in capsys.readouterr().err
    assert main(["check", str(NB01), "--resume"]) == 2
    assert "--resume needs --gradebook" in capsys.readouterr().err
    not_a_book = tmp_path / "notes.csv"
    not_a_book.write_text("name,grade\nx,1\n")
    assert main(["check", str(NB01), "--gradebook", str(not_a_book), "--resume"]) == 2
    assert "not a gradebook" in capsys.readouterr().err
    assert not_a_book.read_text() == "name,grade\nx,1\n"  # left as it was


# --------------------------------------------------------------------------- grading

def test_clean_batch_grades(batch):
    rows = _rows(batch["book"])
    p = {k: str(v) for k, v in batch["paths"].items()}
    full = f"{SUITE.total_points:g}"
    assert [rows[p[n]]["total"] for n in ("ann", "cat", "dan")] == [full] * 3
    assert rows[p["ben"]]["greedy_policy"] == f"{SUITE.points_for('greedy_policy'):g}"
    assert float(rows[p["ben"]]["policy_evaluation"]) < SUITE.points_for("policy_evaluation")
    assert (rows[p["eve"]]["total"], rows[p["eve"]]["status"]) == ("0", "graded")
    assert (rows[p["zed"]]["total"], rows[p["zed"]]["possible"], rows[p["zed"]]["status"]) == ("0", full, "unreadable")
    assert batch["book"].with_suffix(".reports.jsonl").read_text().count("\n") == len(rows) == 6


def test_two_jobs_grade_two_exercises_at_once_with_identical_grades(batch, tmp_path):
    # what makes 2 jobs faster on 2 cores: two judges at work at the same time (a count, not a wall time;
    # benchmarks/grader_batch.py measures the speed-up)
    book = tmp_path / "one.csv"
    one = _check_counting(batch["root"] / "subs", book, jobs=1)
    assert _rows(book) == _rows(batch["book"])  # the same grades, row for row
    two = batch["overlap_2_jobs"]
    assert one.calls == two.calls > 2, "both runs grade every exercise of the batch"
    assert (one.most, two.most) == (1, 2), \
        f"exercises at once: {one.most} on 1 job (expected 1), {two.most} on 2 jobs (expected 2)"


def test_kill_then_resume_equals_a_clean_run(batch, tmp_path):
    subs = batch["root"] / "subs"
    book = tmp_path / "book.csv"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "grader.cli", "check", str(subs), "--gradebook", str(book),
                             "--jobs", "1", "--brief"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=env, cwd=tmp_path)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        if book.is_file() and len(read_rows(book)[1]) >= 1:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = _rows(book)
    assert 1 <= len(done) < len(batch["paths"]), "the kill should land half-way through the batch"
    # a kill during a write tears the last line: that submission is graded again
    torn = next(str(p) for p in batch["paths"].values() if str(p) not in done)
    with open(book, "a") as f:
        f.write(f"{torn},someone,01_mdp,10")
    assert main(["check", str(subs), "--gradebook", str(book), "--jobs", "2", "--brief", "--resume"]) == 0
    header, rows = read_rows(book)
    assert header == read_rows(batch["book"])[0]
    assert len(rows) == len(batch["paths"])  # each submission once
    assert {r["submission"]: r for r in rows} == _rows(batch["book"])
    assert all(_rows(book)[k] == v for k, v in done.items())  # what was written before the kill stays


def test_a_resumed_book_gains_the_columns_it_lacks(tmp_path):
    book = tmp_path / "b.csv"
    from grader.judging.runner import grade

    stub = grade(NB01)
    with Gradebook(book, list(SUITE.exercises)) as g:
        g.append(stub, "eve", "graded", "")
    with Gradebook(book, ["epsilon_greedy", "greedy_policy"], resume=True) as g:
        assert g.exercises == [*SUITE.exercises, "epsilon_greedy"]
    header, rows = read_rows(book)
    assert header[3:-4] == [*SUITE.exercises, "epsilon_greedy"]
    assert rows[0]["student"] == "eve" and rows[0]["epsilon_greedy"] == "" and rows[0]["total"] == "0"


def test_a_grader_failure_costs_one_exercise_not_the_batch(tmp_path, monkeypatch):
    import grader.cohort.batch as batch_mod

    def broken(suite, sub, ex):
        if ex.name == "greedy_policy":
            raise RuntimeError("disk full")
        return real(suite, sub, ex)

    real = batch_mod.grade_exercise
    monkeypatch.setattr(batch_mod, "grade_exercise", broken)
    (tmp_path / "01_mdp-x.ipynb").write_text(NB01.read_text())
    done = []
    reports = grade_batch(plan([str(tmp_path)]).items, jobs=2, on_done=lambda r, it: done.append(r))
    assert len(reports) == len(done) == 1
    by = {e.name: e for e in reports[0].exercises}
    assert by["greedy_policy"].status == "sandbox_error" and "disk full" in by["greedy_policy"].summary
    assert by["policy_evaluation"].status == "not_implemented"
    assert batch_mod.status_of(reports[0], plan([str(tmp_path)]).items[0])[0] == "grader_error"


def test_progress_line():
    out = io.StringIO()
    bar = Progress(4, stream=out, enabled=True)
    bar.advance(failed=False)
    bar.advance(failed=True)
    assert "2/4 submissions, 1 failed, about" in bar.line() and "left" in bar.line()
    assert out.getvalue().count("\r") == 2
    quiet = Progress(4, stream=io.StringIO())  # not a terminal: nothing drawn
    quiet.advance(failed=False)
    assert quiet.stream.getvalue() == ""


def test_stats_after_a_batch_and_quiet_json(batch, capsys):
    import json

    p = batch["paths"]
    assert main(["check", str(p["eve"]), str(p["zed"]), "--json", "--stats"]) == 0
    out, err = capsys.readouterr()
    data = json.loads(out)  # stdout is the JSON and nothing else: no bar, no stats
    assert [d["path"] for d in data] == [str(p["eve"]), str(p["zed"])]
    assert "01_mdp: 2 submissions (1 unreadable)" in err and "\r" not in err
