"""What a real rig's non-idealities cost controllers A, B, C and D, measured (no ROS).

`gear-whine robustness --out DIR` runs the offline rig (block transport, the graph's
real-time default) with:

* cases: the ideal rig, each group of config/realistic.yaml alone (encoder, angular
  accelerometers, bearing accelerometers, the DAQ's ADC and ranges, the inverter, the
  secondary-path model error), and the whole preset. Every case identifies its own
  tables on its own rig first (gear-whine identify's chirp), as a rig engineer would:
  the inverter and the sensors' gains are then in the table, and what is left is the
  model error the case names;
* sweeps on the ideal rig with its table: encoder resolution (the angular
  accelerations from the counts), accelerometer noise density (bearing and angular
  accelerometers together), and a phase error of the secondary-path model 0-120 deg;
* the preset again with the next noise seed (the attenuation should not depend on
  the draw of the noise).

Each run's attenuation is measured from what the rig's sensors give, by
analysis.order_levels (RMS averaging over segments, the noise floor taken out): a
residual cancelled into the sensor noise reads "at the floor", a bound.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gear_whine_ros.contract.error_signals import CONTROLLERS, own_label
from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import SecondaryPath
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.core.resources import config_dir
from gear_whine_ros.offline.identification import ChirpSettings, identify
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.whatif import residual_envelope, settled

DURATION = 4.0  # [s] per run
CONTROL_START = 0.5  # [s]
WINDOW_START = 1.5  # [s] the attenuation's window: CONTROL_START + 1 s until the end
SEGMENT_PERIODS = 20  # mesh periods per averaged segment (0.1 s, 10 Hz bins at 200 Hz)
TRANSPORT = Transport()
CONTROLLER_NAMES = tuple(CONTROLLERS)  # A, B, C and D
# The signals each controller is judged on: its own error, and the bearing's y_g''
# (the whine a housing radiates).
OWN = {controller: own_label(controller) for controller in CONTROLLERS}
WHINE = "y_g_ddot"
SIGNAL_OF = {label: CONTROLLERS[c] for c, label in OWN.items()}  # own label: error signal
ENCODER_BITS = (10, 12, 14, 16, 18, 20, 22, 24)
NOISE_DENSITIES = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1)  # [m/s^2/sqrt(Hz)] bearing accelerometers
ANGULAR_PER_LINEAR = 6.0  # [rad/s^2 per m/s^2] the preset's ratio (3e-3 / 5e-4)
PHASE_ERRORS = tuple(range(0, 121, 10))  # [deg]
PRESET = "realistic.yaml"


@dataclass(frozen=True)
class Rig:
    """One rig: its sensors, its inverter, the model error of the FxLMS's table."""

    name: str
    sensors: SensorParameters = field(default_factory=SensorParameters)
    inverter: InverterParameters = field(default_factory=InverterParameters)
    path_gain_error: float = 1.0
    path_phase_error: float = 0.0  # [deg]
    identify: bool = True  # its own table; else the ideal rig's

    @property
    def hardware(self) -> dict:
        return {"sensors": self.sensors, "inverter": self.inverter}


def load_preset(path: Path | None = None) -> Rig:
    """The rig config/realistic.yaml (or another parameter file) describes."""
    from gear_whine_ros.graph.plan import load_graph_parameters

    path = path or config_dir() / PRESET
    sections = load_graph_parameters((Path(path),))
    plant, fxlms = sections["plant_node"], sections["fxlms_node"]

    def pick(cls: type) -> dict:
        return {f.name: plant[f.name] for f in dataclasses.fields(cls) if f.name in plant}

    return Rig("preset", SensorParameters(**pick(SensorParameters)),
               InverterParameters(**pick(InverterParameters)),
               float(fxlms.get("path_gain_error", 1.0)),
               float(fxlms.get("path_phase_error", 0.0)))


