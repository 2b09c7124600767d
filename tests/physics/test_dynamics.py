"""The equations of motion against independent references: energy, modes, quasi-statics."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from gear_whine_ros.contract.topics import MESH_FIELDS
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.linear_model import mass_stiffness_damping
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.plant import MESH, Plant
from gear_whine_ros.rig.transport import Transport
from tests.physics.rig_cases import conservative, constant_stiffness, from_state, to_state

K_MEAN = 2.4586e8  # [N/m] about the analytical mean, any positive value would do


def _spinning_perturbed(p: RigParameters) -> tuple[np.ndarray, np.ndarray]:
    """Rigid rotation at the operating speed plus deflections of every kind."""
    plant = Plant(p, stiffness=constant_stiffness(p, K_MEAN))
    g = plant.geometry
    w = plant.target_gear_speed
    w_p = w * g.base_radius_gear / g.base_radius_pinion
    q = np.array([1e-4, 0.0, 0.0, -5e-5, 2e-7, 1e-6, -3e-7, -1e-6])
    qdot = np.array([w, w, w_p, w_p, 0.0, 1e-4, 0.0, 0.0])
    return q, qdot


@pytest.mark.parametrize("dt", [1e-6])
def test_energy_is_conserved_without_damping_and_friction(dt: float) -> None:
    p = conservative(RigParameters(time_step=dt))
    plant = Plant(p, stiffness=constant_stiffness(p, K_MEAN))
    q, qdot = _spinning_perturbed(p)
    plant.state[:] = to_state(q, qdot, p)
    before = plant.energy()
    plant.run(np.zeros(5000))  # 0.5 s
    drift = abs(plant.energy() - before) / before
    print(f"relative energy drift over 0.5 s at dt = {dt:g} s: {drift:.2e}")
    assert drift < 1e-6


def test_energy_drift_is_rk4_dissipation_that_shrinks_with_the_step() -> None:
    drifts = []
    for dt in (1e-5, 5e-6):
        p = conservative(RigParameters(time_step=dt))
        plant = Plant(p, stiffness=constant_stiffness(p, K_MEAN))
        q, qdot = _spinning_perturbed(p)
        plant.state[:] = to_state(q, qdot, p)
        before = plant.energy()
        plant.run(np.zeros(5000))
        drifts.append((before - plant.energy()) / before)
    print(f"energy loss at dt 1e-5 / 5e-6: {drifts[0]:.2e} / {drifts[1]:.2e}")
    # RK4 damps an oscillation by (w h)^6 / 72 per step: positive, falling ~2^5 per halving.
    assert drifts[0] > 0 and drifts[1] > 0
    assert 2**3.5 < drifts[0] / drifts[1] < 2**6.5


def test_free_response_frequencies_match_linear_eigenvalues() -> None:
    rate = 100_000.0
    p = conservative(RigParameters(time_step=1e-6, sensor_rate=rate))
    m, k, _ = mass_stiffness_damping(p, K_MEAN)
    w2, shapes = scipy.linalg.eigh(k, m)
    expected = np.sqrt(np.clip(w2, 0.0, None)) / (2 * np.pi)
    assert expected[0] < 1e-3  # the free rigid-body rotation
    measured = []
    for i in range(1, 8):
        plant = Plant(p, stiffness=constant_stiffness(p, K_MEAN))
        plant.state[:] = to_state(shapes[:, i] * 1e-6 / np.max(np.abs(shapes[:, i])),
                                  np.zeros(8), p)
        n = round(6 / expected[i] * rate) + 1  # six periods
        eta = np.empty(n)
        for j in range(n):  # modal coordinate after every sample
            plant.step_row(0.0)
            eta[j] = shapes[:, i] @ m @ from_state(plant.state, p)
        t = np.arange(1, n + 1) / rate
        up = np.nonzero((eta[:-1] < 0) & (eta[1:] >= 0))[0]
        crossing = t[up] - eta[up] * (t[up + 1] - t[up]) / (eta[up + 1] - eta[up])
        measured.append((len(crossing) - 1) / (crossing[-1] - crossing[0]))
    print("modes [Hz] linear:", np.round(expected[1:], 2), "simulated:", np.round(measured, 2))
    np.testing.assert_allclose(measured, expected[1:], rtol=0.005)
    # The README's list, to the hertz.
    np.testing.assert_allclose(expected[1:], [589, 1017, 1027, 1198, 1497, 1537, 4908], atol=0.5)


def test_quasi_static_deflection_and_force() -> None:
    # Very low speed (mesh frequency 2 Hz), no friction: no dynamics, so the mesh carries
    # the static load F_N = M_L / r_bp and deflects by delta = F_N / K_m(theta_g), with
    # K_m from the stiffness table at the gear angle (not from the kernel's diagnostics).
    p = RigParameters(mesh_frequency=2.0, friction="none", sensor_rate=1000.0)
    plant = Plant(p)
    # A speed loop every sample (blocks of 10 would be a 100 Hz loop at 1 kHz, too slow).
    result = simulate(p, duration=1.5, progress=False, transport=Transport("samples"))
    last_period = result.time > 1.0
    rows = result.rows[last_period]
    col = {name: MESH.start + i for i, name in enumerate(MESH_FIELDS)}
    delta = rows[:, col["transmission_error"]]
    force = rows[:, col["normal_force"]]
    static_force = p.load_torque / plant.geometry.base_radius_pinion
    static_delta = static_force / plant.stiffness(rows[:, kn.O_POS + 1])
    error = np.abs(delta / static_delta - 1.0)
    print(f"mean delta {delta.mean():.5e} m vs F_N/K_m {static_delta.mean():.5e} m; F_N "
          f"{force.mean():.2f} N vs M_L/r_bp {static_force:.2f} N; |delta/(F/K) - 1| p99 "
          f"{np.percentile(error, 99):.1e}, max {error.max():.1e} (ringing after K_m jumps)")
    assert delta.mean() == pytest.approx(static_delta.mean(), rel=0.01)
    assert force.mean() == pytest.approx(static_force, rel=0.01)
    assert np.percentile(error, 99) < 0.01


@pytest.mark.filterwarnings("ignore:friction fit")  # no load on purpose: Ph is tiny
def test_power_balance_with_friction() -> None:
    # Without dampings and with a constant K_m the only loss is sliding friction: the work
    # of M_d and M_L equals the change of stored energy plus the friction loss, which
    # checks the friction forces and moments of eqs. 2, 3, 5 and 7 together.
    p = conservative(RigParameters(time_step=1e-6)).replace(friction="xu")
    plant = Plant(p, stiffness=constant_stiffness(p, K_MEAN))
    q, qdot = _spinning_perturbed(p)
    plant.state[:] = to_state(q, qdot, p)
    before = plant.energy()
    torque = 5.0
    rows = plant.run(np.full(2000, torque))  # 0.2 s; no load: the drive accelerates the rig
    start = from_state(to_state(q, qdot, p), p)
    work = torque * (rows[-1, kn.O_POS] - start[0])
    loss = rows[:, MESH.start + MESH_FIELDS.index("friction_power_loss_mean")].sum() * plant.period
    stored = plant.energy() - before
    print(f"work {work:.6f} J = stored {stored:.6f} J + friction {loss:.6f} J "
          f"(residual {work - stored - loss:.2e} J)")
    assert loss > 1e-3
    assert work - stored - loss == pytest.approx(0.0, abs=1e-6 * work)

