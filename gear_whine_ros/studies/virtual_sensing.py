"""Controller D against the truth: how well the mesh-force estimate follows F_N, and what
D and B leave of F_N, on the ideal rig and on config/realistic.yaml's (no ROS).

The truth is /rig/mesh's normal_force_daq: F_N through the accelerometers' own sampling
window, so the estimate and the truth see the same DAQ. Estimate error: 20 log10 of the
estimate's order amplitude over the truth's, in the uncontrolled run (and the phasors'
difference against the truth, the vector error). Attenuation: baseline over controlled,
over the analysis window of each run.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.contract.error_signals import CONTROLLERS, own_label
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.robustness import load_preset

DURATION = 4.0  # [s]
CONTROL_START = 0.5  # [s]
WINDOW = (1.5, DURATION)  # [s]: 1 s after switch-on, as the robustness study's
RIGS = ("ideal", "realistic")
COMPARED = ("B", "D")


@dataclass(frozen=True)
class RigFigures:
    estimate_error_db: np.ndarray  # (3,) estimate over truth, uncontrolled
    vector_error_db: np.ndarray  # (3,) |estimate - truth| over |truth|, uncontrolled
    fn_attenuation: dict[str, np.ndarray]  # controller: (3,) dB on the truth
    own_attenuation: dict[str, np.ndarray]  # controller: (3,) dB on its own error


def measure(out: Path, params: RigParameters | None = None, log=print) -> dict[str, RigFigures]:
    """Baseline, B and D on each rig (block transport), bags under `out`."""
    params = params or RigParameters()
    preset = load_preset()
    out.mkdir(parents=True, exist_ok=True)
    figures = {}
    for rig in RIGS:
        hardware = preset.hardware if rig == "realistic" else {}
        data = {}
        for run in ("baseline", *COMPARED):
            control = None
            if run != "baseline":
                signal = CONTROLLERS[run]
                control = Control(FxlmsConfig(error_signal=signal),
                                  load_secondary_path(secondary_path_file(signal, True)),
                                  start_time=CONTROL_START)
            bag = out / f"{rig}_{run}"
            simulate(params, DURATION, out=bag, progress=False, keep_rows=False,
                     control=control, transport=Transport(), **hardware)
            data[run] = analysis.load(bag, params.teeth_gear)
        figures[rig] = _figures(data)
        log(f"  virtual sensing, {rig} rig: estimate error "
            + " / ".join(f"{v:+.2f}" for v in figures[rig].estimate_error_db) + " dB")
    return figures


def _figures(data: dict[str, analysis.BagData]) -> RigFigures:
    def phasors(d: analysis.BagData, x: np.ndarray) -> np.ndarray:
        w = (d.time >= WINDOW[0]) & (d.time <= WINDOW[1])
        phase = d.teeth_gear * d.theta_gear[w]
        return np.array([2 * np.mean((x[w] - x[w].mean()) * np.exp(-1j * h * phase))
                         for h in analysis.ORDERS])

    base = data["baseline"]
    truth = phasors(base, base.mesh["normal_force_daq"])
    estimate = phasors(base, base.signals["F_N_hat"])
    fn, own = {}, {}
    for run in COMPARED:
        d = data[run]
        fn[run] = 20 * np.log10(np.abs(truth) / np.abs(phasors(d, d.mesh["normal_force_daq"])))
        label = own_label(run)
        own[run] = 20 * np.log10(np.abs(phasors(base, base.signals[label]))
                                 / np.abs(phasors(d, d.signals[label])))
    return RigFigures(20 * np.log10(np.abs(estimate) / np.abs(truth)),
                      20 * np.log10(np.abs(estimate - truth) / np.abs(truth)), fn, own)


def table(figures: dict[str, RigFigures]) -> list[str]:
    """The report's table of D (markdown lines)."""
    def row(values: np.ndarray) -> str:
        return " / ".join(f"{v:.1f}" for v in values)

    lines = ["| rig | estimate error [dB] | vector error [dB] | F_N with D [dB] | "
             "F_N with B [dB] | D's own error [dB] |", "|---|---|---|---|---|---|"]
    for rig, f in figures.items():
        lines.append(f"| {rig} | " + " / ".join(f"{v:+.2f}" for v in f.estimate_error_db)
                     + f" | {row(f.vector_error_db)} | {row(f.fn_attenuation['D'])} | "
                     f"{row(f.fn_attenuation['B'])} | {row(f.own_attenuation['D'])} |")
    return lines
