"""A controller node on the real-time path as a user without rtprio or memlock limits
(setpriv to nobody): it starts, says once per refusal in one line what was not permitted
and which limit would allow it, and runs on (its block answered)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from gear_whine_ros.rig.realtime_options import RealtimeOptions
from tests.ros.controller_child import CONTROLLER
from tests.support import ROS_DOMAINS, node_env

DOMAIN_ID = ROS_DOMAINS.new()


def _as_nobody(*args: str) -> subprocess.CompletedProcess:
    # The interpreter is started with this one's environment: the ROS wheels' bootstrap
    # has set it up already (it would re-execute the interpreter otherwise).
    env = {**node_env(DOMAIN_ID), "HOME": "/tmp"}
    return subprocess.run(["setpriv", "--reuid=nobody", "--regid=nogroup", "--clear-groups",
                           sys.executable, *args], env=env, cwd="/", capture_output=True,
                          text=True, timeout=120, check=False)


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to become nobody")
def test_a_controller_as_nobody_says_each_refusal_once_and_runs() -> None:
    probe = _as_nobody("-c", "import gear_whine_ros.pid_node")
    if probe.returncode != 0:  # it imports as root: nobody may not read the files
        last = (probe.stderr.strip().splitlines() or ["?"])[-1]
        pytest.skip(f"nobody cannot import the package from this checkout and venv (a "
                    f"private directory?): {last}")
    # pid_node with `realtime` at its default priority and CPUs; its reader best effort,
    # the real-time path's reader even without the priority.
    options = RealtimeOptions()
    run = _as_nobody("-c", CONTROLLER, "pid_node", "true", str(options.realtime_priority),
                     str(options.realtime_cpu))
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["BEST_EFFORT", "2"]
    warnings = [line for line in run.stderr.splitlines() if "[pid_node]" in line]
    assert len(warnings) == 2, run.stderr
    priority, memory = warnings
    assert "no real-time priority (SCHED_FIFO 40: Operation not permitted): the rtprio " \
           "limit is 0 (ulimit -r)" in priority
    assert "'nobody - rtprio 99'; running at normal priority" in priority
    assert "memory not locked: the memlock limit is" in memory
    assert "'nobody - memlock unlimited'" in memory
