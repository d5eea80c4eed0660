"""Progress bars for every loop that runs longer than a few seconds.

A thin wrapper over ``tqdm.auto`` (a widget in JupyterLab, text elsewhere), so
that every loop in the course shows progress the same way, and so that tests
can turn the bars off with ``COURSE_PROGRESS=0``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import TypeVar

from tqdm.auto import tqdm

T = TypeVar("T")


def progress_enabled() -> bool:
    return os.environ.get("COURSE_PROGRESS", "1").strip().lower() not in ("0", "false", "no")


def progress(iterable: Iterable[T], desc: str = "", total: int | None = None, leave: bool = True) -> tqdm:
    """Iterate over ``iterable`` with a progress bar labelled ``desc``.

    Returns the bar itself (an iterable), so that loops can call ``set_postfix``.
    """
    return tqdm(iterable, desc=desc, total=total, leave=leave, disable=not progress_enabled(),
                mininterval=0.5)
