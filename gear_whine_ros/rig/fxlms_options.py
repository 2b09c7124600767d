"""Options of the FxLMS node beyond the controller's own (control.fxlms.FxlmsConfig):
which table, when it starts, what it reports, how it starts. ROS-free and validated
like the rig's parameters; the node declares them from this class."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from gear_whine_ros.core.options import check, spec


@dataclass(frozen=True)
class FxlmsNodeOptions:
    """How fxlms_node runs its controller."""

    secondary_path: str = spec("", "path", "secondary-path table CSV (empty: the shipped "
                                "one of the error signal and transport)", "chosen")
    weight_map: str = spec("", "path", "weight-map CSV learned per speed (gear-whine map "
                           "learn; control/weight_map.py), its weights added to the adapted "
                           "ones; empty: none", "chosen")
    control_start: float = spec(0.5, "s", "time of the stamps at which the controller "
                                 "switches on (before it: the rig runs uncontrolled, the "
                                 "baseline of the same run)", "chosen", low=0.0, high=1e6)
    observer: bool = spec(False, "-", "adapt on the predicted error (recorded error + the "
                          "table's response to the ripple): for a replayed bag whose plant "
                          "does not react", "chosen")
    weights_every: int = spec(10, "ticks", "publish /fxlms/weights every N ticks", "chosen",
                              low=1, high=1_000_000)
    autostart: bool = spec(False, "-", "configure and activate at start (a CAN drive "
                           "follows the managed-node states; gear-whine rig and the launch "
                           "file set it)", "chosen")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))
