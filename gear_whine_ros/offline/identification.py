"""Secondary-path identification on the rig: chirp through the motor, H1 with coherence.

The PID holds the operating speed while a linear chirp torque is added to the ripple
where the FxLMS's output goes, so the table holds exactly the path the controller
sees: command timing, motor, rig, DAQ. With samples transport that is the ripple
command of each tick (held over the next period: the table holds the hold and the
one-period delay); with blocks the motor's own ripple at every physics step (the
harmonic-command path: the motor synthesises the ripple, there is no command slot), and
H1 relates the chirp's value at each sample instant to the error sampled there. The rig
is deterministic, so the same run without the chirp is subtracted from the error
signals: what is left is the response to the chirp alone, without the mesh's own
vibration at the orders.
Then H1 = S_xy / S_xx and the coherence |S_xy|^2 / (S_xx S_yy) from Welch averages
(Hann segments, 50 % overlap). Within a segment the chirp covers a narrow band, so
the responses the periodically time-varying mesh scatters to f +- k f_mesh fall in
other segments and do not bias H1 at f.

The independent check is a sine dwell at each mesh order, locked to the encoder's mesh
phase (the FxLMS with fixed weights), demodulated by the same phase.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import signal

from gear_whine_ros.control.error_source import ErrorSource
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.pid import PidGains
from gear_whine_ros.control.secondary_path import COMMAND_PATH, SecondaryPath
from gear_whine_ros.core.errors import InputFileError, read_text_file
from gear_whine_ros.offline.closed_loop import ERROR_COLUMNS
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics import kernel as kn
from gear_whine_ros.physics.inverter import InverterParameters
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.physics.sensors import SensorParameters
from gear_whine_ros.rig.transport import Transport


@dataclass(frozen=True)
class ChirpSettings:
    """The identification experiment (SI)."""

    amplitude: float = 1.0  # [N m]; the paths are linear to < 0.1 % from 0.25 to 4 N m
    f_low: float = 50.0  # [Hz]
    f_high: float = 1000.0  # [Hz]; covers orders 1-3 (200-600 Hz) with margin
    sweep_time: float = 4.0  # [s]
    warmup: float = 0.3  # [s] before the sweep (the PID settles from feed-forward)
    resolution: float = 10.0  # [Hz] Welch segment length 1 / resolution


def chirp(settings: ChirpSettings, rate: float) -> np.ndarray:
    """The injected torque at `rate` [Hz] (ticks or physics steps): zero, then a
    Tukey-tapered linear chirp."""
    n_warm = round(settings.warmup * rate)
    t = np.arange(round(settings.sweep_time * rate)) / rate
    sweep = settings.amplitude * signal.chirp(t, settings.f_low, settings.sweep_time,
                                              settings.f_high, method="linear", phi=-90)
    sweep *= signal.windows.tukey(len(t), alpha=0.05)
    return np.concatenate([np.zeros(n_warm), sweep])


def identify(params: RigParameters, gains: PidGains | None = None,
             settings: ChirpSettings | None = None,
             signals: tuple[str, ...] = tuple(ERROR_COLUMNS),
             transport: Transport | None = None, sensors: SensorParameters | None = None,
             inverter: InverterParameters | None = None) -> dict[str, SecondaryPath]:
    """S(f) from the ripple to each error signal, by H1 with coherence (see the module
    docstring for the command path each transport has), on the rig with these sensors
    and this inverter (default ideal). The subtracted run without the chirp draws other
    sensor noise (the next seed): only the rig's own vibration is deterministic."""
    settings = settings or ChirpSettings()
    transport = transport or Transport()
    sensors = sensors or SensorParameters()
    rate = params.sensor_rate
    per_tick = params.substeps if transport.blocks else 1
    u = chirp(settings, rate * per_tick)
    duration = len(u) / (rate * per_tick)
    other = _other_noise(sensors)
    base = simulate(params, duration, gains, progress=False, transport=transport,
                    sensors=other, inverter=inverter)
    run = simulate(params, duration, gains, progress=False, injection=u, transport=transport,
                   sensors=sensors, inverter=inverter)
    sweep = slice(round(settings.warmup * rate), None)
    x = run.torque_ripple[sweep]
    nperseg = round(rate / settings.resolution)
    kw = {"fs": rate, "window": "hann", "nperseg": nperseg, "noverlap": nperseg // 2,
          "detrend": False}
    f, pxx = signal.welch(x, **kw)
    band = (f >= settings.f_low) & (f <= settings.f_high)
    paths = {}
    for name in signals:
        y = (_errors(name, params, run.rows) - _errors(name, params, base.rows))[sweep]
        _, pxy = signal.csd(x, y, **kw)
        _, pyy = signal.welch(y, **kw)
        h1 = pxy / pxx
        coherence = np.abs(pxy) ** 2 / (pxx * pyy)
        paths[name] = SecondaryPath(f[band], h1[band], name, coherence=coherence[band],
                                    source=f"identified ({name})")
    return paths


def _errors(name: str, params: RigParameters, rows: np.ndarray) -> np.ndarray:
    """A run's error signal from its rows (a virtual one estimated from its start)."""
    return ErrorSource(name, params).of_rows(rows)


