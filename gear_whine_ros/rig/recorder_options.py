"""Options of the recorder node: where the bag goes, how often a chunk is closed, what
it waits for. ROS-free and validated like the rig's parameters; the node declares them
from this class."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.options import check, spec
from gear_whine_ros.physics.parameters import RigParameters


@dataclass(frozen=True)
class RecorderOptions:
    """How recorder_node records."""

    output: str = spec("", "path", "bag directory to create (must not exist)", "chosen")
    chunk_period: float = spec(1.0, "s", "longest time between closed MCAP chunks: what a "
                               "killed recorder can lose", "chosen", low=0.0, low_open=True,
                               high=3600.0)
    sensor_rate: float = spec(RigParameters().sensor_rate, "Hz", "the rig's sensor rate: "
                              "the ticks whose weights are recorded", "the rig's parameter",
                              low=0.0, low_open=True, high=1e6)
    fxlms: bool = spec(True, "-", "an FxLMS node sends weights: announce /recorder/progress "
                       "(the plant waits for it) only once their publisher is matched",
                       "chosen")

    def __post_init__(self) -> None:
        if not self.output:
            raise ParameterError("parameter 'output' must name the bag directory to create")
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))
