"""What a replay publishes and when, with `ros2 bag play` semantics (ROS-free).

Messages go out in log-time order; message i at wall time (t_i - t_first) / rate
after the start, t_first being the first message's time after the start offset.
`--start-offset S` skips the first S seconds of the bag, `--playback-duration S`
stops S seconds of bag time later, `--topics` keeps only the named topics and
`--remap OLD:=NEW` publishes a bag topic under another name. `/clock` carries the
bag time of the playback position (for `use_sim_time` nodes), at `clock_rate` Hz.
Unlike `ros2 bag play`, the run's settings (/rig/config, /fxlms/config: latched) are
left out unless `--topics` names them: the replaying graph's own nodes publish theirs,
and a second latched publisher would leave a recorder two settings of one topic.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from gear_whine_ros.bag.bag_reader import Bag
from gear_whine_ros.contract.run_config import CONFIG_TOPICS
from gear_whine_ros.core.errors import ParameterError

SETTINGS_TOPICS = frozenset(t.name for t in CONFIG_TOPICS)

_TOPIC = re.compile(r"^/?[A-Za-z_~{][A-Za-z0-9_/{}~]*$")


@dataclass(frozen=True)
class ReplayOptions:
    """Options of a replay (SI: seconds, Hz)."""

    rate: float = 1.0  # playback speed: 2 plays twice as fast
    loop: bool = False
    topics: tuple[str, ...] = ()  # () = every topic
    start_offset: float = 0.0  # [s] of bag time skipped at the start
    playback_duration: float = 0.0  # [s] of bag time played; 0 = to the end
    clock_rate: float = 0.0  # [Hz] of /clock; 0 = no /clock
    remap: tuple[str, ...] = ()  # "OLD:=NEW"

    def __post_init__(self) -> None:
        for name, low, strict in (("rate", 0.0, True), ("start_offset", 0.0, False),
                                  ("playback_duration", 0.0, False), ("clock_rate", 0.0, False)):
            value = getattr(self, name)
            if not (isinstance(value, float | int) and math.isfinite(value)
                    and (value > low if strict else value >= low)):
                relation = ">" if strict else ">="
                raise ParameterError(f"replay parameter '{name}' = {value!r} must be a finite "
                                     f"number {relation} {low:g}")
        if self.clock_rate > 10_000:
            raise ParameterError(f"replay parameter 'clock_rate' = {self.clock_rate:g} Hz is "
                                 "above 10000 Hz")
        self.remapping()  # validates

    def remapping(self) -> dict[str, str]:
        """OLD -> NEW topic names of `remap`."""
        out = {}
        for rule in self.remap:
            old, sep, new = rule.partition(":=")
            if not sep or not _TOPIC.match(old) or not _TOPIC.match(new):
                raise ParameterError(f"replay remap {rule!r} is not OLD:=NEW with two topic names")
            out[old] = new
        return out


@dataclass(frozen=True)
class ReplayPlan:
    """The messages to publish (indices into the bag) and their wall offsets [s]."""

    bag: Bag
    options: ReplayOptions
    indices: np.ndarray  # into bag.data / bag.time_ns, in publishing order
    offsets: np.ndarray  # [s] of wall time after the start of one pass
    topics: dict[str, str]  # bag topic -> published topic name
    first_time_ns: int  # bag time of the start of a pass

    @property
    def duration(self) -> float:
        """[s] of wall time of one pass (bag duration / rate)."""
        return float(self.offsets[-1]) if len(self.offsets) else 0.0

    def clock_ns(self, elapsed: float) -> int:
        """Bag time [ns] at `elapsed` wall seconds into a pass."""
        return self.first_time_ns + round(elapsed * self.options.rate * 1e9)


def plan(bag: Bag, options: ReplayOptions) -> ReplayPlan:
    """The replay of `bag` with `options`; a topic not in the bag is a ParameterError."""
    unknown = sorted(set(options.topics) - set(bag.topics))
    if unknown:
        raise ParameterError(f"topic(s) {', '.join(unknown)} not in the bag "
                             f"(it has {', '.join(sorted(bag.topics)) or 'none'})")
    remap = options.remapping()
    not_there = sorted(set(remap) - set(bag.topics))
    if not_there:
        raise ParameterError(f"remap of {', '.join(not_there)}: not a topic of the bag")
    chosen = list(options.topics or [t for t in bag.topics if t not in SETTINGS_TOPICS])
    keep = np.isin(bag.topic_of, [bag.topic_names.index(t) for t in chosen])
    if len(bag.time_ns):
        start = int(bag.time_ns[0]) + round(options.start_offset * 1e9)
        keep &= bag.time_ns >= start
        if options.playback_duration > 0:
            keep &= bag.time_ns <= start + round(options.playback_duration * 1e9)
    indices = np.flatnonzero(keep)
    if not len(indices):
        raise ParameterError("nothing to replay: the bag holds no message of the chosen topics "
                             "in the chosen time range")
    start = int(bag.time_ns[indices[0]])
    offsets = (bag.time_ns[indices] - start) / 1e9 / options.rate
    return ReplayPlan(bag, options, indices, offsets,
                      {t: remap.get(t, t) for t in chosen}, start)
