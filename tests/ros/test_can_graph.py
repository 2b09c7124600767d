"""The node graph closed over CAN: fxlms_node's ODrive sink, the emulated ODrive on the
in-process virtual bus applying the torque it decodes; controller B still attenuates."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.topics import TORQUE_RIPPLE
from gear_whine_ros.graph.rig_launcher import run_rig
from gear_whine_ros.studies.rig_report import findings
from tests.support import ROS_DOMAINS

DOMAIN_ID, DOMAIN_CIA402 = ROS_DOMAINS.new(), ROS_DOMAINS.new()


def test_lockstep_b_over_the_odrive_sink_attenuates_at_least_15_db(tmp_path: Path) -> None:
    params = tmp_path / "can.yaml"
    params.write_text("fxlms_node:\n  ros__parameters:\n    drive:\n      sink: odrive\n"
                      "      send_rate: 2000.0\n")  # a frame every 5th tick, held by the drive
    run = run_rig("B", 1.0, tmp_path / "run", params=params, domain_id=DOMAIN_ID, echo=False)
    assert all(code == 0 for code in run.exit_codes.values()), run.exit_codes
    f = findings(run)
    assert not f.missing
    db = f.attenuation_db["y_g_ddot"]
    print(f"\ny_g'' over CAN (ODrive, 2 kHz frames), orders 1-3: {np.round(db, 1)} dB")
    assert np.all(db < -15.0), db
    applied = read_rig_bag(run.bag)[TORQUE_RIPPLE.name]["wrench.torque.z"]
    changes = np.count_nonzero(np.diff(applied[6000:]))  # once the ripple is running
    assert 0.9 * 800 <= changes <= 800  # of 4000 ticks: a new frame every 5th one, held
    assert np.all(applied.astype(np.float32) == applied)  # float32 frames, as on the bus


def test_lockstep_b_over_the_cia402_sink_attenuates_at_least_15_db(tmp_path: Path) -> None:
    params = tmp_path / "cia402.yaml"
    params.write_text("fxlms_node:\n  ros__parameters:\n    drive:\n      sink: cia402\n"
                      "      node_id: 5\n      rated_torque: 50.0\n")
    run = run_rig("B", 1.0, tmp_path / "run", params=params, domain_id=DOMAIN_CIA402,
                  echo=False)
    assert all(code == 0 for code in run.exit_codes.values()), run.exit_codes
    f = findings(run)
    assert not f.missing
    db = f.attenuation_db["y_g_ddot"]
    print(f"\ny_g'' over CAN (CiA 402, INT16 per mille of 50 N m), orders 1-3: "
          f"{np.round(db, 1)} dB")
    assert np.all(db < -15.0), db
    applied = read_rig_bag(run.bag)[TORQUE_RIPPLE.name]["wrench.torque.z"]
    np.testing.assert_allclose(applied / 0.05, np.round(applied / 0.05), atol=1e-9)  # steps
