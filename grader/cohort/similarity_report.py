"""The similarity report's three forms: ``similarity.csv``, ``similarity.html`` and a terminal summary.

Every string in them that a submission controls -- its file name, the student's name taken from
it, its code -- is hostile: the HTML escapes it, the CSV puts a quote before a cell a spreadsheet
would run as a formula (``= + - @``, tab, CR), and the terminal gets it without control characters.
What the report says and how it was computed: :mod:`grader.cohort.similarity`.
"""

from __future__ import annotations

import csv
import html
import re
from pathlib import Path

from grader.cohort.gradebook import cell
from grader.judging.printed import printable
from grader.cohort.similarity import MIN_SHARED, REFERENCE, Answer, Report

COLUMNS = ("exercise", "submission_a", "student_a", "submission_b", "student_b", "similarity", "share_a", "share_b",
           "shared_chars", "flagged", "lines_a", "lines_b")


def terminal_safe(text: str) -> str:
    """``text`` without control characters: a file name is the student's, and may hold escapes."""
    return printable(text).replace("\n", "?").replace("\t", "?")


def _cell(value) -> str:
    """A CSV cell a spreadsheet will not run (the gradebook's rule)."""
    return cell(str(value))


def _spans(lines: tuple[int, ...]) -> str:
    """(1, 2, 3, 7) -> "1-3 7"."""
    runs: list[list[int]] = []
    for n in lines:
        if runs and n == runs[-1][-1] + 1:
            runs[-1].append(n)
        else:
            runs.append([n])
    return " ".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0]) for r in runs)


def write_csv(report: Report, path: Path) -> Path:
    with open(path, "w", newline="", encoding="utf-8") as f:
        out = csv.writer(f)
        out.writerow(COLUMNS)
        for key, pairs in report.pairs.items():
            for p in pairs:
                out.writerow([_cell(v) for v in (
                    key, p.a.submission, p.a.student, p.b.submission, p.b.student, f"{p.similarity:.3f}",
                    f"{p.share_a:.3f}", f"{p.share_b:.3f}", p.shared, int(p.flagged), _spans(p.lines_a),
                    _spans(p.lines_b))])
    return path


_STYLE = """
body { font-family: sans-serif; margin: 1.5em; } table { border-collapse: collapse; }
td, th { border: 1px solid #ccc; padding: 2px 8px; text-align: left; } .flag td { background: #fde2e2; }
.pair { display: grid; grid-template-columns: 1fr 1fr; gap: 1em; margin: 1em 0 2em; }
.pane { border: 1px solid #999; overflow-x: auto; } .pane h4 { margin: 0; padding: 4px; background: #eee; }
pre { margin: 0; font-size: 12px; } pre span { display: block; } pre .match { background: #ffe08a; }
.note { color: #555; max-width: 60em; }
"""


def _pane(answer: Answer, lines: tuple[int, ...]) -> str:
    hit = set(lines)
    rows = "".join(f'<span class="{"match" if n in hit else "line"}">{n:3d}  {html.escape(line)}</span>'
                   for n, line in enumerate(answer.code.rstrip("\n").split("\n"), start=1))
    return (f'<div class="pane"><h4>{html.escape(answer.student)} &mdash; {html.escape(answer.submission)}</h4>'
            f"<pre>{rows}</pre></div>")


def write_html(report: Report, path: Path, side_by_side: int = 50) -> Path:
    """The ranked table of each exercise, and its ``side_by_side`` most similar flagged pairs with
    their listings, matching lines highlighted. Every string from a submission is escaped."""
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>Similarity report</title>"
             f"<style>{_STYLE}</style></head><body><h1>Similarity report</h1>",
             f"<p class='note'>Similarity is a reason to look, not a verdict. Per exercise, pairs of answers ranked "
             f"by the share of one answer's normalised code found in the other (names the answer binds "
             f"renamed, comments and docstrings dropped, independent statements in one order; the stub's "
             f"signature and, between students, what most of the cohort writes do not count). Flagged: "
             f"similarity {report.threshold:.2f} or more, sharing at least {MIN_SHARED} characters of normalised code. "
             f"{html.escape(REFERENCE)} is the course's solution: a leaked solution shows there.</p>"]
    for key, pairs in report.pairs.items():
        flagged = [p for p in pairs if p.flagged]
        anchor = html.escape(key.replace(" ", "-"))
        parts.append(f"<h2 id='{anchor}'>{html.escape(key)}</h2><p>{report.answers[key]} answers compared; "
                     f"{_pairs(len(flagged))} flagged"
                     + ("; the answer is too short to tell a copy from what everyone writes" if report.short[key]
                        else "") + ".</p>")
        if not pairs:
            continue
        rows = "".join(
            f"<tr class='{'flag' if p.flagged else ''}'><td>{i}</td><td>{html.escape(p.a.student)}</td>"
            f"<td>{html.escape(p.b.student)}</td><td>{p.similarity:.2f}</td><td>{p.share_a:.2f} / {p.share_b:.2f}"
            f"</td><td>{p.shared}</td><td>{'yes' if p.flagged else ''}</td></tr>"
            for i, p in enumerate(pairs[:200], start=1))
        parts.append("<table><tr><th>#</th><th>A</th><th>B</th><th>similarity</th><th>share of A / of B</th>"
                     f"<th>shared characters</th><th>flagged</th></tr>{rows}</table>")
        for i, p in enumerate(flagged[:side_by_side], start=1):
            parts.append(f"<h3>{html.escape(key)} #{i}: {html.escape(p.a.student)} ~ {html.escape(p.b.student)}, "
                         f"{p.similarity:.2f}</h3><div class='pair'>{_pane(p.a, p.lines_a)}{_pane(p.b, p.lines_b)}</div>")
    if report.skipped:
        parts.append("<h2>Not compared</h2><ul>" + "".join(f"<li>{html.escape(s)}</li>" for s in report.skipped)
                     + "</ul>")
    Path(path).write_text("".join(parts) + "</body></html>\n", encoding="utf-8")
    return Path(path)


def write_report(report: Report, out: Path) -> tuple[Path, Path]:
    """``out/similarity.csv`` and ``out/similarity.html``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return write_csv(report, out / "similarity.csv"), write_html(report, out / "similarity.html")


def _pairs(n: int) -> str:
    return f"{n} pair" + ("" if n == 1 else "s")


def format_summary(report: Report, top: int = 3) -> str:
    """Per exercise: answers compared, pairs flagged, and the ``top`` most similar flagged pairs."""
    lines = [f"similarity (a reason to look, not a verdict): pairs flagged at {report.threshold:.2f} and above "
             f"that share at least {MIN_SHARED} characters of normalised code"]
    for key, pairs in report.pairs.items():
        flagged = [p for p in pairs if p.flagged]
        ref = sum(REFERENCE in (p.a.submission, p.b.submission) for p in flagged)
        note = " (too short to tell)" if report.short[key] else ""
        lines.append(f"{key}: {report.answers[key]} answers, {_pairs(len(flagged))} flagged"
                     f" ({ref} with the reference solution){note}")
        lines += [f"    {p.similarity:.2f}  {terminal_safe(p.a.student)} ~ {terminal_safe(p.b.student)}"
                  for p in flagged[:top]]
    lines += [f"not compared: {terminal_safe(s)}" for s in report.skipped]
    return "\n".join(lines) + "\n"
