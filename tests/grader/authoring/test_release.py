"""Release by notebook: a release through NN holds notebooks 01..NN and no course module that
answers an exercise of an open notebook, and the declarations that decide it are complete."""

import ast
import importlib
import inspect
import json
import subprocess
import sys

import pytest

from grader import REPO_ROOT
from grader.authoring.bundle import write_bundle
from grader.authoring.notebook import check
from grader.authoring.registry import suite_for_notebook
from grader.authoring.release import COURSE_DIR, course_imports, declared_answers, notebook_names, number, release

NOTEBOOKS = notebook_names()
LAST = number(NOTEBOOKS[-1])


def test_each_release_withholds_what_answers_an_open_notebook():
    assert release(1).withheld.keys() == {"tabular_pg", "gae", "ppo"}  # 04 and 09 are not even out
    four = release(4)
    assert "tabular_pg" in four.course_modules  # notebook 04 needs it, and 01 is closed
    assert four.withheld == {"gae": "answers 04_reinforce: reward_to_go; 09_a2c_gae: gae_advantages",
                             "ppo": "imports course.gae, which is withheld"}
    assert "batched" in four.course_modules  # the seed-batched core answers nothing: 04's REINFORCE trains on it
    assert release(9).withheld.keys() == {"gae", "ppo"}
    assert release(LAST).withheld == {}  # every answer in course/ is of a notebook before the last
    assert release(LAST, first_open=9).withheld.keys() == {"gae", "ppo"}  # 09 still open
    assert release(3).notebooks == NOTEBOOKS[:3]
    with pytest.raises(ValueError, match="no notebook 11"):
        release(11)
    with pytest.raises(ValueError, match="first open"):
        release(4, first_open=5)


def _notebook_course_imports(name: str) -> set[str]:
    cells = json.loads((REPO_ROOT / "notebooks" / f"{name}.ipynb").read_text())["cells"]
    found = set()
    for cell in cells:
        if cell["cell_type"] != "code":
            continue
        source = "".join(cell["source"])
        try:
            tree = ast.parse(source)
        except SyntaxError:  # IPython magics: none of them import the course
            tree = ast.parse("\n".join(line for line in source.split("\n") if not line.lstrip().startswith(("%", "!"))))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module == "course":
                found |= {a.name for a in node.names if (COURSE_DIR / f"{a.name}.py").is_file()}
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("course."):
                found.add(node.module.split(".")[1])
            elif isinstance(node, ast.Import):
                found |= {a.name.split(".")[1] for a in node.names if a.name.startswith("course.")}
    return found


@pytest.mark.parametrize("through", range(1, LAST + 1))
def test_every_notebook_of_a_release_runs_on_what_the_release_holds(through):
    rel = release(through)
    shipped = set(rel.course_modules)
    for name in rel.notebooks:
        needed = _notebook_course_imports(name)
        for m in list(needed):  # and what those import in turn
            needed |= course_imports(COURSE_DIR / f"{m}.py")
        assert needed <= shipped, f"{name} needs {sorted(needed - shipped)}, withheld in the release through {through:02d}"


def test_declarations_name_real_notebooks_and_exercises():
    for path in COURSE_DIR.glob("*.py"):
        for nb, exercises in declared_answers(path).items():
            assert nb in NOTEBOOKS, f"{path.name}: no notebook {nb}"
            assert set(exercises) <= set(suite_for_notebook(nb).exercises), f"{path.name}: {exercises}"


