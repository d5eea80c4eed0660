"""The similarity report ranks planted copies above independent answers.

The cohort: every correct alternative of test_buggy_answers.py's ``CORRECT`` (notebooks 01-10) is
an independent student, and so is the reference solution; each keeps the stub's docstring, as a
student does. Planted on them: copies with their local variables renamed and comments of their
own (``ren``), the same of the reference solution (``leak``), copies renamed whose result is held
in a variable before it is returned (``temp``: an edit that normalising does not undo), copies with
independent statements swapped (``swap``) and a copy with a helper inlined (``inline``, of an
independent ``helper`` student).
"""

import ast
import csv
import textwrap
from pathlib import Path

import nbformat
import pytest

from grader.authoring import build

from grader.cohort import similarity
from grader.cli import main
from grader.authoring.registry import load_suite
from test_buggy_answers import CORRECT, PRELUDES

# (notebook, exercise, alternative (an index into that exercise's CORRECT, or "ref"), statements swapped)
SWAPS = [
    ("03_dqn", "double_dqn_target", 0, (1, 2)),
    ("03_dqn", "prioritized_sampling", 0, (1, 2)),
    ("08_sac", "squashed_gaussian_sample", 1, (1, 2)),
    ("09_a2c_gae", "gae_advantages", 0, (2, 3)),
    ("09_a2c_gae", "a2c_loss", "ref", (1, 2)),
    ("08_sac", "squashed_gaussian_sample", "ref", (3, 4)),
]
HELPER = '''
def _smoothed_action(mu, eps, noise_std, noise_clip, low, high):
    noise = torch.maximum(torch.minimum(noise_std * eps, noise_clip), -noise_clip)
    return torch.maximum(torch.minimum(mu + noise, high), low)


def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low, action_high):
    mu = target_actor(batch.next_obs).detach()
    a = _smoothed_action(mu, eps, noise_std, noise_clip, action_low, action_high)
    values = torch.stack(target_critic(batch.next_obs, a), dim=0).detach()
    alive = (batch.terminated < 0.5).float()
    return batch.reward + alive * gamma * values.min(dim=0).values
'''
INLINED = '''
def td3_target(batch, target_actor, target_critic, gamma, eps, noise_std, noise_clip, action_low, action_high):
    # smooth the target action (inlined: my own helper was not needed)
    m = target_actor(batch.next_obs).detach()
    n = torch.maximum(torch.minimum(noise_std * eps, noise_clip), -noise_clip)
    act = torch.maximum(torch.minimum(m + n, action_high), action_low)
    qs = torch.stack(target_critic(batch.next_obs, act), dim=0).detach()
    not_done = (batch.terminated < 0.5).float()
    return batch.reward + not_done * gamma * qs.min(dim=0).values  # clipped double Q
'''


class _Rename(ast.NodeTransformer):
    """What a copier does: every local variable and helper renamed; the signature kept (the grader
    calls the function with the stub's parameter names)."""

    def __init__(self, params: set[str], tag: str):
        self.params, self.tag = params, tag

    def visit_Name(self, node):
        if node.id in self.locals:
            node.id = f"{self.tag}_{node.id.lower()}_{len(node.id)}"
        return node

    def visit_Module(self, node):
        self.locals = {n.id for n in ast.walk(node) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        self.locals |= {n.name for n in node.body[:-1] if isinstance(n, ast.FunctionDef)}  # helpers
        self.locals -= self.params
        return self.generic_visit(node)


def _renamed(source: str, exercise: str, tag: str = "my") -> str:
    """``source`` with its locals renamed (``tag`` + old name) and comments of the copier's own
    between its lines."""
    tree = ast.parse(source)
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == exercise)
    tree = _Rename({a.arg for a in fn.args.args}, tag).visit(tree)
    lines = ast.unparse(tree).split("\n")
    out = []
    for i, line in enumerate(lines):
        indent = line[:len(line) - len(line.lstrip())]
        if i % 2 and line.strip() and not line.strip().startswith(("def ", "@", "else", "elif", "except")):
            out.append(f"{indent}# step {i}: what this line does, in the copier's words")
        out.append(line)
    return "\n".join(out) + "\n"


