"""The FxLMS node's and the recorder's own options: defaults valid, each bound refused
with the parameter's name and range."""

from __future__ import annotations

import pytest

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.rig.fxlms_options import FxlmsNodeOptions
from gear_whine_ros.rig.recorder_options import RecorderOptions


def test_the_defaults_are_the_documented_ones() -> None:
    fxlms = FxlmsNodeOptions()
    assert (fxlms.secondary_path, fxlms.control_start, fxlms.observer, fxlms.weights_every,
            fxlms.autostart) == ("", 0.5, False, 10, False)
    recorder = RecorderOptions(output="bag")
    assert (recorder.chunk_period, recorder.sensor_rate, recorder.fxlms) == (1.0, 1e4, True)


@pytest.mark.parametrize("field, value, needle", [
    ("control_start", -0.1, "'control_start' = -0.1 is outside the allowed range [0, 1e+06] s"),
    ("control_start", float("nan"), "'control_start' = nan"),
    ("weights_every", 0, "'weights_every' = 0 is outside the allowed range [1, 1e+06] ticks"),
])
def test_fxlms_node_options_out_of_range(field: str, value: float, needle: str) -> None:
    with pytest.raises(ParameterError, match=needle.replace("[", r"\[").replace("(", r"\(")
                       .replace("+", r"\+")):
        FxlmsNodeOptions(**{field: value})


def test_the_recorder_needs_a_bag_and_a_positive_chunk_period() -> None:
    with pytest.raises(ParameterError, match="'output' must name the bag directory"):
        RecorderOptions()
    with pytest.raises(ParameterError, match=r"'chunk_period' = 0.0 is outside the allowed "
                                             r"range \(0, 3600\] s"):
        RecorderOptions(output="bag", chunk_period=0.0)
    with pytest.raises(ParameterError, match="'sensor_rate'"):
        RecorderOptions(output="bag", sensor_rate=-1.0)
