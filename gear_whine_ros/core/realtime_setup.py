"""The machine's help for a node on the real-time path (no ROS): SCHED_FIFO, its CPUs,
memory locked, no garbage collection while it runs.

Where each goes, and why (docs/graph.md, timing modes):

* Priorities: the plant above the controllers (it paces the rig: a late block is a
  deadline missed), the controllers above everything else on the machine (a late
  answer is a stale command: the ripple fades), the recorder at normal priority (it is
  buffered: the plant waits for it only within its window). A drive sink's frame thread
  sits between the plant and the controllers (a real drive's watches count its frames).
* Every thread of the process gets the priority, DDS's receive and event threads
  included: they take the same locks as a publish and deliver the commands, and one of
  them preempted by another process would hold the loop up (a priority inversion).
* CPUs: the plant on the highest CPU it may use, the controllers on the others, so that
  no controller thread waits behind the plant's; on one CPU nobody is pinned.
* Memory locked (mlockall, current and future pages): a page fault on the path costs
  milliseconds. Garbage collection frozen and off: a collection pauses for
  milliseconds; the nodes allocate little and free it by reference counting.

What cannot be done (a user without rtprio or memlock limits, another OS) is said in
one line each, naming the limit that would allow it, and the node runs on without it.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import pwd
import resource
from collections.abc import Iterator

HIGHEST, NOT_PINNED, ALL_BUT_HIGHEST = -1, -2, -3  # `cpu` codes
MCL_CURRENT, MCL_FUTURE = 1, 2  # <sys/mman.h>


def _threads() -> list[int]:
    """The ids of this process's threads (Linux), else just the calling one."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


def cpus_for(cpu: int) -> set[int] | None:
    """The CPUs a code or a CPU number means here (None: not pinned)."""
    allowed = sorted(os.sched_getaffinity(0))
    if cpu == NOT_PINNED or len(allowed) < 2:
        return None
    if cpu == HIGHEST:
        return {allowed[-1]}
    if cpu == ALL_BUT_HIGHEST:
        return set(allowed[:-1])
    return {cpu}


def limit_text(which: int, unit: int = 1, name: str = "") -> str:
    """A resource limit's soft value as `ulimit` says it ('unlimited'), in `unit`s."""
    try:
        soft, _ = resource.getrlimit(which)
    except (AttributeError, OSError, ValueError):
        return "?"
    return "unlimited" if soft == resource.RLIM_INFINITY else f"{soft // unit}{name}"


def rtprio_text() -> str:
    return limit_text(resource.RLIMIT_RTPRIO)


def memlock_text() -> str:
    return limit_text(resource.RLIMIT_MEMLOCK, 1024, " KiB")


def may_lock_memory() -> bool:
    """Nothing limits mlockall here (root, or an unlimited memlock limit): with
    MCL_FUTURE a limit the process outgrows later would make an allocation fail."""
    return os.geteuid() == 0 or memlock_text() == "unlimited"


def libc() -> ctypes.CDLL:
    """The C library, its errno kept (OSError where there is none to load)."""
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def limits_user() -> str:
    """This process's user as a limits.conf line names it: the account's name, or a uid
    range `uid:uid` where the uid has none (pam_limits(8) takes both). From the real
    uid, not $USER, which setpriv, su or a service manager may leave as another user's."""
    uid = os.getuid()
    try:
        return pwd.getpwuid(uid).pw_name
    except KeyError:
        return f"{uid}:{uid}"


def priority_refused(priority: int, exc: BaseException) -> str:
    """One line: SCHED_FIFO refused, the limit that says so and what would allow it."""
    user = limits_user()
    return (f"no real-time priority (SCHED_FIFO {priority}: {exc.strerror or exc}): the "
            f"rtprio limit is {rtprio_text()} (ulimit -r); allow it with root, "
            f"CAP_SYS_NICE, or the /etc/security/limits.conf line '{user} - rtprio 99'; "
            "running at normal priority")


def lock_memory() -> str | None:
    """mlockall(MCL_CURRENT | MCL_FUTURE); None, or one line saying why not. Only where
    nothing limits it (may_lock_memory)."""
    user = limits_user()
    if not may_lock_memory():
        return (f"memory not locked: the memlock limit is {memlock_text()} (ulimit -l), "
                "which the process would outgrow; allow it with root, or the "
                f"/etc/security/limits.conf line '{user} - memlock unlimited'")
    try:
        if libc().mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            return None
        err = ctypes.get_errno()
    except (OSError, AttributeError) as exc:
        return f"memory not locked ({exc})"
    return f"memory not locked (mlockall: {os.strerror(err)})"


def realtime_process(priority: int, cpu: int, lock: bool = True) -> list[str]:
    """SCHED_FIFO at `priority` (0: no change) for every thread of the process, pinned
    to `cpu` (a CPU, or HIGHEST, ALL_BUT_HIGHEST, NOT_PINNED), memory locked (`lock`).
    What could not be done, one line each (module doc)."""
    said = []
    threads = _threads()
    try:
        target = cpus_for(cpu)
        allowed = set(os.sched_getaffinity(0))
        if target is not None and not target <= allowed:
            said.append(f"no CPU affinity: CPU {sorted(target - allowed)} is not one of "
                        f"{sorted(allowed)}")
        elif target is not None:
            for tid in threads:
                os.sched_setaffinity(tid, target)
    except (AttributeError, OSError) as exc:
        said.append(f"no CPU affinity ({exc})")
    if priority:
        try:
            for tid in threads:
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except (AttributeError, OSError) as exc:
            said.append(priority_refused(priority, exc))
    if lock and (why := lock_memory()) is not None:
        said.append(why)
    return said


def realtime_thread(priority: int) -> str | None:
    """SCHED_FIFO at `priority` for the calling thread alone (0: no change); None, or
    one line saying why not."""
    if not priority:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (AttributeError, OSError) as exc:
        return priority_refused(priority, exc)
    return None


def describe(priority: int) -> str:
    """What the process has after realtime_process granted all, in words (the log's
    line): its priority and the CPUs it now runs on."""
    cpus = ", ".join(map(str, sorted(os.sched_getaffinity(0))))
    return f"SCHED_FIFO {priority} on CPU {cpus}, memory locked, garbage collection frozen"


def realtime_node(priority: int, cpu: int) -> list[str]:
    """A controller node's whole life on the real-time path: realtime_process, then the
    objects of its start-up frozen and the collector off for good (what it allocates
    after is freed by reference counting). What could not be done, one line each."""
    said = realtime_process(priority, cpu)
    gc.collect()
    gc.freeze()
    gc.disable()
    return said


@contextlib.contextmanager
def no_garbage_collection() -> Iterator[None]:
    """The objects so far frozen and the collector off: a collection pauses for
    milliseconds, longer than a block. The loop allocates little; it runs again after."""
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()
