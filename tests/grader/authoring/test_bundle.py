"""The student bundle carries neither the solutions nor the hidden checks, and
its public checks still run."""

import subprocess
import sys

from grader.authoring.bundle import write_bundle
from grader.authoring.registry import load_suite, suite_keys


def test_bundle_has_no_solutions_and_no_hidden_checks(tmp_path):
    out = write_bundle(tmp_path / "bundle")
    assert not (out / "solutions").exists() and not (out / "tests").exists()
    text = "\n".join(p.read_text() for p in (out / "grader" / "suites").rglob("*.py"))
    for key in suite_keys():
        for c in load_suite(key).checks:
            assert (f"def {c.name}(" in text) == (c.spec.visibility == "public") or \
                any(o.name == c.name and o.spec.visibility == "public" for o in load_suite(key).checks), c.name
        for c in load_suite(key).checks:
            if c.spec.visibility == "hidden":
                assert c.spec.message not in text


def test_public_checks_run_from_the_bundle_without_solutions(tmp_path):
    out = write_bundle(tmp_path / "bundle")
    code = f"""
import sys
sys.path.insert(0, {str(out)!r})
from pathlib import Path
import importlib.util
spec = importlib.util.spec_from_file_location("answers", {str(tmp_path / "answers.py")!r})
answers = importlib.util.module_from_spec(spec); spec.loader.exec_module(answers)
sys.modules["solutions"] = None          # the bundle must not need them
import grader, grader.authoring.registry
assert Path(grader.__file__).is_relative_to({str(out)!r})
from grader import check
for name in ("policy_evaluation", "bellman_optimality_backup", "greedy_policy"):
    report = check(name, vars(answers))
    assert report.ok, report
    print(report)
"""
    import solutions.nb01_mdp as s
    (tmp_path / "answers.py").write_text(open(s.__file__).read())
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "public checks passed" in proc.stdout


def test_bundle_readme_is_for_students(tmp_path):
    out = write_bundle(tmp_path / "bundle")
    readme = (out / "README.md").read_text()
    for needed in ("./dev lab", 'check("policy_evaluation")', "Handing in", "grader doctor"):
        assert needed in readme, needed
    # nothing that needs what the bundle leaves out, nothing for instructors
    for absent in ("grader solve", "solutions/", "./dev test", "For instructors", "--gradebook", "{notebooks}"):
        assert absent not in readme, absent
    for nb in (out / "notebooks").glob("*.ipynb"):  # the table names every notebook shipped
        assert f"| {nb.stem[:2]} |" in readme, nb.stem
    assert (out / "pyproject.toml").is_file() and (out / "grader" / "fingerprints.json").is_file()
