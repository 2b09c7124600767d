"""Secondary-path identification: shipped tables stay current; H1 agrees with a sine dwell.

Both command paths: the harmonic one (blocks transport: the motor synthesises the
ripple) and the held-sample one (samples transport).
"""

from __future__ import annotations

import numpy as np
import pytest

from gear_whine_ros.contract.error_signals import CONTROLLERS
from gear_whine_ros.contract.error_signals import NAMES as ERROR_SIGNALS
from gear_whine_ros.control.secondary_path import (
    command_path_mismatch,
    command_path_of,
    load_secondary_path,
)
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.identification import (
    identify,
    operating_point_of,
    sine_dwell,
)
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport


@pytest.fixture(scope="module", params=["blocks", "samples"])
def transport(request: pytest.FixtureRequest) -> Transport:
    return Transport(request.param)


@pytest.fixture(scope="module")
def identified(transport: Transport) -> dict:
    return identify(RigParameters(), transport=transport)


@pytest.mark.parametrize("signal", ERROR_SIGNALS)
def test_shipped_table_is_reproduced(identified: dict, signal: str,
                                     transport: Transport) -> None:
    file = secondary_path_file(signal, transport.blocks)
    shipped = load_secondary_path(file)
    fresh = identified[signal]
    assert shipped.error_signal == signal
    np.testing.assert_allclose(shipped.frequency, fresh.frequency)
    np.testing.assert_allclose(shipped.gain, fresh.gain, rtol=1e-6, atol=1e-9 * np.abs(
        fresh.gain).max())
    point = operating_point_of(str(file))
    assert point["mesh_frequency"] == 200.0
    assert point["load_torque"] == 20.0
    assert command_path_of(str(file)) is transport.blocks
    assert command_path_mismatch(str(file), transport.blocks) is None
    assert "transport" in command_path_mismatch(str(file), not transport.blocks)


@pytest.mark.parametrize("controller", sorted(CONTROLLERS))
def test_h1_agrees_with_a_sine_dwell_at_the_mesh_orders(identified: dict, controller: str,
                                                        transport: Transport) -> None:
    signal = CONTROLLERS[controller]
    path = identified[signal]
    for order in (1, 2, 3):
        h1 = path(200.0 * order)
        dwell = sine_dwell(RigParameters(), signal, order, transport=transport)
        magnitude_db = 20 * np.log10(abs(h1) / abs(dwell))
        phase_deg = np.degrees(np.angle(h1 / dwell))
        print(f"{controller} ({signal}, {transport.transport}) order {order}: |S| "
              f"{abs(h1):.4g}; H1 vs dwell {magnitude_db:+.3f} dB {phase_deg:+.2f} deg")
        # The README quotes 0.011 dB / 0.11 deg (samples) and 0.013 dB / 0.10 deg (blocks).
        assert abs(magnitude_db) < 0.015
        assert abs(phase_deg) < 0.12
        i = int(np.argmin(abs(path.frequency - 200.0 * order)))
        assert path.coherence[i] > 0.99


def test_the_two_command_paths_differ_by_the_hold() -> None:
    """The held sample is a zero-order hold over a period, the synthesised ripple one over
    a physics step h: (T - h) / 2 later, a lag of about 180 f (T - h) degrees (3.2 deg per
    200 Hz here; measured 2.75, the speed loops' rates differ as well)."""
    signal = CONTROLLERS["B"]
    harmonic, held = (load_secondary_path(secondary_path_file(signal, blocks))
                      for blocks in (True, False))
    for order in (1, 2, 3):
        f = 200.0 * order
        lag = np.degrees(np.angle(harmonic(f) / held(f)))
        print(f"order {order}: held-sample path lags the harmonic one by {lag:.2f} deg")
        assert 0.6 * 180 * f * 1e-4 < lag < 180 * f * 1e-4


@pytest.mark.slow
def test_one_table_holds_across_speed_and_load() -> None:
    """The secondary paths identified at mesh 100 and 300 Hz, and at 10 and 40 N m, are
    the shipped table's (mesh 200 Hz, 20 N m) over 100-900 Hz (orders 1-3 of a 100-300 Hz
    run-up) within 0.1 dB and 0.5 deg: the FxLMS needs no table per speed or load; it
    reads the one table at the orders' frequencies as the speed moves."""
    f = np.arange(100.0, 901.0, 20.0)
    signals = ("gear_angular_acceleration", "gear_bearing_loa", "pinion_angular_acceleration")
    worst_db = worst_deg = 0.0
    for changed in ({"mesh_frequency": 100.0}, {"mesh_frequency": 300.0},
                    {"load_torque": 10.0}, {"load_torque": 40.0}):
        paths = identify(RigParameters(**changed), signals=signals, transport=Transport())
        for name in signals:
            ratio = paths[name](f) / load_secondary_path(secondary_path_file(name, True))(f)
            worst_db = max(worst_db, float(np.max(np.abs(20 * np.log10(np.abs(ratio))))))
            worst_deg = max(worst_deg, float(np.max(np.abs(np.degrees(np.angle(ratio))))))
    print(f"\nacross speed and load: within {worst_db:.3f} dB, {worst_deg:.2f} deg")
    assert worst_db < 0.1 and worst_deg < 0.5
