"""The bug cases (``buggy_nbNN.py``, gathered by ``test_buggy_answers.py``) are data that tests in
the sub-folders grade too (the busy-machine and similarity tests): this folder is put on the path
before any of them is collected, so ``from test_buggy_answers import CORRECT`` does not depend on
the order in which pytest reaches the files."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
