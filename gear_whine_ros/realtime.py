"""Real-time mode without ROS: the latest commands (zero-order hold) and timing statistics.

In real time the plant never waits: each tick it applies the latest command of every
source. A command older than the allowed age is stale: the torque ripple then fades
to zero over the fade time (a ripple computed for another phase of the mesh would
excite rather than cancel), the steady torque is held (the speed loop's last word is
the safest torque there is). Both are reported once, and again when fresh.

Timing of a tick, due one period T after the previous one was due: its *lateness*
(jitter) is start - due; it *misses its deadline* when it finishes after the next tick
is due (due + T), and the schedule then restarts from its finish (no burst of late
ticks to catch up: simulation time runs slower than the wall clock instead). The
command *age* is the current tick minus the tick a command answered, in ticks; the
*latency* is the wall time from publishing a tick's sensors to receiving its answer.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass

import numpy as np


@dataclass
class _Latest:
    required: bool
    value: float
    stamp: int | None = None  # ns of the tick the command answers
    stale: bool = False  # as last reported (a source is not reported before its first)
    fade: float = 1.0


class LatestCommands:
    """The latest command per source, aged against the tick being applied."""

    def __init__(self, required: dict[str, float], optional: tuple[str, ...],
                 max_age_ns: int, fade_ticks: int) -> None:
        if max_age_ns <= 0 or fade_ticks < 1:
            raise ValueError("max_age_ns must be > 0 and fade_ticks >= 1")
        self.sources = {n: _Latest(True, float(v)) for n, v in required.items()}
        self.sources.update({n: _Latest(False, 0.0) for n in optional})
        self.max_age_ns = max_age_ns
        self.fade_step = 1.0 / fade_ticks
        self.messages: list[str] = []
        self.invalid = 0

    def offer(self, name: str, stamp_ns: int, value: float) -> bool:
        """A command arrived; True if it is newer than the one held."""
        src = self.sources.get(name)
        if src is None or (src.stamp is not None and stamp_ns <= src.stamp):
            return False
        if not math.isfinite(value):
            self.invalid += 1
            if self.invalid == 1:
                self.messages.append(f"{name}: non-finite command ignored (reported once)")
            return False
        src.value, src.stamp = float(value), stamp_ns
        return True

    def apply(self, tick_ns: int) -> float:
        """The total command for the tick at `tick_ns`; marks and fades stale sources."""
        total = 0.0
        for name, src in self.sources.items():
            stale = src.stamp is None or tick_ns - src.stamp > self.max_age_ns
            if src.stamp is not None and stale != src.stale:
                self.messages.append(self._news(name, src, stale))
                src.stale = stale
            if src.required:
                total += src.value
                continue
            src.fade = max(src.fade - self.fade_step, 0.0) if stale else 1.0
            total += src.value * src.fade
        return total

    def _news(self, name: str, src: _Latest, stale: bool) -> str:
        if not stale:
            return f"{name}: commands fresh again"
        held = "holding it" if src.required else "its ripple fades to zero"
        return f"{name}: no command for {self.max_age_ns / 1e6:g} ms, {held}"

    def age_ticks(self, name: str, tick_ns: int, period_ns: int) -> float:
        """Age of the held command of `name` [ticks]; nan before the first."""
        stamp = self.sources[name].stamp
        return math.nan if stamp is None else (tick_ns - stamp) / period_ns

    def take_messages(self) -> list[str]:
        out, self.messages = self.messages, []
        return out


def _percentile(values: array, q: float) -> float:
    return float(np.percentile(np.frombuffer(values, dtype=np.float64), q)) if values else math.nan


class TimingStats:
    """Deadline misses, lateness, command age and latency of a real-time run."""

    def __init__(self, period: float) -> None:
        self.period = period
        self.lateness = array("d")  # [s] per tick
        self.work = array("d")  # [s] per tick: its own computing and publishing
        self.misses = 0
        self.ages = array("d")  # [ticks] per tick, the answer's age when applied
        self.latency = array("d")  # [s] per answer received

    def tick(self, due: float, start: float, finish: float, age: float) -> None:
        self.lateness.append(start - due)
        self.work.append(finish - start)
        if finish > due + self.period:
            self.misses += 1
        if math.isfinite(age):
            self.ages.append(age)

    def answer(self, latency: float) -> None:
        self.latency.append(latency)

    def window(self) -> dict[str, float]:
        """The summary of the ticks and answers since the previous call."""
        marks = getattr(self, "_marks", (0, 0, 0))
        part = TimingStats(self.period)
        part.lateness = self.lateness[marks[0]:]
        part.work = self.work[marks[0]:]
        part.ages = self.ages[marks[1]:]
        part.latency = self.latency[marks[2]:]
        self._marks = (len(self.lateness), len(self.ages), len(self.latency))
        return {**part.summary(), "deadline_misses": float(self.misses)}

    def summary(self) -> dict[str, float]:
        n = len(self.lateness)
        return {
            "ticks": float(n),
            "deadline_misses": float(self.misses),
            "miss_fraction": self.misses / n if n else math.nan,
            "jitter_p50_us": _percentile(self.lateness, 50) * 1e6,
            "jitter_p99_us": _percentile(self.lateness, 99) * 1e6,
            "jitter_max_us": (max(self.lateness) if n else math.nan) * 1e6,
            "tick_work_p50_us": _percentile(self.work, 50) * 1e6,
            "tick_work_p99_us": _percentile(self.work, 99) * 1e6,
            "command_age_p50_ticks": _percentile(self.ages, 50),
            "command_age_p99_ticks": _percentile(self.ages, 99),
            "latency_p50_us": _percentile(self.latency, 50) * 1e6,
            "latency_p99_us": _percentile(self.latency, 99) * 1e6,
        }


def format_timing(s: dict[str, float]) -> str:
    """The realtime summary the plant prints at shutdown."""
    return (f"realtime: {s['ticks']:.0f} ticks, {s['deadline_misses']:.0f} deadline misses "
            f"({100 * s['miss_fraction']:.3f} %), jitter p50/p99/max "
            f"{s['jitter_p50_us']:.0f}/{s['jitter_p99_us']:.0f}/{s['jitter_max_us']:.0f} us, "
            f"tick work p50/p99 {s['tick_work_p50_us']:.0f}/{s['tick_work_p99_us']:.0f} us, "
            f"command age p50/p99 {s['command_age_p50_ticks']:.1f}/"
            f"{s['command_age_p99_ticks']:.1f} ticks, sensor-to-command latency p50/p99 "
            f"{s['latency_p50_us']:.0f}/{s['latency_p99_us']:.0f} us")
