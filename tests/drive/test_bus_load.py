"""The CAN bus-load budget: worst-case frame lengths, the load of each sink, and the
configurations refused above MAX_LOAD in one line naming the rate and the load."""

from __future__ import annotations

import pytest

from gear_whine_ros.drive.bus_load import (
    MAX_LOAD,
    bus_load,
    drive_traffic,
    frame_bits,
    max_send_rate,
)
from gear_whine_ros.drive.drive_options import DriveOptions
from gear_whine_ros.errors import ParameterError


def test_worst_case_frame_lengths() -> None:
    # 47 + 8 n bits and at most floor((34 + 8 n - 1) / 4) stuff bits.
    assert [frame_bits(n) for n in (0, 1, 5, 8)] == [55, 65, 105, 135]
    with pytest.raises(ValueError, match="0-8 bytes"):
        frame_bits(9)


def test_the_default_rate_fits_half_a_1_mbit_bus_for_both_sinks() -> None:
    rate = DriveOptions().send_rate
    odrive = bus_load(drive_traffic("odrive", rate), 1e6)
    assert odrive == pytest.approx((rate + 10.0) * 135 / 1e6)  # torque frames + heartbeat
    cia402 = bus_load(drive_traffic("cia402", rate), 1e6)
    assert cia402 == pytest.approx(2 * rate * 105 / 1e6)  # each RPDO answered by a TPDO
    assert max(odrive, cia402) <= MAX_LOAD
    for sink in ("odrive", "cia402"):
        DriveOptions(sink=sink)  # accepted as shipped


@pytest.mark.parametrize("sink", ["odrive", "cia402"])
def test_the_highest_rate_is_the_budgets_edge(sink: str) -> None:
    for bitrate in (250e3, 1e6):
        top = max_send_rate(sink, bitrate)
        assert bus_load(drive_traffic(sink, top), bitrate) == pytest.approx(MAX_LOAD)
        DriveOptions(sink=sink, send_rate=0.99 * top, bitrate=bitrate)
        with pytest.raises(ParameterError, match=r"^parameter 'drive.send_rate' = [\d.]+ Hz "
                           r"loads the \d+ kbit/s bus \(drive.bitrate\) to 50.5 %"):
            DriveOptions(sink=sink, send_rate=1.01 * top, bitrate=bitrate)


def test_a_bitrate_beyond_classical_can_is_refused() -> None:
    with pytest.raises(ParameterError, match="bitrate"):
        DriveOptions(sink="odrive", bitrate=2e6)
