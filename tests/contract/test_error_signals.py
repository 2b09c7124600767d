"""error_signals: the one contract of the error signals agrees with the kernel's row
layout, the bag contract and the analysis."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.contract.error_signals import CONTROLLERS, SIGNALS, own_label
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis


def test_each_signal_is_where_the_kernel_samples_it() -> None:
    assert {n: s.row for n, s in SIGNALS.items()} == {
        "gear_angular_acceleration": kn.O_ALPHA + 1, "gear_angular_velocity": kn.O_VEL + 1,
        "gear_bearing_loa": kn.O_ACC + 1, "pinion_angular_acceleration": kn.O_ALPHA + 2,
        "mesh_force_estimate": -1}
    # D's estimate is made of both bearings' line-of-action accelerations.
    assert SIGNALS["mesh_force_estimate"].inputs == (kn.O_ACC + 1, kn.O_ACC + 3)
    assert [n for n, s in SIGNALS.items() if s.virtual] == ["mesh_force_estimate"]


def test_each_signal_is_recorded_where_the_contract_says(tmp_path: Path) -> None:
    """A bag's field for each signal holds the sample row's column, and the analysis
    reads the same field under the signal's label."""
    run = simulate(RigParameters(), 0.05, out=tmp_path / "bag", progress=False)
    bag = read_rig_bag(tmp_path / "bag")
    labels = {label: (topic, field) for label, topic, field, _ in analysis.SIGNALS}
    for signal in (s for s in SIGNALS.values() if not s.virtual):
        values = bag[signal.topic.name][signal.field]
        values = values[:, 1] if values.ndim == 2 else values  # the encoder's gear joint
        np.testing.assert_array_equal(values, run.rows[:, signal.row])
        if signal.label is not None:
            assert labels[signal.label] == (signal.topic.name, signal.field)
    assert {c: own_label(c) for c in CONTROLLERS} == {"A": "theta_g_ddot", "B": "y_g_ddot",
                                                     "C": "theta_p_ddot", "D": "F_N_hat"}
    assert "F_N_hat" in analysis.load(tmp_path / "bag").signals  # D's, from y_g'' and y_p''
