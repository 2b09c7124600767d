"""A small progress bar for long runs, on stderr, shown only on a terminal after a few seconds."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Call :meth:`update` often; it redraws at most a few times per second."""

    def __init__(self, total: float, label: str = "", delay: float = 2.0,
                 stream: TextIO | None = None) -> None:
        self.total = total
        self.label = label
        self.delay = delay
        self.stream = stream if stream is not None else sys.stderr
        self.start = time.perf_counter()
        self._last = 0.0
        self._shown = False
        self.enabled = bool(getattr(self.stream, "isatty", lambda: False)())

    def update(self, done: float) -> None:
        now = time.perf_counter()
        elapsed = now - self.start
        if not self.enabled or elapsed < self.delay or now - self._last < 0.2:
            return
        self._last = now
        self._shown = True
        fraction = min(max(done / self.total, 0.0), 1.0) if self.total > 0 else 1.0
        width = 30
        filled = round(width * fraction)
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (width - filled)}] {100 * fraction:5.1f} % "
            f"{done:.2f}/{self.total:.2f} s  {rate:.1f}x real time  eta {eta:.0f} s "
        )
        self.stream.flush()

    def close(self) -> None:
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
