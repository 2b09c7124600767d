"""The rig's closed loop with controller B over CAN (virtual bus, emulated ODrive)."""

from __future__ import annotations

import numpy as np
import pytest

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.studies.can_loop import run_can_loop

DURATION, START = 1.2, 0.3
BEFORE, AFTER = (0.1, 0.3), (0.9, 1.2)


@pytest.fixture(scope="module")
def ideal():
    return run_can_loop(DURATION, control_start=START, sink=None)


@pytest.mark.parametrize("options", [dict(frame_every=1), dict(frame_every=2),
                                     dict(frame_every=1, quantum=0.1),
                                     dict(frame_every=1, sink="cia402", rated_torque=100.0)])
def test_controller_b_over_can_attenuates_at_least_15_db(ideal, options: dict) -> None:
    r = run_can_loop(DURATION, control_start=START, **{"sink": "odrive", **options})
    db = r.attenuation_db(BEFORE, AFTER)
    ideal_db = ideal.attenuation_db(BEFORE, AFTER)
    print(f"\n{options}: {np.round(db, 1)} dB (ideal motor {np.round(ideal_db, 1)} dB)")
    assert np.all(db >= 15.0)
    assert r.frames == round(DURATION / 1e-4 / options["frame_every"])
    if options == dict(frame_every=1):  # float32 frames every tick: as the ideal motor
        np.testing.assert_allclose(db, ideal_db, atol=0.5)
        on = r.time > START + 0.05  # after the guard's fade-in
        np.testing.assert_allclose(r.applied[on], r.commanded[on].astype(np.float32),
                                   rtol=0, atol=1e-6)


@pytest.mark.slow
def test_cia402_per_mille_costs_what_the_same_quantisation_costs() -> None:
    # INT16 per mille of 100 N m through canopen's profile = 0.1 N m steps of a float drive.
    cia = run_can_loop(DURATION, control_start=START, sink="cia402", rated_torque=100.0)
    steps = run_can_loop(DURATION, control_start=START, sink="odrive", quantum=0.1)
    np.testing.assert_allclose(cia.applied, steps.applied, atol=1e-9)


def test_a_frame_rate_below_twice_the_third_order_cannot_control_it(ideal) -> None:
    # 1 kHz frames held by the drive cannot carry order 3 (600 Hz): the table's warning.
    r = run_can_loop(DURATION, control_start=START, sink="odrive", frame_every=10)
    assert r.attenuation_db(BEFORE, AFTER)[2] < 10.0


def test_bad_loop_options_are_refused() -> None:
    for bad in (dict(sink="canopen?"), dict(frame_every=0), dict(quantum=-1.0)):
        with pytest.raises(ParameterError):
            run_can_loop(0.01, **bad)
