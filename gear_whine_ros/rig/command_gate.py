"""Which commands the plant has for the current tick, and what it applies (no ROS).

In lock-step the plant advances one sensor period only once every required controller
has answered the current tick (a command stamped with the tick's time). The gate keeps
the latest usable value of each command source and says who is still silent:

* a *required* source (the PID's steady torque) must answer every tick; the node
  turns a wait beyond its timeout into a clear error naming the silent source;
* an *optional* source (the FxLMS's torque ripple) that stays silent beyond its
  timeout is dropped: the plant goes on without it, its value fades to zero over
  `fade_ticks` ticks (no torque step), and the gate reports the drop once. A source
  that speaks again is taken back.

A command that is not finite (NaN/inf) counts as an answer but keeps the source's last
good value: no NaN reaches the drive torque. Commands stamped for another tick are
ignored (late answers to earlier ticks, early ones to later ticks). A command may also
be an object (the motor's harmonic coefficients, checked when its message was read):
`held` and `gain` give it and its fade, `total` sums the numbers only.

In block transport a gate tick is a block (its last sample's stamp).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


def usable(value: Any) -> bool:
    """A number must be finite; an object command was checked when it was read."""
    return math.isfinite(value) if isinstance(value, float | int) else value is not None


@dataclass
class _Source:
    required: bool
    value: Any = 0.0
    answered: bool = False
    dropped: bool = False
    fade: float = 1.0  # 1: full value, falls to 0 while dropped
    invalid: int = 0  # non-finite commands seen


class CommandGate:
    """Commands per tick from named sources (e.g. topic names)."""

    def __init__(self, required: tuple[str, ...], optional: tuple[str, ...] = (),
                 fade_ticks: float = 100) -> None:
        if not fade_ticks >= 1:
            raise ValueError("fade_ticks must be >= 1")
        self.sources = {name: _Source(True) for name in required}
        self.sources.update({name: _Source(False) for name in optional})
        self.fade_step = 1.0 / fade_ticks
        self.tick_ns: int | None = None
        self.messages: list[str] = []  # what the gate has to say (the node logs them once)

    def start_tick(self, tick_ns: int) -> None:
        """A new tick: nobody has answered it yet; dropped sources fade further."""
        self.tick_ns = tick_ns
        for src in self.sources.values():
            src.answered = False
            if src.dropped:
                src.fade = max(src.fade - self.fade_step, 0.0)

    def offer(self, name: str, stamp_ns: int, value: Any) -> bool:
        """A command from a source; True if it answers the current tick."""
        src = self.sources.get(name)
        if src is None or stamp_ns != self.tick_ns:
            return False
        src.answered = True
        if usable(value):
            src.value = value
        else:
            src.invalid += 1
            if src.invalid == 1:
                self.messages.append(f"{name}: non-finite command ignored, holding the last "
                                     "(reported once)")
        if src.dropped:
            src.dropped = False
            src.fade = 1.0
            self.messages.append(f"{name}: answering again, taken back")
        return True

    def waiting_for(self) -> list[str]:
        """Sources that have not answered the current tick and still count."""
        return [n for n, s in self.sources.items() if not s.answered and not s.dropped]

    def ready(self) -> bool:
        return not self.waiting_for()

    def time_out(self) -> list[str]:
        """The wait for this tick timed out: drop silent optional sources.

        Returns the silent *required* sources (the node reports them as an error).
        """
        silent = self.waiting_for()
        for name in silent:
            src = self.sources[name]
            if not src.required:
                src.dropped = True
                self.messages.append(f"{name}: silent beyond the timeout, going on without it "
                                     "(its command fades to zero)")
        return [n for n in silent if self.sources[n].required]

    def held(self, name: str) -> Any:
        """The latest usable command of a source."""
        return self.sources[name].value

    def gain(self, name: str) -> float:
        """The fade of a source this tick: 1, falling to 0 while it is dropped."""
        src = self.sources[name]
        return src.fade if src.dropped else 1.0

    def fading(self, name: str) -> bool:
        """The source is dropped: its value fades further every tick."""
        return self.sources[name].dropped

    def value(self, name: str) -> float:
        """The value to apply for a numeric source this tick (faded if dropped)."""
        return self.sources[name].value * self.gain(name)

    def total(self) -> float:
        """The sum of the numeric sources: e.g. M_d = T_s + y (eq. 21)."""
        return sum(self.value(n) for n, s in self.sources.items()
                   if isinstance(s.value, float | int))

    def take_messages(self) -> list[str]:
        out, self.messages = self.messages, []
        return out