def test_a_release_bundle_holds_only_its_notebooks_and_modules(tmp_path):
    out = write_bundle(tmp_path / "b", through=4)
    assert sorted(p.stem for p in (out / "notebooks").glob("*.ipynb")) == NOTEBOOKS[:4]
    assert (out / "notebooks" / "NOTATION.md").is_file()
    assert not (out / "course" / "gae.py").exists() and not (out / "course" / "ppo.py").exists()
    assert (out / "course" / "tabular_pg.py").is_file() and (out / "course" / "reinforce.py").is_file()
    suites = sorted(p.name for p in (out / "grader" / "suites").glob("nb*"))
    assert [number(s) for s in suites] == [1, 2, 3, 4]
    readme = (out / "README.md").read_text()
    assert "| 04 |" in readme and "| 05 |" not in readme
    # the bundle's own course/, without this checkout's editable-install finder (which maps every
    # course.* name to this checkout)
    code = ("import sys; sys.path.insert(0, sys.argv[1])\n"
            "sys.meta_path[:] = [f for f in sys.meta_path if 'editable' not in repr(f)]\n"
            "import course.reinforce, course.tabular_pg\n"
            "try:\n    import course.gae\nexcept ImportError:\n    print('no gae')")
    proc = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True, timeout=120,
                          cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip() == "no gae", proc.stdout + proc.stderr


# ---- completeness: no exercise of an open notebook can be answered by calling the release ----------------

def _exercise_signatures(notebook: str) -> dict[str, inspect.Signature]:
    solution = importlib.import_module(f"solutions.nb{notebook}")
    return {ex: inspect.signature(getattr(solution, ex)) for ex in suite_for_notebook(notebook).exercises}


SCAFFOLDING = ("train", "run_", "plot", "make_", "evaluate")  # loops, plots, factories: they take holes,
# environments or budgets, never an exercise's inputs, and calling one with them would start a training run


def _public_functions(modules):
    for m in modules:
        module = importlib.import_module(f"course.{m}")
        for name, fn in vars(module).items():
            if (inspect.isfunction(fn) and fn.__module__ == module.__name__ and not name.startswith("_")
                    and not name.startswith(SCAFFOLDING) and not name.endswith("_explorer")):
                yield f"course.{m}.{name}", fn


def _candidates(signature: inspect.Signature, fn):
    """Ways to hand ``fn`` in as the exercise: its required parameters filled from the exercise's
    arguments in order, where at least half of their names are the exercise's own (an answer takes
    the exercise's inputs), its result as it is or, where it returns a tuple, its first element."""
    try:
        own = inspect.signature(fn)
    except (TypeError, ValueError):
        return
    params = [p.name for p in own.parameters.values()
              if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    ours = list(signature.parameters)
    if not params or len(params) > len(ours) or 2 * len(set(params) & set(ours)) < len(params):
        return
    order = tuple(params) if set(params) <= set(ours) else tuple(ours[:len(params)])
    for first in (False, True) if "tuple" in str(own.return_annotation) else (False,):
        def answer(*args, _first=first, **kwargs):
            bound = signature.bind(*args, **kwargs)
            bound.apply_defaults()
            out = fn(*(bound.arguments[o] for o in order))
            return out[0] if _first and isinstance(out, tuple) else out
        answer.__signature__ = signature
        yield answer


def _answers(notebook: str, modules) -> list[str]:
    """What in ``modules`` passes every public check of one of ``notebook``'s exercises."""
    found = []
    for exercise, signature in _exercise_signatures(notebook).items():
        for where, fn in _public_functions(modules):
            if any(check(exercise, {exercise: answer}).ok for answer in _candidates(signature, fn)):
                found.append(f"{where} answers {exercise}")
    return found


@pytest.mark.parametrize("notebook", NOTEBOOKS)
def test_no_exercise_can_be_answered_by_calling_its_release(notebook):
    assert _answers(notebook, release(number(notebook)).course_modules) == []


def test_the_search_finds_an_answer_where_one_is_shipped():
    """Without the release rule (every course module shipped), the search finds the answers that
    the declarations withhold: so a module that answers an exercise and is not declared is found."""
    found = _answers("09_a2c_gae", ["gae"]) + _answers("01_mdp", ["tabular_pg"])
    assert found == ["course.gae.gae answers gae_advantages",
                     "course.tabular_pg.policy_values answers policy_evaluation"], found
