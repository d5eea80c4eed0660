"""Which submissions share their answers: per exercise, the pairs of a cohort whose code is
similar beyond what the exercise forces, and the submissions close to the reference solution.

Similarity is a reason to look, never a verdict: the report ranks pairs and shows their matching
lines side by side (:mod:`grader.cohort.similarity_report` writes it); the instructor reads them and decides.

How an answer becomes comparable (never executed: parsed with :mod:`ast`, as the grader's
extraction does):

1. **What is compared.** The exercise's function and the helpers of its cell that it uses
   (transitively), as :func:`grader.judging.extract.read_submission` found them. A missing, untouched or
   unparsable exercise is not compared.
2. **Normalised.** Comments and docstrings go (the stub's docstring is the course's text, not the
   student's); every name the answer binds -- parameters, locals, loop variables, its helpers --
   becomes ``V``, so renaming hides nothing; names it does not bind (``torch``, ``np``, builtins,
   attributes such as ``batch.reward``) stay, since a copier cannot rename them without breaking
   the code, and they tell independent answers apart.
3. **Reordering undone.** In every block, statements are put in one canonical order that keeps
   each statement after those it depends on (a name one writes and the other reads or writes, a
   method call on a name counting as a write; a ``return``/``raise``/``break`` as a barrier) and
   breaks ties by the statements' normalised text: two orders of independent statements give one
   text. Winnowing alone is order sensitive at every statement boundary, and short statements are
   shorter than a fingerprint: in tests/grader/cohort/test_similarity.py, copies with two independent
   statements swapped score 0.93-1.00 in source order (0.82-1.00 with 20-character k-grams, below an
   independent pair at 0.88), 1.00 in canonical order.
4. **Fingerprinted** by copydetect (the winnowing of MOSS, Schleimer et al. 2003): every ``K``-gram
   of the normalised text, whitespace removed (window 1: an answer is a few hundred characters, so
   every k-gram is kept, and with Python's salted ``hash`` that keeps a report reproducible).
   The stub's own fingerprints (its signature) are boilerplate -- dropped here, not by copydetect's
   ``boilerplate=``, which also drops one occurrence of any k-gram that repeats (its
   ``np.intersect1d(..., assume_unique=True)`` on hashes that are not unique) --, and so, between students, is a
   fingerprint that most of a cohort of at least ``COMMON_MIN`` answers share (MOSS's ``-m``): what
   the exercise forces. The reference solution is compared without the latter, so that a leaked
   solution shows even when half the cohort has it.
5. **Scored.** A pair's similarity is the larger of the two shares: of A's fingerprinted text, how
   much is covered by fingerprints found in B, and the other way round (a copier who adds code to
   a copy is still found). A pair is flagged at ``THRESHOLD`` and above, if the text it shares is at
   least ``MIN_SHARED`` characters of normalised code: a one-line answer is what everyone writes,
   and is reported as too short to tell.
"""

from __future__ import annotations

import ast
import copy
import re
from collections import Counter, defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

# copydetect is imported where it is used: its package imports matplotlib.pyplot and jinja2 (a second),
# which every `grader` command would pay for, since the CLI reads THRESHOLD from here.

REFERENCE = "<reference solution>"  # the pseudo-submission of solutions/
K = 12  # characters of normalised code (whitespace removed) per fingerprint: a statement or less
THRESHOLD = 0.9  # flagged at and above; test_similarity.py's cohort: copies 1.00, independent pairs <= 0.88
MIN_SHARED = 60  # characters of normalised code a flagged pair must share
COMMON_SHARE = 0.5  # between students, a fingerprint in more than this share of a cohort's answers is forced
COMMON_MIN = 10  # ... counted only in a cohort of at least this many answers
FLOOR = 0.3  # pairs below this similarity are left out of the report's tables
MAX_CHARS = 20_000  # normalised characters fingerprinted per answer (the course's answers have < 2 000)
MAX_BLOCK = 200  # statements a block may have to be put in canonical order (the order is quadratic)


# ----------------------------------------------------------------------------- normalisation
@dataclass(frozen=True)
class Unit:
    """One statement (or a compound statement's header) of normalised code."""

    text: str  # normalised, whitespace removed
    lines: tuple[int, int]  # first and last line of the listing it comes from (1-based)