def cases(preset: Rig) -> list[Rig]:
    """The ideal rig, each group of the preset alone, and the preset."""
    s, ideal_angles = preset.sensors, {"angular_acceleration_source": "accelerometer"}

    def sensors(**values) -> SensorParameters:
        return SensorParameters(noise_seed=s.noise_seed, **values)

    return [
        Rig("ideal"),
        # The angular accelerations from noise-free angular accelerometers: the encoder
        # alone sets the reference phase and the speed.
        Rig("encoder", sensors(encoder_counts=s.encoder_counts, encoder_lines=s.encoder_lines,
                               encoder_interpolation_error=s.encoder_interpolation_error,
                               **ideal_angles)),
        Rig("angular accelerometers", sensors(
            angular_acceleration_source=s.angular_acceleration_source,
            angular_accelerometer_noise_density=s.angular_accelerometer_noise_density,
            angular_accelerometer_sensitivity_error=s.angular_accelerometer_sensitivity_error,
            angular_accelerometer_range=s.angular_accelerometer_range)),
        Rig("bearing accelerometers", sensors(
            accelerometer_noise_density=s.accelerometer_noise_density,
            accelerometer_sensitivity_error=s.accelerometer_sensitivity_error,
            accelerometer_range=s.accelerometer_range)),
        Rig("DAQ (ADC, ranges)", sensors(
            adc_bits=s.adc_bits, accelerometer_range=s.accelerometer_range,
            angular_accelerometer_range=s.angular_accelerometer_range, **ideal_angles)),
        Rig("inverter: current loop, delay", inverter=InverterParameters(
            current_loop_bandwidth=preset.inverter.current_loop_bandwidth,
            inverter_delay=preset.inverter.inverter_delay)),
        Rig("inverter: torque limit, resolution", inverter=InverterParameters(
            torque_limit=preset.inverter.torque_limit,
            torque_resolution=preset.inverter.torque_resolution)),
        Rig("path model error", path_gain_error=preset.path_gain_error,
            path_phase_error=preset.path_phase_error),
        dataclasses.replace(preset, name="preset"),
    ]


def encoder_rigs(seed: int) -> list[Rig]:
    """Encoder resolution 2^10 ... 2^24: the angular accelerations from its counts."""
    return [Rig(f"2^{bits} counts", SensorParameters(encoder_counts=2**bits,
                                                     noise_seed=seed), identify=False)
            for bits in ENCODER_BITS]


def noise_rigs(seed: int) -> list[Rig]:
    """Accelerometer noise densities, bearing and angular accelerometers together."""
    return [Rig(f"{d:g} m/s^2/sqrt(Hz)", SensorParameters(
        accelerometer_noise_density=d, angular_acceleration_source="accelerometer",
        angular_accelerometer_noise_density=ANGULAR_PER_LINEAR * d, noise_seed=seed),
        identify=False) for d in NOISE_DENSITIES]


def phase_rigs() -> list[Rig]:
    """The ideal rig with its table's phase off by 0-120 deg."""
    return [Rig(f"{p} deg", path_phase_error=float(p), identify=False) for p in PHASE_ERRORS]


@dataclass
class Run:
    """One run's averaged order levels per signal, and how its FxLMS ended."""

    rig: str
    controller: str  # "baseline", A, B, C or D
    levels: dict[str, analysis.OrderLevels]
    diverged: bool = False
    convergence: float | None = None  # [s] until its own error stays below -20 dB
    wall_time: float = 0.0


@dataclass
class Robustness:
    """Everything `gear-whine robustness` measured."""

    preset: Rig
    runs: dict[tuple[str, str], Run]  # (rig, controller)
    groups: dict[str, list[str]]  # cases, encoder, noise, phase, seed: rig names
    rigs: dict[str, Rig]
    wall_time: float
    spectra: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)

    def attenuation(self, rig: str, controller: str, label: str
                    ) -> tuple[np.ndarray, np.ndarray]:
        """[dB] at orders 1-3 against the rig's uncontrolled run, both above the
        uncontrolled run's floor (analysis.OrderLevels.level); and whether the
        controlled level is at that floor (then the attenuation is a lower bound)."""
        base = self.runs[self.baseline_rig(rig), "baseline"].levels[label]
        before, _ = base.level()
        after, at_floor = self.runs[rig, controller].levels[label].level(base.floor)
        return 20 * np.log10(before / after), at_floor

    def baseline_rig(self, rig: str) -> str:
        """The rig whose uncontrolled run a rig's runs compare with (itself, or the
        ideal rig for the phase sweep: the same sensors, no controller)."""
        return rig if (rig, "baseline") in self.runs else "ideal"


