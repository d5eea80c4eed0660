"""The course's auto-grader: hidden checks judged outside the student's process, and in-notebook self-checks.

``from grader import check`` in a notebook; ``grader check`` on the command line.
"""

from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent  # the course's checkout: course/, solutions/, notebooks/


def check(exercise: str, namespace: dict | None = None):
    """Run the public checks of one exercise in the notebook (see grader/authoring/notebook.py)."""
    from grader.authoring.notebook import check as _check

    return _check(exercise, namespace)


__all__ = ["REPO_ROOT", "check"]