def _other_noise(sensors: SensorParameters) -> SensorParameters:
    """The same sensors drawing other noise (the next seed)."""
    return dataclasses.replace(sensors, noise_seed=(sensors.noise_seed + 1) % 2**31)


def sine_dwell(params: RigParameters, error_signal: str, harmonic: int,
               amplitude: float = 1.0, gains: PidGains | None = None,
               settle: float = 0.3, periods: int = 100,
               transport: Transport | None = None, sensors: SensorParameters | None = None,
               inverter: InverterParameters | None = None) -> complex:
    """S at harmonic h of the mesh order by a dwell locked to the encoder's mesh phase."""
    transport = transport or Transport()
    sensors = sensors or SensorParameters()
    rate = params.sensor_rate
    order_hz = harmonic * params.mesh_frequency
    flat = SecondaryPath(np.array([0.0, 2.0 * order_hz]), np.ones(2, dtype=complex),
                         error_signal)
    config = FxlmsConfig(error_signal=error_signal, harmonics=(harmonic,),
                         output_limit=10.0 * amplitude)
    duration = settle + periods / params.mesh_frequency
    base = simulate(params, duration, gains, progress=False, transport=transport,
                    sensors=_other_noise(sensors), inverter=inverter)
    # The FxLMS with fixed weights (w_cos = A): exactly A cos(h phi) from the encoder,
    # sampled per tick (samples) or synthesised by the motor (blocks).
    control = Control(config, flat, start_time=0.0, initial_weights=(amplitude, 0.0),
                      adapt=False)
    dwell = simulate(params, duration, gains, progress=False, control=control,
                     transport=transport, sensors=sensors, inverter=inverter)
    n = round(periods * rate / params.mesh_frequency)
    diff = (_errors(error_signal, params, dwell.rows)
            - _errors(error_signal, params, base.rows))[-n:]
    phase = params.teeth_gear * dwell.rows[-n:, kn.O_POS + 1]
    # samples: y(k) = A cos(h phi_k) is applied over the next period, like the FxLMS
    # output; blocks: the ripple is A cos(h phi) itself at every instant.
    return complex(2.0 / n * np.sum(diff * np.exp(-1j * harmonic * phase)) / amplitude)


# Parameters recorded in a table's header: a run at another operating point should
# identify its own table (the CLI warns when they differ).
OPERATING_POINT = ("mesh_frequency", "load_torque", "sensor_rate", "time_step")


def _command_path(transport: Transport) -> str:
    if transport.blocks:
        return (f"{COMMAND_PATH[True]} (transport blocks of {transport.block_size}: the "
                "motor synthesises the ripple)")
    return f"{COMMAND_PATH[False]} (transport samples: one held sample per period)"


def describe(params: RigParameters, settings: ChirpSettings,
             transport: Transport | None = None, sensors: SensorParameters | None = None,
             inverter: InverterParameters | None = None) -> str:
    """Header lines of a table file: how and where it was identified."""
    transport = transport or Transport()
    point = ", ".join(f"{name}: {getattr(params, name)!r}" for name in OPERATING_POINT)
    rig = [f"{line}\n" for line in (_rig_line("sensors", sensors),
                                      _rig_line("inverter", inverter)) if line]
    return (f"identified by gear-whine identify: H1 from a linear chirp "
            f"{settings.f_low:g}-{settings.f_high:g} Hz, {settings.amplitude:g} N m, "
            f"{settings.sweep_time:g} s, Welch {settings.resolution:g} Hz, baseline subtracted\n"
            f"operating point: {point}\n"
            f"command path: {_command_path(transport)}\n"
            + "".join(rig)
            + "unit: error signal unit per N m of torque-ripple command")


def _rig_line(what: str, values: SensorParameters | InverterParameters | None) -> str:
    """The header line naming a non-ideal rig's parameters ('' when ideal)."""
    if values is None or values.ideal:
        return ""
    changed = (f"{f.name}: {getattr(values, f.name)!r}" for f in dataclasses.fields(values)
               if getattr(values, f.name) != f.default)
    return f"{what}: {', '.join(changed)}"


def inverter_mismatch(path: str, inverter: InverterParameters) -> str | None:
    """Why a table does not hold this inverter's path (None if it does): the inverter's
    delay and current loop are part of the secondary path."""
    lines = read_text_file(Path(path), "secondary path").splitlines()
    recorded = next((line[2:] for line in lines if line.startswith("# inverter:")), "")
    if recorded == _rig_line("inverter", inverter):
        return None
    return (f"secondary path {path} was identified with another inverter "
            f"({recorded or 'ideal'}; run: {_rig_line('inverter', inverter) or 'ideal'}): "
            "identify one on this rig (gear-whine identify --config FILE)")


def operating_point_of(path: str) -> dict[str, float]:
    """The operating point recorded in a table file's header (known keys; empty if none)."""
    for number, line in enumerate(read_text_file(Path(path), "secondary path").splitlines(), 1):
        if line.startswith("# operating point:"):
            try:
                pairs = (item.split(":") for item in line.split(":", 1)[1].split(","))
                point = {k.strip(): float(v) for k, v in pairs}
            except ValueError:
                raise InputFileError(f"secondary path {path}: line {number}: malformed "
                                     "'# operating point:' (name: value, ...)") from None
            return {k: v for k, v in point.items() if k in OPERATING_POINT}
    return {}
