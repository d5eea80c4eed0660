"""The benchmarks against Stable-Baselines3 need the `bench` extra; without it they say so."""

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is not None, reason="the bench extra is installed")
def test_without_the_extra_vs_sb3_names_it():
    proc = subprocess.run([sys.executable, str(BENCHMARKS / "vs_sb3.py"), "--help"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert "install the bench extra first" in proc.stderr and ".[bench]" in proc.stderr