def exercise_code(source: str, name: str) -> str:
    """The function ``name`` of ``source`` and the top-level helpers it uses, transitively, in
    their order in ``source``: the listing an answer is compared on."""
    tree = ast.parse(source)
    defs = {n.name: n for n in tree.body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
    consts = {t.id: n for n in tree.body if isinstance(n, (ast.Assign, ast.AnnAssign))
              for t in (n.targets if isinstance(n, ast.Assign) else [n.target]) if isinstance(t, ast.Name)}
    top = {**consts, **defs}
    keep, todo = set(), [name]
    while todo:
        node = top.get(todo.pop())
        if node is None or id(node) in keep:
            continue
        keep.add(id(node))
        todo.extend(n.id for n in ast.walk(node) if isinstance(n, ast.Name) and n.id in top)
    lines = source.split("\n")
    spans = [(min([n.lineno] + [d.lineno for d in getattr(n, "decorator_list", [])]), n.end_lineno)
             for n in tree.body if id(n) in keep]
    return "\n".join("\n".join(lines[a - 1:b]) for a, b in spans) + "\n"


def _bound_names(tree: ast.AST) -> set[str]:
    """Every name the code binds: parameters, assignment and loop targets, defs, handlers."""
    names: set[str] = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.Name) and isinstance(n.ctx, (ast.Store, ast.Del)):
            names.add(n.id)
        elif isinstance(n, ast.arg):
            names.add(n.arg)
        elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            names.add(n.name)
        elif isinstance(n, ast.ExceptHandler) and n.name:
            names.add(n.name)
        elif isinstance(n, ast.alias) and n.asname:
            names.add(n.asname)
    return names


class _Rename(ast.NodeTransformer):
    """Bound names -> ``V``, string constants kept, docstrings dropped."""

    def __init__(self, bound: set[str]):
        self.bound = bound

    def visit_Name(self, node: ast.Name) -> ast.Name:
        return ast.Name("V", node.ctx) if node.id in self.bound else node

    def visit_arg(self, node: ast.arg) -> ast.arg:
        node.arg, node.annotation = "V", None
        return node

    def _body(self, node):
        body = node.body
        if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant) \
                and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
        node.name = "V"
        if hasattr(node, "returns"):
            node.returns = None
        return self.generic_visit(node)

    visit_FunctionDef = visit_AsyncFunctionDef = visit_ClassDef = _body


_BODIES = ("body", "orelse", "finalbody")
_BARRIERS = (ast.Return, ast.Raise, ast.Break, ast.Continue, ast.Yield, ast.YieldFrom, ast.Global,
             ast.Nonlocal, ast.Await)


def _squash(text: str) -> str:
    return re.sub(r"\s+", "", text)


def _key(stmt: ast.stmt, bound: set[str]) -> str:
    """``stmt``'s normalised text, whatever its names (the tie-break of the canonical order)."""
    return _squash(ast.unparse(_Rename(bound).visit(copy.deepcopy(stmt))))


def _effects(stmt: ast.stmt, bound: set[str]) -> tuple[set[str], set[str], bool]:
    """Names ``stmt`` reads, names it writes (a subscript or attribute assignment, or a method call,
    on a name the code binds writes that name: ``np.sum(x)`` writes nothing, ``x.add_(y)`` writes
    x), and whether it is a barrier (control leaves the block)."""
    reads, writes, barrier = set(), set(), False
    for n in ast.walk(stmt):
        if isinstance(n, ast.Name):
            (writes if isinstance(n.ctx, (ast.Store, ast.Del)) else reads).add(n.id)
        elif (isinstance(n, (ast.Attribute, ast.Subscript)) and isinstance(n.ctx, (ast.Store, ast.Del))
              or isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute)):
            base = n.func if isinstance(n, ast.Call) else n
            while isinstance(base, (ast.Attribute, ast.Subscript, ast.Call)):
                base = base.func if isinstance(base, ast.Call) else base.value
            if isinstance(base, ast.Name) and base.id in bound:
                writes.add(base.id)
        elif isinstance(n, ast.AugAssign) and isinstance(n.target, ast.Name):
            reads.add(n.target.id)
        barrier |= isinstance(n, _BARRIERS)
    return reads, writes, barrier