def _temp_return(source: str, exercise: str) -> str:
    """``source`` whose last ``return EXPR`` becomes ``result = EXPR`` then ``return result``."""
    tree = ast.parse(source)
    body = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == exercise).body
    while isinstance(body[-1], ast.With):
        body = body[-1].body
    if isinstance(body[-1], ast.Return) and body[-1].value is not None:
        body[-1:] = [ast.Assign([ast.Name("result", ast.Store())], body[-1].value),
                     ast.Return(ast.Name("result", ast.Load()))]
    return ast.unparse(ast.fix_missing_locations(tree)) + "\n"


def _swapped(source: str, exercise: str, i: int, j: int) -> str:
    tree = ast.parse(source)
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == exercise)
    body = fn.body[0].body if isinstance(fn.body[0], ast.With) and len(fn.body) == 1 else fn.body
    body[i], body[j] = body[j], body[i]
    return ast.unparse(tree) + "\n"


def _with_docstring(source: str, exercise: str, reference: str) -> str:
    """``source`` with the stub's docstring in ``exercise``, as a student's answer keeps it."""
    doc = ast.get_docstring(next(n for n in ast.parse(reference).body if isinstance(n, ast.FunctionDef)),
                            clean=False)
    tree = ast.parse(source)
    fn = next(n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == exercise)
    lines = source.split("\n")
    indent = " " * fn.body[0].col_offset
    at = fn.body[0].lineno - 1
    return "\n".join(lines[:at] + [f'{indent}"""{doc}"""'] + lines[at:])


def _strip_docstring(source: str) -> str:
    tree = ast.parse(source)
    for fn in tree.body:
        if isinstance(fn, ast.FunctionDef) and ast.get_docstring(fn) is not None:
            fn.body = fn.body[1:]
    return ast.unparse(tree) + "\n"


def _build_cohort(root: Path) -> dict[str, str]:
    """Write the cohort into ``root``; returns each student's kind, by student name."""
    answers: dict[tuple[str, str, object], str] = {}  # (notebook, exercise, alternative) -> source
    for notebook, exercise, source in CORRECT:
        n = sum(1 for key in answers if key[:2] == (notebook, exercise))
        answers[notebook, exercise, n] = textwrap.dedent(source)
    refs = {}
    for notebook in sorted({nb for nb, _, _ in CORRECT}):
        suite = load_suite("nb" + notebook)
        for name, src in build.solution_sources(suite).items():
            refs[notebook, name] = src
            answers[notebook, name, "ref"] = _strip_docstring(src)
    files: dict[tuple[str, str], dict[str, str]] = {}  # (notebook, student) -> exercise -> source
    kinds = {}

    def add(notebook, student, kind, exercise, source):
        src = _with_docstring(source, exercise, refs[notebook, exercise])
        files.setdefault((notebook, student), {})[exercise] = src
        kinds[student] = kind

    for (notebook, exercise, alt), source in answers.items():
        if alt != "ref":
            add(notebook, f"alt{alt}", "independent", exercise, source)
        add(notebook, "leak" if alt == "ref" else f"ren{alt}", "copy", exercise, _renamed(source, exercise))
        if alt != "ref":
            add(notebook, f"temp{alt}", "copy", exercise, _renamed(_temp_return(source, exercise), exercise))
    for k, (notebook, exercise, alt, (i, j)) in enumerate(SWAPS):
        add(notebook, f"swap{k}", "copy", exercise, _swapped(answers[notebook, exercise, alt], exercise, i, j))
    add("07_td3", "helper", "independent", "td3_target", HELPER)
    add("07_td3", "inline", "copy", "td3_target", INLINED)
    for (notebook, student), exercises in files.items():
        text = PRELUDES[notebook] + "\n\n".join(exercises.values())
        if (notebook, student) == ("01_mdp", "leak"):  # one notebook among the .py files
            path = build.NOTEBOOKS_DIR / "01_mdp.ipynb"
            nb = nbformat.read(path, as_version=4)
            for name, cell in build.exercise_cells(nb, tuple(exercises)).items():
                nb.cells[cell].source = exercises[name]
            nbformat.write(nb, root / f"01_mdp-{student}.ipynb")
        else:
            (root / f"{notebook}-{student}.py").write_text(text)
    return kinds


