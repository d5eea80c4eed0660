"""Hidden and public checks, one sub-package per notebook (see grader/registry.py)."""
