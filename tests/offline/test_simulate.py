"""The offline runner: streaming and kept runs agree; loads the PID cannot hold are refused."""

from __future__ import annotations

import pytest

from gear_whine_ros.control.pid import PidGains
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.offline.simulate import BATCH_TICKS, format_summary, simulate
from gear_whine_ros.physics.parameters import RigParameters


def test_streaming_run_has_the_same_summary_as_a_kept_run() -> None:
    duration = 2.5 * BATCH_TICKS / 10_000.0  # several batches
    kept = simulate(RigParameters(), duration, progress=False)
    streamed = simulate(RigParameters(), duration, progress=False, keep_rows=False)
    assert streamed.rows is None
    assert streamed.figures == kept.figures
    assert kept.figures["mesh_frequency_hz"] == pytest.approx(200.0, rel=1e-3)
    assert kept.figures["normal_force_mean_n"] == pytest.approx(443.4, rel=0.01)


def test_load_beyond_the_pid_limits_is_refused() -> None:
    with pytest.raises(ParameterError, match=r"'load_torque' = 80 N m needs .* output limits"):
        simulate(RigParameters(load_torque=80.0), 0.01, progress=False)
    with pytest.raises(ParameterError, match="output limits"):
        simulate(RigParameters(), 0.01, PidGains(output_max=20.0), progress=False)


def test_summary_warns_when_the_speed_is_not_reached() -> None:
    result = simulate(RigParameters(start="rest"), 0.05, progress=False)
    text = format_summary(result.summary())
    assert "WARNING: the mesh frequency is off the set point 200 Hz" in text
    held = format_summary(simulate(RigParameters(), 0.05, progress=False).summary())
    assert "WARNING" not in held