def _planted(pair) -> bool:
    """A copy with its original: ren<i>/alt<i>, leak/reference, swap<k>/its source, inline/helper
    (temp<i>/alt<i> is measured apart: see the last test)."""
    a, b = sorted([pair.a.student, pair.b.student])
    ex = pair.exercise.split(" ")[1]
    if (a, b) == (similarity.REFERENCE, "leak") or (a, b) == ("helper", "inline"):
        return True
    if a.startswith("alt") and b == "ren" + a[3:]:
        return True
    for k, (_, exercise, alt, _) in enumerate(SWAPS):
        if exercise == ex and "swap" + str(k) in (a, b):
            return {a, b} - {"swap" + str(k)} == {similarity.REFERENCE if alt == "ref" else f"alt{alt}"}
    return False


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    root = tmp_path_factory.mktemp("cohort")
    kinds = _build_cohort(root)
    return similarity.similarity_report([str(root)], floor=0.0), kinds, root


def _classes(rep, kinds):
    """Every pair of the report: planted (a copy and its original) or independent (two independent
    answers: alternatives, the helper student, the reference solution); pairs of two copies, or of a
    copy and something it was not copied from, are neither."""
    planted, independent = [], []
    independent_kind = lambda s: s == similarity.REFERENCE or kinds[s] == "independent"  # noqa: E731
    for key, pairs in rep.pairs.items():
        for p in pairs:
            if _planted(p):
                planted.append(p)
            elif independent_kind(p.a.student) and independent_kind(p.b.student):
                independent.append(p)
    return planted, independent


def test_every_planted_copy_ranks_above_every_independent_pair(report):
    rep, kinds, _ = report
    planted, independent = _classes(rep, kinds)
    # an answer shorter than MIN_SHARED cannot be told from what everyone writes (it is never flagged)
    long_enough = [p for p in planted if min(p.a.size, p.b.size) >= similarity.MIN_SHARED]
    assert len(long_enough) >= 60 and len(independent) >= 30, (len(long_enough), len(independent))
    worst = min(long_enough, key=lambda p: p.similarity)
    best = max(independent, key=lambda p: p.similarity)
    assert worst.similarity > best.similarity, (
        f"a planted copy ({worst.exercise}: {worst.a.student} ~ {worst.b.student}, {worst.similarity:.2f}) ranks "
        f"below an independent pair ({best.exercise}: {best.a.student} ~ {best.b.student}, {best.similarity:.2f})")
    flagged_planted = [p for p in long_enough if p.flagged]
    flagged_independent = [p for p in independent if p.flagged]
    assert len(flagged_planted) == len(long_enough), [
        (p.exercise, p.a.student, p.b.student, round(p.similarity, 2), p.shared) for p in long_enough if not p.flagged]
    assert not flagged_independent
    too_short = [p for p in planted if p not in long_enough]
    assert not any(p.flagged for p in too_short)
    print(f"\nat the default threshold ({similarity.THRESHOLD}, >= {similarity.MIN_SHARED} shared characters): "
          f"recall {len(flagged_planted)}/{len(long_enough)}, precision {len(flagged_planted)}/"
          f"{len(flagged_planted) + len(flagged_independent)} ({len(independent)} independent pairs); lowest "
          f"planted {worst.similarity:.2f}, highest independent {best.similarity:.2f}; {len(too_short)} planted "
          f"copies of answers too short to tell, none flagged")