def _task(job: tuple) -> tuple:
    """One run (in a worker process): (rig, controller or None, table or None)."""
    rig, controller, path, params, keep = job
    start = time.perf_counter()
    control = None
    if controller is not None:
        control = Control(FxlmsConfig(error_signal=CONTROLLERS[controller],
                                      path_gain_error=rig.path_gain_error,
                                      path_phase_error=rig.path_phase_error),
                          path, start_time=CONTROL_START)
    result = simulate(params, DURATION, progress=False, control=control,
                      transport=TRANSPORT, **rig.hardware)
    window = result.time >= WINDOW_START
    theta = result.rows[window, kn.O_POS + 1]
    # Each controller's own error over the run (D's estimated from the bearings' rows).
    errors = {label: ErrorSource(signal, params).of_rows(result.rows)
              for label, signal in SIGNAL_OF.items()}
    levels = {label: analysis.order_levels(theta, x[window], params.teeth_gear,
                                           segment_periods=SEGMENT_PERIODS)
              for label, x in errors.items()}
    diverged = bool(result.controller is not None and result.controller.diverged)
    kept = None
    if keep:
        kept = {label: x[window] for label, x in errors.items()}
        kept["theta"] = theta
    # The whole run for the convergence times: a baseline's error signals, a controlled
    # run's own one.
    labels = OWN.values() if controller is None else (OWN[controller],)
    track = {label: errors[label] for label in labels}
    track["theta"], track["time"] = result.rows[:, kn.O_POS + 1], result.time
    return (rig.name, controller or "baseline", levels, diverged, kept, track,
            time.perf_counter() - start)


def _identify(job: tuple) -> tuple[str, dict[str, SecondaryPath]]:
    rig, params = job
    signals = tuple(CONTROLLERS[c] for c in CONTROLLER_NAMES)
    return rig.name, identify(params, settings=ChirpSettings(), signals=signals,
                              transport=TRANSPORT, **rig.hardware)


