"""Cohort analytics: what the class got right and wrong, before the next lecture.

``grader stats GRADEBOOK_OR_JSON`` (and ``grader check --stats``) reads a batch's reports and
prints, per notebook: the score distribution of each exercise, the pass rate of each check across
the cohort, and the most frequent failures with the check's own message -- which names the
concept ("... Using `terminated or truncated` (a `done` flag) here is the bug"), so that
"41% of the class bootstrapped on truncation" is one line to read.

Where the per-check data comes from: a CSV gradebook holds one column per exercise only, so
stats reads the full reports that ``grader check --gradebook grades.csv`` writes beside it
(``grades.reports.jsonl``, :mod:`grader.cohort.gradebook`), or the output of ``grader check --json``.
Given a CSV without its reports, it shows the score distributions and says what is missing.

Two denominators, both printed: a check's *pass rate* counts every submission of the notebook
(an untouched stub or an unreadable file passes nothing); a *failure share* counts only the
submissions whose answer the check judged (passed, failed, error or timeout), so that
students who did not attempt the exercise do not dilute "who made this mistake". A check that
passed but did not count (``not_counted``: a property check of an exercise whose equation is wrong,
see :func:`grader.judging.runner.partial_credit`) counts as passed here, and the line says how many.
"""

from __future__ import annotations

import textwrap
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from grader.checks import check_title
from grader.cohort.gradebook import HEAD, TAIL, read_reports, read_rows, sidecar
from grader.authoring.registry import load_suite, suite_keys
from grader.judging.protocol import CheckStatus

PASSED = (CheckStatus.PASSED, CheckStatus.NOT_COUNTED)
WRONG = (CheckStatus.FAILED, CheckStatus.ERROR, CheckStatus.TIMEOUT)
JUDGED = (*PASSED, *WRONG)
BUCKETS = ("0", "<25%", "<50%", "<75%", "<100%", "full")


@dataclass
class CheckStat:
    exercise: str
    name: str
    visibility: str
    message: str
    statuses: Counter = field(default_factory=Counter)

    @property
    def judged(self) -> int:
        return sum(self.statuses[s] for s in JUDGED)

    @property
    def wrong(self) -> int:
        return sum(self.statuses[s] for s in WRONG)

    @property
    def passed(self) -> int:
        return sum(self.statuses[s] for s in PASSED)


@dataclass
class ExerciseStat:
    name: str
    possible: float
    scores: list[float] = field(default_factory=list)  # points, one per submission

    def histogram(self) -> list[tuple[str, int]]:
        """Submissions per bucket of the fraction of points: none, four quarters, full marks."""
        counts = Counter(_bucket(s / self.possible if self.possible else 0.0) for s in self.scores)
        return [(label, counts[label]) for label in BUCKETS]


def _bucket(frac: float) -> str:
    if frac <= 1e-9:
        return "0"
    if frac >= 1 - 1e-9:
        return "full"
    return next(label for hi, label in ((0.25, "<25%"), (0.5, "<50%"), (0.75, "<75%"), (1.0, "<100%")) if frac < hi)


@dataclass
class NotebookStat:
    notebook: str
    submissions: int = 0
    unreadable: int = 0
    totals: list[float] = field(default_factory=list)
    possible: float = 0.0
    exercises: dict[str, ExerciseStat] = field(default_factory=dict)
    checks: dict[tuple[str, str], CheckStat] = field(default_factory=dict)
    per_check: bool = True  # False when read from a CSV without its reports


@dataclass
class CohortStats:
    notebooks: list[NotebookStat]
    unknown: int = 0  # submissions that answer no known notebook
    notes: list[str] = field(default_factory=list)


def _messages(notebook: str) -> dict[tuple[str, str], str]:
    key = "nb" + notebook
    if key not in suite_keys():
        return {}
    return {(c.spec.exercise, c.name): c.spec.message for c in load_suite(key, extended=True).checks}


def cohort_stats(reports: list[dict]) -> CohortStats:
    """From report dicts (:meth:`grader.judging.runner.SubmissionReport.to_dict`)."""
    by_nb: dict[str, NotebookStat] = {}
    unknown = 0
    for r in reports:
        nb = r.get("notebook")
        if not nb:
            unknown += 1
            continue
        st = by_nb.setdefault(nb, NotebookStat(nb))
        st.submissions += 1
        st.unreadable += bool(r.get("error"))
        st.totals.append(float(r.get("points", 0)))
        st.possible = max(st.possible, float(r.get("possible", 0)))
        for e in r.get("exercises", []):
            ex = st.exercises.setdefault(e["name"], ExerciseStat(e["name"], float(e.get("possible", 0))))
            ex.possible = max(ex.possible, float(e.get("possible", 0)))
            ex.scores.append(float(e.get("points", 0)))
            for c in e.get("checks", []):
                cs = st.checks.setdefault((e["name"], c["name"]), CheckStat(e["name"], c["name"], c["visibility"], ""))
                cs.statuses[c["status"]] += 1
    for st in by_nb.values():
        messages = _messages(st.notebook)
        for k, cs in st.checks.items():
            cs.message = messages.get(k, "")
    return CohortStats(sorted(by_nb.values(), key=lambda s: s.notebook), unknown)