def test_a_one_line_answer_is_too_short_to_tell(report):
    rep, kinds, _ = report
    assert rep.short["07_td3 update_actor_now"] and not rep.short["07_td3 td3_target"]
    assert not rep.flagged("07_td3 update_actor_now")  # the copies are there, but everyone writes that line


HOSTILE = '=HYPERLINK("x")<img src=x onerror=alert(1)>\x1b[2J'  # a formula, markup, a terminal escape


def _pair_of(root: Path, names: list[str]) -> None:
    """Two submissions of notebook 01 that answer policy_evaluation alone, the same answer (the
    second renamed); its other exercises are untouched stubs (not graded, not compared)."""
    source = _with_docstring(textwrap.dedent(CORRECT[0][2]), "policy_evaluation",
                             build.solution_sources(load_suite("nb01_mdp"))["policy_evaluation"])
    for i, name in enumerate(names):
        (root / f"01_mdp-{name}.py").write_text(PRELUDES["01_mdp"] + (_renamed(source, "policy_evaluation") if i
                                                                       else source))


def test_hostile_file_names_are_neutralised_in_every_output(tmp_path, capsys):
    _pair_of(tmp_path, [HOSTILE, "bob"])
    assert main(["similarity", str(tmp_path), "--out", str(tmp_path / "out")]) == 0
    terminal = capsys.readouterr().out
    assert "1 pair flagged" in terminal and "\x1b" not in terminal
    with open(tmp_path / "out" / "similarity.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    hostile = next(r for r in rows if "HYPERLINK" in r["student_a"] + r["student_b"])
    assert "'=HYPERLINK" in hostile["student_a"] + hostile["student_b"]
    assert all(not cell.startswith(("=", "+", "-", "@", "\t", "\r")) for r in rows for cell in r.values())
    page = (tmp_path / "out" / "similarity.html").read_text(encoding="utf-8")
    assert "<img" not in page and "&lt;img src=x onerror=alert(1)&gt;" in page


def test_check_similarity_writes_the_report_beside_the_gradebook(tmp_path, capsys):
    _pair_of(tmp_path, ["ann", "bob"])
    book = tmp_path / "grades.csv"
    assert main(["check", str(tmp_path), "--gradebook", str(book), "--brief", "--similarity", "--jobs", "2"]) == 0
    out = capsys.readouterr().out
    assert "01_mdp policy_evaluation: 2 answers, 1 pair flagged (0 with the reference solution)" in out
    assert (tmp_path / "grades.similarity" / "similarity.html").is_file()


def _texts(code: str, exercise: str = "f") -> list[str]:
    return [u.text for u in similarity.normalise(code, exercise)]


def test_normalising_undoes_renaming_comments_docstrings_and_reordering_but_keeps_dependencies():
    a = "def f(x, y):\n    s = np.sum(x)\n    t = y.mean()\n    return s + t\n"
    b = ('def f(x, y):\n    """A docstring."""\n    # the mean first\n    mean_y = y.mean()  # another comment\n'
         "    total = np.sum(x)\n    return total + mean_y\n")
    assert _texts(a) == _texts(b)
    dependent = "def f(x, y):\n    x.add_(y)\n    s = x.sum()\n    return s\n"  # the method call writes x
    swapped = "def f(x, y):\n    s = x.sum()\n    x.add_(y)\n    return s\n"
    assert _texts(dependent) != _texts(swapped)
    assert "np.sum" in "".join(_texts(a)) and ".mean()" in "".join(_texts(a))  # what the code does not bind stays
    helper_first = "def g(v):\n    return v * 2\n\n\ndef f(x):\n    return g(x) + 1\n"
    assert _texts(helper_first)[0] == "defV(V):" and _texts(helper_first)[1] == "returnV(V)+1"


def test_untouched_missing_and_unparsable_exercises_are_not_compared(tmp_path):
    stub = build.stubbed_notebook(build.NOTEBOOKS_DIR / "01_mdp.ipynb")
    nbformat.write(stub, tmp_path / "01_mdp-ann.ipynb")  # every exercise still the stub
    (tmp_path / "01_mdp-bob.py").write_text("import numpy as np\n\ndef policy_evaluation(mdp, policy, tol=1e-10:\n")
    (tmp_path / "01_mdp-cat.py").write_text(PRELUDES["01_mdp"] + textwrap.dedent(CORRECT[0][2]))
    rep = similarity.similarity_report([str(tmp_path)], floor=0.0)
    assert rep.answers == {"01_mdp policy_evaluation": 1}  # cat's; ann's stubs, bob's syntax error: nothing
    assert [(p.a.student, p.b.student) for p in rep.pairs["01_mdp policy_evaluation"]] == [
        ("cat", similarity.REFERENCE)]


def test_what_most_of_a_cohort_writes_does_not_count_between_students():
    shared = "def f(x):\n    y = torch.clamp(x, -1.0, 1.0)\n    return y.exp().mean()\n"
    own = ("def f(x):\n    y = torch.clamp(x, -1.0, 1.0)\n    z = x.flip(0).cumsum(0)\n    w = torch.outer(z, y).diag()\n"
           "    return (y * z * w).mean()\n")
    cohort = [similarity.fingerprint(f"s{i}", f"s{i}", shared, "f") for i in range(similarity.COMMON_MIN)]
    cohort += [similarity.fingerprint("t", "t", own, "f"), similarity.fingerprint("u", "u", own, "f")]
    rep = similarity.compare_cohort({"nb f": cohort}, {})
    top = rep.pairs["nb f"][0]
    assert {top.a.student, top.b.student} == {"t", "u"} and top.flagged  # their own line is what they share
    assert not any(p.flagged for p in rep.pairs["nb f"][1:])  # the common clamp line counts for no one


def _temp_pair(pair) -> bool:
    a, b = sorted([pair.a.student, pair.b.student])  # "alt0" < "temp0"
    return a.startswith("alt") and b == "temp" + a[3:]


def test_a_copy_with_its_result_in_a_temporary_is_found_unless_the_answer_is_one_short_line(report):
    """An edit normalising does not undo costs the k-grams across it, about K characters on either
    side: a tenth of a 200-character answer, a third of a 60-character one-liner."""
    rep, kinds, _ = report
    _, independent = _classes(rep, kinds)
    best = max(p.similarity for p in independent)
    temp = [p for pairs in rep.pairs.values() for p in pairs if _temp_pair(p)]
    long_enough = [p for p in temp if min(p.a.size, p.b.size) >= 80]
    assert len(long_enough) >= 25
    missed = [(p.exercise, round(p.similarity, 2)) for p in long_enough if not (p.flagged and p.similarity > best)]
    assert not missed
    print(f"\ncopies with a temporary: {sum(p.flagged for p in temp)}/{len(temp)} flagged "
          f"({len(long_enough)} of at least 80 characters: all), lowest {min(p.similarity for p in temp):.2f}")


def test_a_copy_with_code_added_is_found_by_the_share_of_the_original_it_contains():
    original = similarity.fingerprint("a", "ann", INLINED, "td3_target")
    padded = INLINED.replace("    return ", "    extra = torch.cumsum(qs, dim=1).flip(0) * 3.5 + torch.ones_like(qs)\n"
                             "    unused = [torch.tanh(x).sum() for x in extra.unbind(0)]\n    return ")
    copy_ = similarity.fingerprint("b", "bob", _renamed(padded, "td3_target"), "td3_target")
    pair = similarity.compare("07_td3 td3_target", original, copy_)
    assert pair.share_a == 1.0 and pair.share_b < 0.8 and pair.flagged  # all of ann's is in bob's
