"""What tests that start nodes share: their own ROS domains, the nodes' environment and
a bounded wait (tests/conftest.py offers them as fixtures)."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# Domains handed out by `DomainAllocator`: each once per session. Fast DDS takes 0-232;
# 0 is every ROS install's default and the benchmarks take 190-232. A domain a killed
# process was on keeps its participant for the lease time, so none is reused.
FIRST_DOMAIN, LAST_DOMAIN = 1, 189


class DomainAllocator:
    """A fresh ROS domain for each call, distinct for the whole test session."""

    def __init__(self, first: int = FIRST_DOMAIN, last: int = LAST_DOMAIN) -> None:
        self.next, self.last = first, last

    def new(self) -> int:
        if self.next > self.last:
            raise RuntimeError(f"more than {self.last} ROS domains used in one session")
        domain, self.next = self.next, self.next + 1
        return domain


def _session_allocator() -> DomainAllocator:
    """The session's allocator; under pytest-xdist each worker gets a range of its own
    (gw0, gw1, ...), so tests running side by side never share a domain."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    if not worker.startswith("gw") or workers <= 1:
        return DomainAllocator()
    size = (LAST_DOMAIN - FIRST_DOMAIN + 1) // workers
    first = FIRST_DOMAIN + int(worker[2:]) * size
    return DomainAllocator(first, first + size - 1)


ROS_DOMAINS = _session_allocator()  # the session's: test modules take theirs as they load


def node_env(domain: int) -> dict[str, str]:
    """The environment of a node process on `domain`: this checkout importable,
    discovery on this machine only."""
    return {**os.environ, "ROS_DOMAIN_ID": str(domain), "PYTHONPATH": str(REPO),
            "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}


def wait_until(done: Callable[[], bool], timeout: float, what: str,
               poll: float = 0.01, step: Callable[[], object] | None = None) -> None:
    """Poll done() until it holds, at most `timeout` s; an AssertionError naming `what`
    if it never does. `step`: called between polls instead of sleeping (spin a node)."""
    deadline = time.monotonic() + timeout
    while not done():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} (waited {timeout:g} s)")
        if step is None:
            time.sleep(poll)
        else:
            step()
