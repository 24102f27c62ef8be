"""The GIL check of gil_check.py passes for a call that releases the GIL and fails for one that
keeps it (in a child process: the failure ends the process)."""

import subprocess
import sys
import time
from pathlib import Path


HERE = Path(__file__).resolve().parent


def test_a_call_that_releases_the_gil_passes(assert_releases_the_gil):
    assert_releases_the_gil(lambda: time.sleep(0.0001))  # sleeping gives the GIL up


def test_a_call_that_keeps_the_gil_is_caught_by_the_watchdog():
    # sum() over a range runs in C and never gives the GIL up. The check cannot pass however long
    # it waits: the watchdog ends the child with the threads' stacks and a non-zero status.
    script = ("from gil_check import assert_releases_the_gil\n"
              "assert_releases_the_gil(lambda: sum(range(100000)), watchdog_seconds=2)\n"
              "print('passed')\n")
    child = subprocess.run([sys.executable, "-c", script], cwd=HERE, capture_output=True,
                           text=True, timeout=600)
    assert child.returncode != 0
    assert "passed" not in child.stdout
    assert "Timeout" in child.stderr and "assert_releases_the_gil" in child.stderr, child.stderr