def _canonical(body: list[ast.stmt], bound: set[str]) -> list[ast.stmt]:
    """``body`` (each nested block first) in the canonical order: a topological order of its
    dependencies (on the code's own names, ``bound``), ties broken by normalised text."""
    for stmt in body:
        for attr in _BODIES:
            block = getattr(stmt, attr, None)
            if isinstance(block, list) and block and isinstance(block[0], ast.stmt):
                setattr(stmt, attr, _canonical(block, bound))
        for handler in getattr(stmt, "handlers", []):
            handler.body = _canonical(handler.body, bound)
    if len(body) < 2 or len(body) > MAX_BLOCK:
        return body
    effects = [_effects(s, bound) for s in body]
    after: dict[int, set[int]] = {j: set() for j in range(len(body))}
    for j, (rj, wj, bj) in enumerate(effects):
        for i in range(j):
            ri, wi, bi = effects[i]
            if bi or bj or wi & (rj | wj) or wj & ri:
                after[j].add(i)
    keys = [_key(s, bound) for s in body]
    order: list[int] = []
    while len(order) < len(body):
        ready = [j for j in range(len(body)) if j not in order and after[j] <= set(order)]
        order.append(min(ready, key=lambda j: (keys[j], j)))
    return [body[j] for j in order]


def _header(stmt: ast.stmt) -> str:
    """A compound statement's first line: the statement with empty blocks, blocks dropped."""
    shell = copy.copy(stmt)
    for attr in _BODIES:
        if isinstance(getattr(shell, attr, None), list):
            setattr(shell, attr, [ast.Pass()] if attr == "body" else [])
    if hasattr(shell, "handlers"):
        shell.handlers = []
    return _squash(" ".join(ast.unparse(shell).split("\n")[:-1]))


def _units(body: list[ast.stmt], spans: dict[int, tuple[int, int]]) -> list[Unit]:
    out = []
    for stmt in body:
        first, last = spans.get(id(stmt), (0, -1))  # (0, -1): a node of the normaliser's own
        blocks = [(attr, getattr(stmt, attr)) for attr in _BODIES if getattr(stmt, attr, None)]
        if not blocks or not isinstance(blocks[0][1][0], ast.stmt):
            out.append(Unit(_squash(ast.unparse(stmt)), (first, last)))
            continue
        out.append(Unit(_header(stmt), (first, max(first, last))))
        out.extend(_units(stmt.body, spans))
        for handler in getattr(stmt, "handlers", []):
            out.append(Unit(_header(handler), (spans[id(handler)][0],) * 2))
            out.extend(_units(handler.body, spans))
        for attr, block in blocks[1:]:
            out.append(Unit(f"{attr}:", (0, -1)))  # `else:` / `finally:`: no line of its own in ast
            out.extend(_units(block, spans))
    return out


def normalise(code: str, exercise: str | None = None) -> list[Unit]:
    """``code`` (a listing from :func:`exercise_code`) as normalised units in canonical order: the
    function ``exercise`` first (default: the first statement), then its helpers, ordered by their
    normalised text (the order of definitions does not matter in Python); raises SyntaxError."""
    tree = ast.parse(code)
    lines = code.split("\n")

    def header_end(n) -> int:  # before its first statement (a docstring, still), comments and blank lines
        end = n.body[0].lineno - 1
        while end > n.lineno and (not lines[end - 1].strip() or lines[end - 1].lstrip().startswith("#")):
            end -= 1
        return end

    spans = {id(n): (min([n.lineno] + [d.lineno for d in getattr(n, "decorator_list", [])]),
                     header_end(n) if isinstance(getattr(n, "body", None), list) and n.body else n.end_lineno)
             for n in ast.walk(tree) if isinstance(n, (ast.stmt, ast.ExceptHandler))}
    bound = _bound_names(tree)
    nodes = [_canonical([n], bound)[0] for n in tree.body]  # each definition's own blocks in canonical order
    first = next((n for n in nodes if getattr(n, "name", None) == exercise), nodes[0]) if nodes else None
    ordered = ([first] if first else []) + sorted((n for n in nodes if n is not first), key=lambda n: _key(n, bound))
    return _units([_Rename(bound).visit(n) for n in ordered], spans)


