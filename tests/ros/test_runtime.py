"""run_node's bounded exit: a process whose shutdown hangs still ends, with its code."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_a_hanging_shutdown_ends_within_the_limit_with_the_exit_code() -> None:
    hang = ("from gear_whine_ros.ros.runtime import _exit_within; "
            "_exit_within(0.5, 'some_node', lambda: 3); import time; time.sleep(30)")
    start = time.monotonic()
    run = subprocess.run([sys.executable, "-c", hang], cwd=REPO, capture_output=True,
                         text=True, timeout=60, check=False)
    assert time.monotonic() - start < 10
    assert run.returncode == 3
    assert run.stderr.strip() == ("some_node: warning: shutting down took over 0.5 s; "
                                  "leaving anyway")


def test_a_cancelled_bound_leaves_the_process_alone() -> None:
    fine = ("from gear_whine_ros.ros.runtime import _exit_within; "
            "t = _exit_within(0.2, 'n', lambda: 3); t.cancel(); import time; time.sleep(0.5)")
    run = subprocess.run([sys.executable, "-c", fine], cwd=REPO, capture_output=True,
                         text=True, timeout=60, check=False)
    assert run.returncode == 0 and not run.stderr
