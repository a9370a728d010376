"""The test suite's own switch: a time budget for runs with a limit (CI's)."""

import subprocess
import sys
from pathlib import Path


def test_tests_past_the_time_budget_are_skipped_saying_why():
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                           "--time-budget", "0", "tests/test_aggregation.py::test_rules_table"],
                          capture_output=True, text=True, cwd=Path(__file__).resolve().parent.parent)
    assert proc.returncode == 0, proc.stdout[-2000:]
    assert "1 skipped" in proc.stdout and "--time-budget of 0 s is spent" in proc.stdout
