"""The real-time path's process set-up, each case in a child process of its own (the
scheduling policy and the memory lock would stay with this one): as root every thread
SCHED_FIFO, pinned as asked, memory locked; as a user without rtprio or memlock limits
(setpriv to nobody) the one line per refusal naming the limit, and the process runs on."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gear_whine_ros.core.realtime_setup import ALL_BUT_HIGHEST, HIGHEST, NOT_PINNED, cpus_for

REPO = Path(__file__).resolve().parents[2]
ROOT = os.geteuid() == 0
# The module under test, run from its source: a child as another user may not read the
# checkout (a fresh clone in a private temporary directory); it imports the stdlib only.
SETUP = (REPO / "gear_whine_ros" / "core" / "realtime_setup.py").read_text()
CHILD = SETUP + textwrap.dedent("""
    import json, os, sys, threading
    priority, cpu, alone = (int(a) for a in sys.argv[1:4])
    idle = threading.Thread(target=threading.Event().wait, daemon=True)
    idle.start()  # a second thread, as DDS's
    if alone:
        said = [realtime_thread(priority)]
    else:
        said = realtime_process(priority, cpu)
    tasks = sorted(int(t) for t in os.listdir("/proc/self/task"))
    locked = [l for l in open("/proc/self/status") if l.startswith("VmLck")][0].split()[1]
    print(json.dumps({"said": said, "fifo": [os.sched_getscheduler(t) == os.SCHED_FIFO
                                             for t in tasks],
                      "cpus": [sorted(os.sched_getaffinity(t)) for t in tasks],
                      "locked_kib": int(locked)}))
""")


def _child(priority: int, cpu: int, alone: bool = False, user: str | None = None) -> dict:
    cmd = [sys.executable, "-c", CHILD, str(priority), str(cpu), str(int(alone))]
    if user is not None:
        cmd = ["setpriv", f"--reuid={user}", "--regid=nogroup", "--clear-groups", *cmd]
    env = {**os.environ, "USER": "root"}  # as setpriv leaves it: the line names the uid's
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=60, env=env,
                         cwd="/", check=False)
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout)


def test_the_cpu_codes() -> None:
    allowed = sorted(os.sched_getaffinity(0))
    if len(allowed) < 2:
        assert cpus_for(HIGHEST) is None and cpus_for(ALL_BUT_HIGHEST) is None
        return
    assert cpus_for(HIGHEST) == {allowed[-1]}
    assert cpus_for(ALL_BUT_HIGHEST) == set(allowed[:-1])  # the plant's CPU left to it
    assert cpus_for(NOT_PINNED) is None and cpus_for(allowed[0]) == {allowed[0]}


@pytest.mark.skipif(not ROOT, reason="SCHED_FIFO and mlockall are granted to root here")
def test_as_root_every_thread_is_fifo_pinned_and_the_memory_locked() -> None:
    got = _child(30, ALL_BUT_HIGHEST)
    assert got["said"] == [] and all(got["fifo"]) and len(got["fifo"]) >= 2
    assert all(set(c) == (cpus_for(ALL_BUT_HIGHEST) or set(os.sched_getaffinity(0)))
               for c in got["cpus"])
    assert got["locked_kib"] > 0
    alone = _child(30, NOT_PINNED, alone=True)  # a frame thread: itself only
    assert alone["said"] == [None] and alone["fifo"].count(True) == 1


@pytest.mark.skipif(not ROOT, reason="needs root to run a child as another user")
def test_without_limits_each_refusal_is_one_line_naming_it() -> None:
    got = _child(30, NOT_PINNED, user="nobody")
    print("\n" + "\n".join(got["said"]))
    assert len(got["said"]) == 2 and not any(got["fifo"]) and got["locked_kib"] == 0
    priority, memory = got["said"]
    assert priority.startswith("no real-time priority (SCHED_FIFO 30: Operation not "
                               "permitted): the rtprio limit is 0 (ulimit -r)")
    assert "/etc/security/limits.conf line 'nobody - rtprio 99'" in priority
    assert memory.startswith("memory not locked: the memlock limit is")
    assert "(ulimit -l)" in memory and "'nobody - memlock unlimited'" in memory
    assert all("\n" not in line for line in got["said"])


@pytest.mark.skipif(not ROOT, reason="needs root to run a child as another user")
def test_a_uid_without_a_name_is_named_as_a_uid_range() -> None:
    got = _child(30, NOT_PINNED, user="54321")  # no account has it here
    assert "limits.conf line '54321:54321 - rtprio 99'" in got["said"][0]