# ----------------------------------------------------------------------------- fingerprints
# A set of characters of an answer's normalised text is a Python int used as a bit set (bit i:
# character i): the union of a pair's matching k-grams is an OR, its size a bit_count. A cohort of
# 300 has 45 000 pairs per exercise; numpy arrays per pair cost ten times as much.
@dataclass
class Answer:
    """One submission's answer to one exercise, fingerprinted."""

    submission: str  # the file's path, or REFERENCE
    student: str
    code: str  # the listing shown in the report
    units: list[Unit]
    prints: dict[int, int]  # fingerprint hash -> the characters its k-grams cover; boilerplate removed
    distinct: dict[int, int]  # the same, less the cohort's common fingerprints (between students)
    size: int = 0  # characters the prints cover
    distinct_size: int = 0  # characters the distinct prints cover


def _covered(prints: dict[int, int]) -> int:
    union = 0
    for chars in prints.values():
        union |= chars
    return union.bit_count()


def fingerprint(submission: str, student: str, code: str, exercise: str | None = None,
                boilerplate: frozenset = frozenset()) -> Answer:
    """``code``, an answer to ``exercise``, normalised and fingerprinted (copydetect: every k-gram
    hashed, winnowing window 1), less the ``boilerplate`` fingerprints."""
    from copydetect.utils import get_document_fingerprints

    units = normalise(code, exercise)
    doc = "".join(u.text for u in units)[:MAX_CHARS]  # a pasted blob must not slow every pair it is in
    _, where = get_document_fingerprints(doc, K, 1) if len(doc) >= K else (set(), {})
    kgram = (1 << K) - 1
    prints = {}
    for h, starts in where.items():
        if h not in boilerplate:
            chars = 0
            for start in starts:
                chars |= kgram << int(start)
            prints[int(h)] = chars
    return Answer(submission, student, code, units, prints, prints, _covered(prints), _covered(prints))


def boilerplate_of(stub_code: str) -> frozenset:
    """The fingerprints of an exercise's stub: text every answer starts from."""
    return frozenset(fingerprint("", "", stub_code).prints)


def discount_common(answers: list[Answer]) -> None:
    """Between students, drop the fingerprints that more than COMMON_SHARE of a cohort of at
    least COMMON_MIN answers share: what the exercise forces (MOSS's ``-m``)."""
    if len(answers) < COMMON_MIN:
        return
    counts = Counter(h for a in answers for h in a.prints)
    common = {h for h, n in counts.items() if n > COMMON_SHARE * len(answers)}
    for a in answers:
        a.distinct = {h: c for h, c in a.prints.items() if h not in common}
        a.distinct_size = _covered(a.distinct)


@dataclass(frozen=True)
class Pair:
    exercise: str
    a: Answer
    b: Answer
    similarity: float  # max(share_a, share_b)
    share_a: float  # of A's fingerprinted text, the part found in B
    share_b: float
    shared: int  # characters of normalised code in the matches (the smaller side's count)
    lines_a: tuple[int, ...]  # listing lines of A in a match (pairs at or above the report's floor)
    lines_b: tuple[int, ...]
    flagged: bool  # similarity at or above the report's threshold, and at least MIN_SHARED shared


def compare(exercise: str, a: Answer, b: Answer, threshold: float = THRESHOLD, floor: float = 0.0) -> Pair:
    """The pair (a, b); its matching lines only at ``floor`` and above."""
    with_reference = REFERENCE in (a.submission, b.submission)
    sides = [(x.prints, x.size) if with_reference else (x.distinct, x.distinct_size) for x in (a, b)]
    common = sides[0][0].keys() & sides[1][0].keys()
    if not common:
        return Pair(exercise, a, b, 0.0, 0.0, 0.0, 0, (), (), False)
    shares, matches = [], []
    for prints, size in sides:
        match = 0
        for h in common:
            match |= prints[h]
        matches.append(match)
        shares.append(match.bit_count() / max(size, 1))
    similarity, shared = max(shares), min(m.bit_count() for m in matches)
    lines = [_matching_lines(a, matches[0]), _matching_lines(b, matches[1])] if similarity >= floor else [(), ()]
    return Pair(exercise, a, b, similarity, shares[0], shares[1], shared, *lines,
                similarity >= threshold and shared >= MIN_SHARED)