def run_robustness(out: Path, preset: Rig | None = None, workers: int = 1,
                   params: RigParameters | None = None,
                   log: Callable[[str], None] = print) -> Robustness:
    """Every run of the study (see the module docstring); the report is
    robustness_report's."""
    out = Path(out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise InputFileError(f"--out {out}: exists and is not an empty directory")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputFileError(f"--out {out}: parent directory does not exist")
    preset = preset or load_preset()
    seed = preset.sensors.noise_seed
    next_seed = dataclasses.replace(preset.sensors, noise_seed=(seed + 1) % 2**31)
    groups = {"cases": cases(preset), "encoder": encoder_rigs(seed),
              "noise": noise_rigs(seed), "phase": phase_rigs(),
              "seed": [dataclasses.replace(preset, name="preset, next seed",
                                           sensors=next_seed)]}
    return measure(groups, preset, params or RigParameters(), workers, log)


def measure(groups: dict[str, list[Rig]], preset: Rig, params: RigParameters,
            workers: int = 1, log: Callable[[str], None] = print) -> Robustness:
    """Identify each rig's tables (the ideal rig's for those that take its), run the
    uncontrolled rig and A, B, C, D on it, and measure them. A rig without a run of its
    own without control (the phase sweep) is compared with the ideal rig's."""
    start = time.perf_counter()
    rigs = {r.name: r for group in groups.values() for r in group}
    if any(not r.identify for r in rigs.values()) and "ideal" not in rigs:
        rigs["ideal"] = Rig("ideal")
    phase = {r.name for r in groups.get("phase", ())}
    with ProcessPoolExecutor(max_workers=workers) if workers > 1 else _Serial() as pool:
        own_tables = [r for r in rigs.values() if r.identify]
        log(f"identifying the secondary paths on {len(own_tables)} rig(s)")
        tables = dict(pool.map(_identify, [(r, params) for r in own_tables]))
        jobs = []
        for rig in rigs.values():
            table = tables[rig.name if rig.identify else "ideal"]
            keep = rig.name == preset.name
            if rig.name not in phase:
                jobs.append((rig, None, None, params, keep))
            for c in CONTROLLER_NAMES:
                jobs.append((rig, c, table[CONTROLLERS[c]], params, keep))
        log(f"{len(jobs)} runs of {DURATION:g} s ({workers} worker(s))")
        runs, spectra, tracks = {}, {}, {}
        for name, controller, levels, diverged, kept, track, wall in pool.map(_task, jobs):
            runs[name, controller] = Run(name, controller, levels, diverged, wall_time=wall)
            if kept is not None:
                spectra[controller] = kept
            tracks[name, controller] = track
    study = Robustness(preset, runs, {k: [r.name for r in v] for k, v in groups.items()},
                       rigs, 0.0, spectra)
    _convergence(study, tracks, params.teeth_gear)
    study.wall_time = time.perf_counter() - start
    return study


def _convergence(study: Robustness, tracks: dict, teeth_gear: int) -> None:
    """Each controlled run's convergence time: its own error's residual against its
    baseline rig's uncontrolled run, by the what-if's measure (blocks of mesh periods,
    -20 dB)."""
    for (name, controller), track in tracks.items():
        if controller == "baseline":
            continue
        label = OWN[controller]
        base = tracks[study.baseline_rig(name), "baseline"][label]
        t = track["time"]
        on = t >= CONTROL_START
        times, residual = residual_envelope(t[on], track["theta"][on], teeth_gear,
                                            base[on], track[label][on], analysis.ORDERS)
        each = [settled(times, residual[:, i], CONTROL_START)
                for i in range(len(analysis.ORDERS))]
        study.runs[name, controller].convergence = None if None in each else max(each)


class _Serial:
    """map() in this process, for one worker."""

    def __enter__(self) -> _Serial:
        return self

    def __exit__(self, *exc) -> None:
        return None

    @staticmethod
    def map(fn, items):
        return map(fn, items)


HANN_NOISE_BANDWIDTH = 1.5  # [bins] the Hann window's equivalent noise bandwidth


def noise_floor(density: float, segment: float) -> float:
    """The noise amplitude an order bin of analysis.order_levels carries from white noise
    of a one-sided density [unit/sqrt(Hz)] over segments of `segment` [s]: the phasor
    (2 / N) sum w_k x_k e^(-j phi_k) / mean(w) has E|X|^2 = 2 G ENBW / segment."""
    return math.sqrt(2 * density**2 * HANN_NOISE_BANDWIDTH / segment)


def quantisation_floor(counts: int, period: float, frequency: float,
                       segment: float) -> float:
    """The angular acceleration [rad/s^2] an order bin at `frequency` [Hz] carries from
    an encoder of `counts` per revolution differentiated twice at the sample period
    [s]: the quantisation error (uniform, variance q^2 / 12 with q = 2 pi / counts, white
    over fs / 2 while the angle moves many counts per sample at random) through the
    second difference (1 - e^(-j 2 pi f T))^2 / T^2, whose power gain is
    16 sin^4(pi f T) / T^4: a high-pass, so the mesh orders see far less than the
    band's mean q^2 / (2 T^4)."""
    q = 2 * math.pi / counts
    density_sq = (q**2 / 12) / (0.5 / period) * 16 * math.sin(math.pi * frequency * period) ** 4
    return noise_floor(math.sqrt(density_sq) / period**2, segment)