def _from_csv(path: Path) -> CohortStats:
    """Score distributions only: the gradebook has no per-check data."""
    header, rows = read_rows(path)
    exercises = header[len(HEAD):-len(TAIL)]
    reports = []
    for row in rows:
        nb = row["notebook"]
        suite = load_suite("nb" + nb, extended=True) if nb and "nb" + nb in suite_keys() else None
        exs = [{"name": e, "points": float(row[e]), "possible": suite.points_for(e) if suite else 0.0, "checks": []}
               for e in exercises if row.get(e, "") != ""]
        reports.append({"path": row["submission"], "notebook": nb or None,
                        "error": row["message"] if row["status"] in ("unreadable", "unknown_notebook") else "",
                        "points": float(row["total"] or 0), "possible": float(row["possible"] or 0), "exercises": exs})
    stats = cohort_stats(reports)
    for st in stats.notebooks:
        st.per_check = False
    stats.notes.append(f"per-check pass rates need the full reports ({sidecar(path).name}, written beside the "
                       "gradebook by `grader check --gradebook`), or the output of `grader check --json`")
    return stats


def load(path: str | Path) -> CohortStats:
    """A gradebook CSV (its reports beside it when there), a ``--json`` output, or a reports .jsonl."""
    path = Path(path)
    if path.suffix == ".csv":
        if sidecar(path).is_file():
            return cohort_stats(read_reports(sidecar(path)))
        return _from_csv(path)
    return cohort_stats(read_reports(path))


def _pct(n: int, d: int) -> str:
    return f"{100 * n / d:.0f}%" if d else "-"


def _median(xs: list[float]) -> float:
    s = sorted(xs)
    n = len(s)
    return (s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2) if n else 0.0


def format_stats(stats: CohortStats, top: int = 10) -> str:
    lines: list[str] = []
    failures = []
    for st in stats.notebooks:
        lines.append(f"{st.notebook}: {st.submissions} submissions"
                     + (f" ({st.unreadable} unreadable)" if st.unreadable else "")
                     + f"; total mean {sum(st.totals) / len(st.totals):.1f}, median {_median(st.totals):g}"
                       f" of {st.possible:g}")
        for ex in st.exercises.values():
            mean = sum(ex.scores) / len(ex.scores) if ex.scores else 0.0
            lines.append(f"  {ex.name} ({ex.possible:g} points): mean {mean:.1f}, median {_median(ex.scores):g}")
            hist = ex.histogram()
            width = max(n for _, n in hist) or 1
            for label, n in hist:
                lines.append(f"      {label:>5} {'#' * round(20 * n / width):<20} {n}")
            if not st.per_check:
                continue
            for (exn, name), cs in st.checks.items():
                if exn != ex.name:
                    continue
                title = check_title(name)
                held = f" ({cs.statuses['not_counted']} not counted)" if cs.statuses["not_counted"] else ""
                lines.append(f"    {title:<46} {cs.visibility:<6} passed by {_pct(cs.passed, st.submissions):>4}"
                             f" of {st.submissions}{held}; wrong in {cs.wrong} of {cs.judged} judged")
                if cs.wrong:
                    failures.append((cs.wrong / cs.judged, cs.wrong, st.notebook, cs))
        lines.append("")
    if failures:
        lines.append("Most frequent failures (share of the submissions each check judged):")
        for share, n, nb, cs in sorted(failures, key=lambda f: (-f[0], -f[1]))[:top]:
            title = check_title(cs.name)
            lines.append(f"  {100 * share:3.0f}% ({n}/{cs.judged})  {nb} {cs.exercise}: {title}")
            if cs.message:
                lines.append(textwrap.fill(cs.message, 100, initial_indent=" " * 8, subsequent_indent=" " * 8))
    if stats.unknown:
        lines.append(f"{stats.unknown} submissions answer no known notebook (not counted above)")
    lines.extend(f"note: {n}" for n in stats.notes)
    return "\n".join(lines).rstrip() + "\n"


def plot(stats: CohortStats, out: str | Path) -> Path:
    """One histogram of scores (fraction of the points) per exercise, in one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [(st.notebook, ex) for st in stats.notebooks for ex in st.exercises.values()]
    if not panels:
        raise ValueError("no graded submissions to plot")
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.8 * rows), squeeze=False)
    for ax, (nb, ex) in zip(axes.flat, panels):
        fracs = [s / ex.possible if ex.possible else 0.0 for s in ex.scores]
        ax.hist(fracs, bins=10, range=(0, 1), color="tab:blue", edgecolor="white")
        ax.set_title(f"{nb}: {ex.name}", fontsize=9)
        ax.set_xlabel(f"fraction of {ex.possible:g} points")
        ax.set_ylabel("submissions")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return Path(out)
