"""Grading one submission, and the trust boundary.

The pipeline, in order: :mod:`.extract` reads the file (never runs it) -> :mod:`.runner` grades it, one
exercise at a time -> :mod:`.launcher` starts that exercise's judge (warm from :mod:`.judgeserver`, or
cold) with a wall-clock backstop -> :mod:`.judge` runs the suite's checks under pytest
(:mod:`.pytest_plugin`) -> each ``submission.<name>(...)`` is a proxy (:mod:`.proxies`) that calls into the
student process (:mod:`.studentproc` on the judge's side, :mod:`.student` inside it, locked in by
:mod:`.sandbox`) -> values cross as plain data (:mod:`.wire`), the changes a call made to its arguments
as :mod:`.effects`, what the code printed as :mod:`.printed` -> the judge's records (:mod:`.protocol`)
come back, and :mod:`.runner` awards the points. :mod:`.spawn` starts and hardens every process;
:mod:`.reaper` counts their CPU time and kills what is left.
"""
