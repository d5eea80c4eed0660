"""Reference components for the deep RL course.

The notebooks import scaffolding from here: environments, tabular MDPs,
training loops, plots and progress bars. Nothing in this package answers an
exercise: every loop takes the student's functions as arguments (its "holes"),
and the reference answers live in ``solutions/``.
"""

from course.config import budget, fast_mode

__all__ = ["budget", "fast_mode"]
