"""Hidden and public checks, one sub-package per notebook (see grader/authoring/registry.py)."""
