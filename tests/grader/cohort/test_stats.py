"""Cohort analytics: score distributions, per-check pass rates and the most frequent failures,
with the check's message that names the concept."""

import csv
import json

from grader.cli import main
from grader.cohort.gradebook import Gradebook
from grader.authoring.registry import load_suite
from grader.judging.runner import CheckResult, ExerciseReport, SubmissionReport, unreadable_report
from grader.cohort.stats import cohort_stats, format_stats, load

SUITE = load_suite("nb02_tabular_q_learning")
EX = "q_learning_update"


def _report(i: int, failing: set[str], attempted: bool = True) -> SubmissionReport:
    """A graded 02 submission whose q_learning_update fails ``failing`` (others full marks)."""
    exercises = []
    for name in SUITE.exercises:
        checks = []
        for c in SUITE.checks_for(name):
            if name == EX and not attempted:
                status = "not_implemented"
            else:
                status = "failed" if name == EX and c.name in failing else "passed"
            checks.append(CheckResult(c.name, c.spec.points if status == "passed" else 0.0, c.spec.points,
                                      c.spec.visibility, status, "" if status == "passed" else c.spec.message))
        exercises.append(ExerciseReport(name, "graded", "", checks))
    return SubmissionReport(f"/subs/02_tabular_q_learning-s{i:02d}.ipynb", SUITE.notebook, "", exercises)


def _cohort() -> list[SubmissionReport]:
    """10 submissions: 4 with the `done` bug, 1 missing the discount, 2 stubs, 1 unreadable, 2 right."""
    reports = [_report(i, {"test_truncated_still_bootstraps", "test_learns_optimal_cliff_path"}) for i in range(4)]
    reports.append(_report(4, {"test_hand_computed"}))
    reports += [_report(5 + i, set(), attempted=False) for i in range(2)]
    reports.append(unreadable_report("/subs/02_tabular_q_learning-s07.ipynb", SUITE, "not valid notebook JSON"))
    reports += [_report(8 + i, set()) for i in range(2)]
    return reports


def test_pass_rates_and_failure_shares():
    stats = cohort_stats([r.to_dict() for r in _cohort()])
    (nb,) = stats.notebooks
    assert (nb.notebook, nb.submissions, nb.unreadable) == ("02_tabular_q_learning", 10, 1)
    trunc = nb.checks[(EX, "test_truncated_still_bootstraps")]
    assert trunc.statuses["passed"] == 3 and trunc.wrong == 4 and trunc.judged == 7  # stubs and unreadable: not judged
    assert nb.exercises[EX].histogram()[0] == ("0", 3)  # 2 stubs + 1 unreadable score nothing
    text = format_stats(stats)
    assert "passed by  30% of 10; wrong in 4 of 7 judged" in text
    top = text[text.index("Most frequent failures"):].splitlines()
    assert "57% (4/7)" in top[1] and "q_learning_update: truncated still bootstraps" in top[1]
    assert "(a `done` flag)" in " ".join(top[2:4])  # the check's own message names the concept
    assert "14% (1/7)" in text and "hand computed" in text


def test_reads_a_gradebook_with_its_reports_and_says_what_a_bare_csv_lacks(tmp_path, capsys):
    book = tmp_path / "grades.csv"
    with Gradebook(book, list(SUITE.exercises)) as g:
        for r in _cohort():
            g.append(r, "someone", "unreadable" if r.error else "graded", r.error)
    assert main(["stats", str(book), "--plot", str(tmp_path / "h.png")]) == 0
    out = capsys.readouterr().out
    assert "Most frequent failures" in out and "57% (4/7)" in out
    assert (tmp_path / "h.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    book.with_suffix(".reports.jsonl").unlink()  # a bare CSV: distributions only, and a note why
    stats = load(book)
    assert stats.notebooks[0].exercises[EX].scores.count(SUITE.points_for(EX)) == 2
    text = format_stats(stats)
    assert "Most frequent failures" not in text and "per-check pass rates need the full reports" in text
    rows = list(csv.DictReader(book.open()))
    assert len(rows) == 10


def test_reads_json_output_and_rejects_what_it_cannot_read(tmp_path, capsys):
    path = tmp_path / "reports.json"
    path.write_text(json.dumps([r.to_dict() for r in _cohort()]))
    assert main(["stats", str(path)]) == 0
    assert "57% (4/7)" in capsys.readouterr().out
    assert main(["stats", str(tmp_path / "missing.csv")]) == 2
    bad = tmp_path / "notes.json"
    bad.write_text("{not json")
    assert main(["stats", str(bad)]) == 2
    assert "cannot read it" in capsys.readouterr().err
