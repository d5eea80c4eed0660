"""Reference solutions, one module per notebook: ``solutions/nbNN_<name>.py``.

Each module lists its exercises in ``EXERCISES``. Every exercise is a
self-contained top-level function (it may use the module's imports, nothing
else of the module), because its source is copied verbatim into the solved
notebook and its docstring and signature become the student's stub.
"""
