"""Shared test settings: no progress bars, a non-interactive matplotlib."""

import os

os.environ.setdefault("COURSE_PROGRESS", "0")
os.environ.setdefault("MPLBACKEND", "Agg")
