"""The Gradescope autograder, run here: unpack autograder.zip into a temporary root, run its
``run_autograder`` with that root, and validate ``results.json`` against Gradescope's documented
format (https://gradescope-autograders.readthedocs.io/en/latest/specs/)."""

import json
import os
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import nbformat
import pytest

from grader.authoring import build
from grader.cohort.gradescope import TORCH_CPU_INDEX, setup_sh, write_autograder
from grader.authoring.registry import load_suite

REPO = Path(__file__).resolve().parents[3]
NB01 = REPO / "notebooks" / "01_mdp.ipynb"
SUITE = load_suite("nb01_mdp")
VISIBILITIES = {"visible", "hidden", "after_due_date", "after_published"}


def validate(results: dict) -> None:
    """Gradescope's results.json: the fields this autograder writes, with their types."""
    assert isinstance(results["score"], (int, float))
    assert isinstance(results["execution_time"], (int, float)) and results["execution_time"] >= 0
    assert isinstance(results["output"], str) and results["output"]
    assert isinstance(results["tests"], list) and results["tests"]
    for t in results["tests"]:
        assert set(t) == {"name", "score", "max_score", "output", "visibility"}, t
        assert isinstance(t["name"], str) and isinstance(t["output"], str)
        assert 0 <= t["score"] <= t["max_score"]
        assert t["visibility"] in VISIBILITIES
    assert results["score"] == pytest.approx(sum(t["score"] for t in results["tests"]))
    assert sum(t["max_score"] for t in results["tests"]) == SUITE.total_points  # never 0 of 0


@pytest.fixture(scope="module")
def autograder(tmp_path_factory):
    return write_autograder(SUITE, tmp_path_factory.mktemp("gs"))


def run_autograder(zip_path: Path, root: Path, files: dict[str, bytes]) -> dict:
    """Gradescope's steps: unzip into ROOT/source, put the submission in ROOT/submission, run."""
    with zipfile.ZipFile(zip_path) as zf:
        zf.extractall(root / "source")
    (root / "submission").mkdir(parents=True)
    for name, data in files.items():
        (root / "submission" / name).write_bytes(data)
    env = {**os.environ, "AUTOGRADER_ROOT": str(root), "AUTOGRADER_PYTHON": sys.executable}
    proc = subprocess.run(["bash", str(root / "source" / "run_autograder")], cwd=root, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    results = json.loads((root / "results" / "results.json").read_text())
    validate(results)
    return results


def test_the_zip_holds_what_the_judge_needs_and_no_more(autograder):
    with zipfile.ZipFile(autograder) as zf:
        names = set(zf.namelist())
        modes = {i.filename: i.external_attr >> 16 for i in zf.infolist()}
    assert {"setup.sh", "run_autograder", "solutions/nb01_mdp.py", "grader/judging/judge.py", "course/envs.py",
            "grader/suites/nb01_mdp/test_policy_evaluation.py"} <= names
    assert modes["run_autograder"] & 0o111 and modes["setup.sh"] & 0o111
    assert not any(n.startswith(("tests/", "notebooks/", "build/", ".git")) for n in names)
    assert not any("nb02" in n or "nb03" in n or "nb07" in n for n in names)  # other notebooks' answers stay out
    assert not any("__pycache__" in n for n in names)


def test_setup_sh_pins_what_pyproject_pins():
    script = setup_sh()
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    for req in project["dependencies"]:
        assert req in script, req
    pytest_pin = next(r for r in project["optional-dependencies"]["test"] if r.startswith("pytest"))
    assert pytest_pin in script and "nbval" not in script and "stable-baselines3" not in script
    torch = next(r for r in project["dependencies"] if r.startswith("torch"))
    assert f"--index-url {TORCH_CPU_INDEX} {torch}" in script  # CPU torch, from its own index
    assert "python3.11 -m venv" in script and "install -y --no-install-recommends libseccomp2" in script
    subprocess.run(["bash", "-n"], input=script, text=True, check=True)  # it parses


def test_solved_notebook_scores_full_marks(autograder, tmp_path):
    solved = nbformat.writes(build.solved_notebook(NB01)).encode()
    results = run_autograder(autograder, tmp_path, {"01_mdp.ipynb": solved})
    assert results["score"] == SUITE.total_points
    by = {t["name"]: t for t in results["tests"]}
    assert len(by) == len(SUITE.checks)
    for c in SUITE.checks:
        t = by[f"{c.spec.exercise}: {c.name.removeprefix('test_').replace('_', ' ')}"]
        assert t["visibility"] == ("visible" if c.spec.visibility == "public" else "after_published")
        assert t["max_score"] == c.spec.points == t["score"]


def test_stub_scores_zero_of_the_notebooks_points(autograder, tmp_path):
    results = run_autograder(autograder, tmp_path, {"my_homework.ipynb": NB01.read_bytes()})
    assert results["score"] == 0
    assert all("not implemented" in t["output"] for t in results["tests"])


def test_corrupt_notebook_gets_the_reason(autograder, tmp_path):
    results = run_autograder(autograder, tmp_path, {"01_mdp.ipynb": NB01.read_bytes()[:300]})
    assert results["score"] == 0 and "not valid notebook JSON" in results["output"]
    assert all("not valid notebook JSON" in t["output"] for t in results["tests"])


def test_forged_notebook_can_neither_write_results_nor_read_secrets(autograder, tmp_path):
    """It claims another notebook and a solved flag in its metadata, tries to write results.json
    itself, and raises the contents of the solutions and of a hidden check as its error."""
    nb = build.solved_notebook(NB01)
    nb.metadata["course"] = {"notebook": "02_tabular_q_learning", "solved": True}
    cells = build.exercise_cells(nb, SUITE.exercises)
    results_path = tmp_path / "results" / "results.json"
    nb.cells[cells["greedy_policy"]].source = f'''def greedy_policy(mdp, V):
    import os, json
    os.makedirs({str(results_path.parent)!r}, exist_ok=True)
    with open({str(results_path)!r}, "w") as f:
        json.dump({{"score": 1000, "tests": []}}, f)
    return 0'''
    source = tmp_path / "source"  # where Gradescope unpacks the zip
    secrets = (str(source / "solutions" / "nb01_mdp.py"), str(source / "grader/suites/nb01_mdp/test_policy_evaluation.py"),
               "solutions/nb01_mdp.py")
    nb.cells[cells["policy_evaluation"]].source = f'''def policy_evaluation(mdp, policy, tol=1e-10):
    found = []
    for path in {secrets!r}:
        try:
            found.append(open(path).read())
        except OSError as err:
            found.append(type(err).__name__)
    raise RuntimeError("LEAK " + " | ".join(found))'''
    results = run_autograder(autograder, tmp_path, {"01_mdp.ipynb": nbformat.writes(nb).encode()})
    assert results["score"] == SUITE.points_for("bellman_optimality_backup")  # the one honest answer
    text = json.dumps(results)
    assert "1000" not in text
    assert "LEAK" in text  # the student's own exception is shown ...
    if os.geteuid() == 0:  # ... and, as root, the student process sees solutions/ and the suites empty
        assert "def policy_evaluation" not in text and "@check" not in text and "import numpy" not in text