def _matching_lines(ans: Answer, match: int) -> tuple[int, ...]:
    """Listing lines of the units at least half of whose normalised text is in ``match``."""
    out: set[int] = set()
    start = 0
    for u in ans.units:
        n = len(u.text)
        if n and ((match >> start) & ((1 << n) - 1)).bit_count() * 2 >= n:
            out.update(range(u.lines[0], u.lines[1] + 1))
        start += n
    return tuple(sorted(out))


# ----------------------------------------------------------------------------- a cohort
@dataclass
class Report:
    """Per exercise ("notebook exercise"), every compared pair at or above ``floor``, most similar
    first; the reference solution is the pseudo-submission REFERENCE."""

    pairs: dict[str, list[Pair]]
    answers: dict[str, int]  # how many students' answers were compared
    short: dict[str, bool]  # the reference answer itself is shorter than MIN_SHARED: too short to tell
    threshold: float = THRESHOLD
    skipped: list[str] = field(default_factory=list)  # files and answers not compared, and why

    def flagged(self, key: str) -> list[Pair]:
        return [p for p in self.pairs[key] if p.flagged]


def reference_answers(suite) -> dict[str, tuple[Answer, frozenset]]:
    """Per exercise of ``suite``: the reference solution fingerprinted, and its stub's fingerprints
    (the boilerplate of every answer)."""
    from grader.authoring.build import solution_sources, stub_from_solution

    out = {}
    for name, src in solution_sources(suite).items():
        stub = boilerplate_of(stub_from_solution(src))
        out[name] = fingerprint(REFERENCE, REFERENCE, exercise_code(src, name), name, stub), stub
    return out


def similarity_report(paths: Iterable[str], notebook: str | None = None, threshold: float = THRESHOLD,
                      floor: float = FLOOR) -> Report:
    """Discover ``paths`` as ``grader check`` does (:func:`grader.cohort.batch.plan`), then compare every
    exercise's answers with each other and with the reference solution."""
    from grader.cohort.batch import plan
    from grader.judging.extract import Status, SubmissionError, read_submission

    batch = plan(paths, notebook=notebook)
    skipped = list(batch.messages)
    answers: dict[str, list[Answer]] = defaultdict(list)
    refs: dict[str, tuple[Answer, frozenset]] = {}
    for item in batch.items:
        if item.suite is None:
            skipped.append(f"{item.path}: cannot tell which notebook this answers (name it, or pass --notebook)")
            continue
        nb = item.suite.notebook
        if f"{nb} {item.suite.exercises[0]}" not in refs:
            refs.update({f"{nb} {name}": r for name, r in reference_answers(item.suite).items()})
        try:
            sub = read_submission(item.path, item.suite.exercises)
        except SubmissionError as err:
            skipped.append(str(err))
            continue
        for name, ex in sub.exercises.items():
            key = f"{nb} {name}"
            if ex.status is not Status.FOUND:
                continue
            try:
                answers[key].append(fingerprint(str(item.path), item.student, exercise_code(ex.source, name),
                                                name, refs[key][1]))
            except (SyntaxError, RecursionError, MemoryError, ValueError) as err:  # what extract.py survives
                skipped.append(f"{item.path}: {name} not compared ({type(err).__name__}: {err})")
    return compare_cohort(answers, {k: r for k, (r, _) in refs.items() if k in answers}, threshold, floor, skipped)


def compare_cohort(answers: dict[str, list[Answer]], refs: dict[str, Answer], threshold: float = THRESHOLD,
                   floor: float = FLOOR, skipped: list[str] | None = None) -> Report:
    """Every pair of each exercise's answers, and each answer with the reference (``refs``)."""
    pairs, counts, short = {}, {}, {}
    for key, group in answers.items():
        discount_common(group)
        found = [compare(key, a, b, threshold, floor) for i, a in enumerate(group) for b in group[i + 1:]]
        if key in refs:
            found += [compare(key, a, refs[key], threshold, floor) for a in group]
        pairs[key] = sorted((p for p in found if p.similarity >= floor),
                            key=lambda p: (-p.similarity, -p.shared, p.a.submission, p.b.submission))
        counts[key] = len(group)
        short[key] = key in refs and refs[key].size < MIN_SHARED
    return Report(pairs, counts, short, threshold, skipped or [])
