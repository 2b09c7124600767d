"""physics.profiles: each form of a profile, its values against time, clear errors; the
offline runner following a run-up and a load step in both transports."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.profiles import LOAD, SPEED, parse_profile
from gear_whine_ros.rig.transport import Transport


def test_constant_ramp_and_steps() -> None:
    assert parse_profile("", SPEED, 200.0).at(np.array([0.0, 5.0])).tolist() == [200.0] * 2
    assert parse_profile("constant:250", SPEED, 200.0)(3.0) == 250.0
    ramp = parse_profile("ramp:100:300:10:1", SPEED, 200.0)
    np.testing.assert_allclose(ramp.at(np.array([0.0, 1.0, 6.0, 11.0, 20.0])),
                               [100.0, 100.0, 200.0, 300.0, 300.0])
    assert ramp.range == (100.0, 300.0) and ramp.start == 100.0
    steps = parse_profile("steps:1=30, 2=10", LOAD, 20.0)
    np.testing.assert_allclose(steps.at(np.array([0.0, 0.999, 1.0, 1.5, 2.0, 9.0])),
                               [20.0, 20.0, 30.0, 30.0, 10.0, 10.0])
    assert not steps.constant and parse_profile("constant", LOAD, 20.0).constant


def test_a_csv_profile_is_linear_between_rows_and_held_after(tmp_path: Path) -> None:
    path = tmp_path / "runup.csv"
    path.write_text("t,mesh_frequency,comment\n0.5,100,a\n1.5,300,b\n\n")
    profile = parse_profile(str(path), SPEED, 200.0)
    np.testing.assert_allclose(profile.at(np.array([0.0, 0.5, 1.0, 1.5, 4.0])),
                               [100.0, 100.0, 200.0, 300.0, 300.0])


@pytest.mark.parametrize(("spec", "message"), [
    ("ramp:100:300", "a ramp is ramp:V0:V1:DURATION"),
    ("ramp:100:300:0", "DURATION > 0"),
    ("ramp:100:x:1", "'x' is not a number"),
    ("steps:1:30", "a step is T=V"),
    ("steps:2=300,1=100", "never decrease"),
    ("constant:-5", r"values must be in \(0, 5000\] Hz"),
    ("constant:inf", "not finite"),
    ("sine:1", "not constant"),
])
def test_malformed_profiles_are_refused_naming_them(spec: str, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        parse_profile(spec, SPEED, 200.0)
    with pytest.raises(ParameterError, match="speed profile"):
        RigParameters(speed_profile=spec)


@pytest.mark.parametrize(("text", "message"), [
    ("t,load\n0,1\n", "must name the columns 't' and 'load_torque'"),
    ("t,load_torque\n0,1\n1\n", "line 3: 1 columns"),
    ("t,load_torque\n0,x\n", "line 2: not a number"),
    ("t,load_torque\n", "no rows"),
    ("t,load_torque\n1,10\n0,20\n", "never decrease"),
    ("t,load_torque\n0,2e4\n", r"values must be in \[-10000, 10000\] N m"),
])
def test_malformed_csv_profiles_are_refused(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "load.csv"
    path.write_text(text)
    with pytest.raises(InputFileError, match=message):
        parse_profile(str(path), LOAD, 20.0)
    with pytest.raises(InputFileError, match="cannot read"):
        parse_profile(str(tmp_path / "missing.csv"), LOAD, 20.0)


@pytest.mark.parametrize("transport", ["blocks", "samples"])
def test_the_rig_follows_a_run_up_and_holds_speed_through_a_load_step(transport: str) -> None:
    """Mesh 100 -> 300 Hz over 1 s from 0.2 s, then a load step 20 -> 40 N m at 1.5 s:
    the plant starts at the profiles' first point; the speed (a mesh period's mean)
    follows the ramp within 1 Hz and, through the step, stays within 1 % (the load is
    the PID's feed-forward)."""
    params = RigParameters(speed_profile="ramp:100:300:1:0.2", load_profile="steps:1.5=40")
    run = simulate(params, 2.0, progress=False, transport=Transport(transport))
    mesh = np.convolve(run.rows[:, kn.O_VEL + 1], np.ones(50) / 50, "valid") * 70 / (2 * np.pi)
    t = run.time[49:] - 0.5 * 49 / 10_000  # a centred mean
    target = params.profiles.speed.at(t)
    assert abs(mesh[0] - 100.0) < 0.2  # the steady state of the profile's start (0.1 %)
    ramp, held = (t > 0.3) & (t < 1.2), t > 1.4
    lag = np.max(np.abs(mesh[ramp] - target[ramp]))
    dip = np.max(np.abs(mesh[held] / 300.0 - 1.0))
    print(f"\n{transport}: ramp followed within {lag:.2f} Hz, load step {100 * dip:.2f} %")
    assert lag < 1.0 and dip < 0.01
    # The load step reached the plant at its time: T_s carries the new load.
    steady = run.steady_torque
    assert abs(np.mean(steady[run.time > 1.9]) - 40 * 70 / 48) < 1.0
    assert abs(np.mean(steady[(run.time > 1.3) & (run.time < 1.5)]) - 20 * 70 / 48) < 1.0
