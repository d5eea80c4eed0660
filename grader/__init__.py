"""The course's auto-grader: hidden checks judged outside the student's process, and in-notebook self-checks.

Three things are called "check":

* a *check* is one test function of a suite (``grader/suites/nbNN_*/test_*.py``), declared with the
  ``@check(points=..., visibility=...)`` decorator of :mod:`grader.checks` (the suites' API);
* ``check("name")`` in a notebook (``from grader import check``) runs the public checks of one
  exercise in the student's own kernel (:mod:`grader.authoring.notebook`);
* ``grader check FILES`` on the command line grades submissions (:mod:`grader.cli`).

The package: :mod:`grader.judging` grades one submission (extract it, one judge per exercise behind
the trust boundary, points), :mod:`grader.cohort` grades and reports on many, :mod:`grader.authoring`
builds what students get (stubs, solved notebooks, the bundle) and reads the suites' catalogue;
:mod:`grader.checks` and :mod:`grader.testnets` are what the suites import; the command line and the
set-up doctor are :mod:`grader.cli` and :mod:`grader.doctor`.
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent  # the course's checkout: course/, solutions/, notebooks/


def check(exercise: str, namespace: dict | None = None):
    """Run the public checks of one exercise in the notebook (see grader/authoring/notebook.py)."""
    from grader.authoring.notebook import check as _check

    return _check(exercise, namespace)


__all__ = ["REPO_ROOT", "check"]
