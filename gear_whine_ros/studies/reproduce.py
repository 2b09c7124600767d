"""The paper's study, measured: identify the paths, run baseline, A, B, C (and D beyond
the paper), report.

`gear-whine reproduce --out DIR` writes
    DIR/secondary_paths/*.csv      identified tables (chirp, H1), with the dwell check
    DIR/bags/{baseline,A,B,C,D}/   the recorded runs (rosbag2, MCAP)
    DIR/bags/blocks/{baseline,A,B,C,D}/   the same in block transport
    DIR/bags/virtual_sensing/      D and B against the truth, ideal and realistic rig
    DIR/figures/{A,B,C,D}/*.png    baseline vs controller, in the spirit of Figs. 6-10
    DIR/report.md                  one table, and finding by finding against the paper
The study runs in samples transport: the paper's timing (a ripple sample per period).
A second table compares it with block transport (the graph's real-time default: the
PID once per block, the ripple synthesised by the motor from coefficients sent once
per block), each with its own identified table. Every number in the report is computed
from the bags by the same analysis that `gear-whine analyze` runs.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.contract.error_signals import CONTROLLERS, PAPER_CONTROLLERS, own_label
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.offline.identification import ChirpSettings, describe, identify, sine_dwell
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport
from gear_whine_ros.studies import analysis, virtual_sensing
from gear_whine_ros.studies.robustness import OWN, WHINE, Robustness, load_preset, measure
from gear_whine_ros.studies.robustness_report import cell
from gear_whine_ros.studies.whatif import residual_envelope, settled

DURATION = 2.5  # [s] per run
CONTROL_START = 0.5  # [s]
RUNS = ("baseline", "A", "B", "C", "D")  # D: the paper's future scope, virtual sensing
STUDY = Transport("samples")  # the paper's timing
BLOCKS = Transport()  # the graph's default, for the comparison


@dataclass
class TransportComparison:
    """Per controller and transport: own-error attenuation at orders 1-3 [dB] and the
    time [s] from switching on until every order stays below -20 dB (None: never)."""

    attenuation: dict[tuple[str, str], np.ndarray]
    convergence: dict[tuple[str, str], float | None]


@dataclass
class Study:
    """The measured study: analyses per run, the dwell check, wall times."""

    params: RigParameters
    results: dict[str, analysis.Analysis]
    data: dict[str, analysis.BagData]
    dwell_check: list[tuple[str, int, float, float]]  # signal, order, dB, deg
    wall_time: float
    run_wall_times: dict[str, float]
    transports: TransportComparison | None = None
    beyond: Robustness | None = None  # the realistic rig (config/realistic.yaml)
    virtual: dict[str, virtual_sensing.RigFigures] | None = None  # D against the truth

    def attenuation(self, run: str, label: str) -> np.ndarray:
        """Attenuation [dB] at orders 1-3 of a signal, baseline over controlled."""
        return 20 * np.log10(self.results["baseline"].orders[label]
                             / self.results[run].orders[label])

    def force_attenuation(self, run: str) -> np.ndarray:
        """Attenuation [dB] of the normal force F_N at orders 1-3."""
        return 20 * np.log10(self.results["baseline"].normal_force_orders
                             / self.results[run].normal_force_orders)

    def te_attenuation(self, run: str) -> np.ndarray:
        """Attenuation [dB] of the transmission error at orders 1-3."""
        return 20 * np.log10(self.results["baseline"].transmission_error_orders
                             / self.results[run].transmission_error_orders)

    def change(self, run: str, name: str) -> float:
        """Relative change [%] of a scalar figure against the baseline."""
        base = getattr(self.results["baseline"], name)
        return 100.0 * (getattr(self.results[run], name) - base) / base

    def ripple_correlation(self, a: str, b: str) -> float:
        """Correlation of the torque ripples of two runs over their windows."""
        ra, rb = (self._window_values(run, self.data[run].torque_ripple) for run in (a, b))
        n = min(len(ra), len(rb))
        return float(np.corrcoef(ra[-n:], rb[-n:])[0, 1])

    def _window_values(self, run: str, values: np.ndarray) -> np.ndarray:
        t0, t1 = self.results[run].window
        d = self.data[run]
        return values[(d.time >= t0) & (d.time <= t1)]


def run_study(out: Path, params: RigParameters | None = None,
              duration: float = DURATION, log=print) -> Study:
    """Everything `gear-whine reproduce` does but the report text."""
    params = params or RigParameters()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputFileError(f"--out {out}: exists and is not a directory")
    if out.exists() and any(out.iterdir()):
        raise InputFileError(f"--out {out}: exists and is not empty")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputFileError(f"--out {out}: parent directory does not exist")
    start = time.perf_counter()
    (out / "secondary_paths").mkdir(parents=True, exist_ok=True)
    (out / "bags").mkdir(exist_ok=True)
    log("identifying the secondary paths (chirp 50-1000 Hz, H1, baseline subtracted)")
    settings = ChirpSettings()
    signals = tuple(CONTROLLERS.values())
    paths = identify(params, settings=settings, signals=signals, transport=STUDY)
    dwell_check = []
    for controller, signal in CONTROLLERS.items():
        paths[signal].save(out / "secondary_paths" / f"secondary_path_{signal}.csv",
                           comment=describe(params, settings, STUDY))
        for order in (1, 2, 3):
            h1 = paths[signal](order * params.mesh_frequency)
            dwell = sine_dwell(params, signal, order, transport=STUDY)
            dwell_check.append((signal, order, 20 * math.log10(abs(h1) / abs(dwell)),
                                math.degrees(np.angle(h1 / dwell))))
        log(f"  {controller}: {signal}")
    window = (duration - analysis.WINDOW, duration)
    data, walls = _runs(params, paths, duration, out / "bags", STUDY, log)
    results = {run: analysis.analyse(data[run], *window) for run in RUNS}
    for run in RUNS[1:]:
        analysis.figures({"baseline": data["baseline"], run: data[run]},
                         {"baseline": window, run: window}, out / "figures" / run)
    log("block transport (identifying its harmonic-command paths first)")
    harmonic = identify(params, settings=settings, signals=signals, transport=BLOCKS)
    for signal in signals:
        harmonic[signal].save(out / "secondary_paths" /
                              f"secondary_path_harmonic_{signal}.csv",
                              comment=describe(params, settings, BLOCKS))
    blocks, _ = _runs(params, harmonic, duration, out / "bags" / "blocks", BLOCKS, log)
    comparison = compare_transports({STUDY.transport: data, BLOCKS.transport: blocks},
                                    window)
    log("beyond the paper: the realistic rig of config/realistic.yaml")
    preset = load_preset()
    beyond = measure({"cases": [preset]}, preset, params, log=lambda *_: None)
    log("beyond the paper: controller D's mesh-force estimate against the truth")
    virtual = virtual_sensing.measure(out / "bags" / "virtual_sensing", params, log)
    return Study(params, results, data, dwell_check, time.perf_counter() - start, walls,
                 comparison, beyond, virtual)


def _runs(params: RigParameters, paths: dict, duration: float, bags: Path,
          transport: Transport, log) -> tuple[dict[str, analysis.BagData], dict[str, float]]:
    """Baseline, A, B, C and D recorded under `bags`, loaded; and their wall times."""
    data, walls = {}, {}
    bags.mkdir(exist_ok=True)
    for run in RUNS:
        control = None
        if run != "baseline":
            signal = CONTROLLERS[run]
            control = Control(FxlmsConfig(error_signal=signal), paths[signal],
                              start_time=CONTROL_START)
        bag = bags / run
        result = simulate(params, duration, out=bag, progress=False, keep_rows=False,
                          control=control, transport=transport)
        walls[run] = result.wall_time
        if result.controller is not None and result.controller.diverged:
            log(f"  {run}: the FxLMS diverged and was faded out")
        data[run] = analysis.load(bag, params.teeth_gear)
        log(f"  {run} ({transport.transport}): simulated {duration:g} s in "
            f"{result.wall_time:.2f} s")
    return data, walls


ERROR_LABELS = {controller: own_label(controller) for controller in CONTROLLERS}


def compare_transports(runs: dict[str, dict[str, analysis.BagData]],
                       window: tuple[float, float]) -> TransportComparison:
    """Each controller's own error against its transport's baseline: attenuation over
    the window, convergence by the what-if's measure (blocks of 2 mesh periods)."""
    attenuation, convergence = {}, {}
    for transport, data in runs.items():
        base = data["baseline"]
        before = analysis.analyse(base, *window)
        for run in RUNS[1:]:
            label, d = ERROR_LABELS[run], data[run]
            after = analysis.analyse(d, *window)
            attenuation[run, transport] = 20 * np.log10(before.orders[label]
                                                        / after.orders[label])
            on = d.time >= CONTROL_START
            times, residual = residual_envelope(d.time[on], d.theta_gear[on], d.teeth_gear,
                                                base.signals[label][on],
                                                d.signals[label][on], analysis.ORDERS)
            each = [settled(times, residual[:, i], CONTROL_START)
                    for i in range(len(analysis.ORDERS))]
            convergence[run, transport] = None if None in each else max(each)
    return TransportComparison(attenuation, convergence)


SIGNAL_NAMES = {
    "theta_g_ddot": "gear angular acc. theta_g''",
    "theta_p_ddot": "pinion angular acc. theta_p''",
    "y_g_ddot": "drive-shaft LOA y_g''",
    "y_p_ddot": "driven-shaft LOA y_p''",
    "x_g_ddot": "drive-shaft PLOA x_g''",
    "x_p_ddot": "driven-shaft PLOA x_p''",
}


def report(study: Study) -> str:
    """report.md: the table, the dwell check, then the paper's findings one by one."""
    s = study
    lines = [
        "# The paper's study, measured",
        "",
        f"Operating point: mesh frequency {s.params.mesh_frequency:g} Hz, load "
        f"{s.params.load_torque:g} N m, sensor and control rate {s.params.sensor_rate:g} Hz, "
        f"RK4 step {s.params.step:.4g} s, samples transport (a torque-ripple sample held over "
        f"each period, the paper's timing). Each run lasts {DURATION:g} s; the FxLMS "
        f"(orders 1-3, step size 20 1/s, i.e. a time constant of 0.1 s) switches on at "
        f"{CONTROL_START:g} s; every figure is taken over "
        f"{s.results['baseline'].window[0]:g}-{s.results['baseline'].window[1]:g} s, "
        "from the recorded bags. Order amplitudes: demodulation by the encoder's mesh "
        "phase over whole mesh periods (the measure the FxLMS minimises). Attenuations "
        "beyond about 40 dB depend on the measure: fixed-frequency FFT bins or resampling "
        "to uniform angle give smaller numbers there (for B's y_g'' about 40-60 dB and "
        "25-55 dB), and beyond about 100 dB they are the numerical floor of a deterministic "
        "simulation; read them as 'removed'.",
        "",
        "## Results",
        "",
        "Attenuation [dB] at mesh orders 1 / 2 / 3 (positive = reduced), and changes "
        "against the baseline:",
        "",
        "| | controller A | controller B | controller C | controller D (beyond) |",
        "|---|---|---|---|---|",
        "| error signal | " + " | ".join(f"`{CONTROLLERS[r]}`" for r in RUNS[1:]) + " |",
    ]
    for label, name in SIGNAL_NAMES.items():
        cells = [" / ".join(f"{a:.1f}" for a in s.attenuation(r, label)) for r in RUNS[1:]]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    for name, what in (("transmission_error_pp", "TE peak-to-peak"),
                       ("normal_force_std", "F_N fluctuation (rms)"),
                       ("friction_loss_mean", "friction power loss")):
        lines.append(f"| {what} | " + " | ".join(f"{s.change(r, name):+.1f} %"
                                                  for r in RUNS[1:]) + " |")
    lines.append("| TE at orders 1 / 2 / 3 | " + " | ".join(
        " / ".join(f"{a:.1f}" for a in s.te_attenuation(r)) + " dB" for r in RUNS[1:]) + " |")
    lines.append("| F_N at orders 1 / 2 / 3 | " + " | ".join(
        " / ".join(f"{a:.1f}" for a in s.force_attenuation(r)) + " dB" for r in RUNS[1:])
        + " |")
    lines.append("| corr(torque ripple, K_m(t)) at orders 1-3 | " + " | ".join(
        f"{s.results[r].ripple_km_correlation:+.2f}" for r in RUNS[1:]) + " |")
    lines.append("| corr(torque ripple, F_N(t)) at orders 1-3 | " + " | ".join(
        f"{s.results[r].ripple_fn_correlation:+.2f}" for r in RUNS[1:]) + " |")
    lines.append("| torque ripple peak-to-peak | " + " | ".join(
        f"{np.ptp(s._window_values(r, s.data[r].torque_ripple)):.2f} N m"
        for r in RUNS[1:]) + " |")
    base = s.results["baseline"]
    lines += [
        "",
        f"Baseline: TE peak-to-peak {base.transmission_error_pp * 1e6:.3f} um, F_N "
        f"fluctuation {base.normal_force_std:.2f} N rms ({base.normal_force_pp:.1f} N p-p), "
        f"friction loss {base.friction_loss_mean:.4f} W, steady torque about "
        f"{float(np.mean(s.data['baseline'].steady_torque)):.2f} N m.",
        "",
        "Secondary paths: H1 from the chirp against a sine dwell locked to the mesh phase "
        "(magnitude / phase difference):",
        "",
        "| error signal | order 1 | order 2 | order 3 |",
        "|---|---|---|---|",
    ]
    by_signal: dict[str, list[str]] = {}
    for signal, _order, db, deg in s.dwell_check:
        by_signal.setdefault(signal, []).append(f"{db:+.3f} dB, {deg:+.2f} deg")
    lines += [f"| `{sig}` | " + " | ".join(cells) + " |" for sig, cells in by_signal.items()]
    if s.transports is not None:
        lines += ["", *transport_table(s.transports, s.results["baseline"].window)]
    lines += ["", "Figures: `figures/A|B|C|D/psd.png` (PSDs, Figs. 7-9 a-d and 10 a/c/e) "
              "and `figures/A|B|C|D/time.png` (TE, F_N, torque ripple with K_m, friction "
              "loss; Figs. 6, 7-9 e-f, 10 b/d/f).", "", "## Against the paper's findings", ""]
    lines += [f"{i}. {text}" for i, text in enumerate(findings(s), start=1)]
    if s.beyond is not None:
        lines += ["", *beyond_the_paper(s.beyond)]
    if s.virtual is not None:
        lines += ["", *virtual_sensing_section(s.virtual)]
    lines += ["", f"Wall time of the study: {s.wall_time:.1f} s."]
    return "\n".join(lines) + "\n"


def beyond_the_paper(rig: Robustness) -> list[str]:
    """The realistic rig's row: what the controllers keep with real sensors and drive."""
    return [
        "## Beyond the paper: a realistic rig",
        "",
        "The same controllers on config/realistic.yaml's rig: a 20-bit sin/cos encoder, "
        "IEPE accelerometers of 50 ug/sqrt(Hz), angular accelerometers, a 24-bit DAQ, an "
        "inverter with a 1.5 kHz current loop and 144 us of delay, the tables identified "
        "on that rig and then 10 % / 10 deg off. Block transport, 4 s runs measured over "
        "1.5-4 s by averaged order levels with the noise floor taken out (>=: the "
        "residual is at the sensors' floor, the attenuation a bound):",
        "",
        "| controller | own error | attenuation [dB], orders 1 / 2 / 3 | y_g'' [dB] |",
        "|---|---|---|---|",
        *(f"| {c} | `{OWN[c]}` | {cell(rig, 'preset', c, OWN[c])} | "
          f"{cell(rig, 'preset', c, WHINE)} |" for c in CONTROLLERS),
        "",
        "What limits them is the sensors' noise floor, not the controller: the paper's "
        "60-140 dB become what the instrumentation can show. `gear-whine robustness` "
        "takes the non-idealities one by one, sweeps encoder resolution, accelerometer "
        "noise and the secondary path's phase error.",
    ]


def virtual_sensing_section(figures: dict) -> list[str]:
    """Controller D: its estimate against /rig/mesh's truth, and F_N with D and B."""
    return [
        "## Beyond the paper: controller D, a virtual sensor of the mesh force",
        "",
        "D's error signal is the dynamic mesh force F_N estimated from the two bearing "
        "accelerometers: each bearing's line-of-action equation (eqs. 6, 8) inverted, "
        "the two averaged (`control/mesh_force_estimator.py`). The truth is /rig/mesh's "
        "F_N through the accelerometers' sampling window. Block transport, 4 s runs over "
        f"{virtual_sensing.WINDOW[0]:g}-{virtual_sensing.WINDOW[1]:g} s; estimate and vector "
        "error in the uncontrolled run, attenuations against it, orders 1 / 2 / 3:",
        "",
        *virtual_sensing.table(figures),
        "",
        "D drives its own estimate down by far more than it drives F_N: what remains of "
        "F_N is the estimate's own error (the vector error column), which no controller "
        "on that estimate can remove. B, whose error is one bearing's acceleration, "
        "leaves less of F_N here on the ideal rig; on the realistic rig the two "
        "accelerometers' noise averages in D.",
    ]


def transport_table(c: TransportComparison, window: tuple[float, float]) -> list[str]:
    """The second table: samples against blocks transport, controller by controller."""
    def cell(run: str, transport: str) -> str:
        att = " / ".join(f"{a:.1f}" for a in c.attenuation[run, transport])
        t = c.convergence[run, transport]
        return f"{att} dB, {'never' if t is None else f'{t:.3f} s'}"

    lines = [
        "## Samples against blocks transport",
        "",
        f"Each controller's own error signal at orders 1 / 2 / 3 over {window[0]:g}-"
        f"{window[1]:g} s against the baseline of the same transport, and the time from "
        "switching on until every order stays below -20 dB (over blocks of 2 mesh "
        f"periods). Blocks: {BLOCKS.block_size} samples per block, the PID once per block, "
        "the ripple synthesised by the motor at every physics step from the coefficients "
        "the FxLMS sends after each block (its weights' mean over the last mesh period, "
        "ramped in across the next block), with the harmonic-command path's own table "
        "(`secondary_paths/secondary_path_harmonic_*.csv`).",
        "",
        "| controller | error signal | samples | blocks |",
        "|---|---|---|---|",
    ]
    lines += [f"| {run} | `{CONTROLLERS[run]}` | {cell(run, STUDY.transport)} | "
              f"{cell(run, BLOCKS.transport)} |" for run in RUNS[1:]]
    return lines


def _mean(values: np.ndarray) -> float:
    return float(np.mean(values))


AGREES, PARTLY, DISAGREES = "**Agrees.**", "**Agrees in part.**", "**Disagrees.**"


def findings(s: Study) -> list[str]:
    """The paper's findings (docs/model.md), each with the measured verdict and why."""
    a_own = s.attenuation("A", "theta_g_ddot")
    a_loa = np.concatenate([s.attenuation("A", "y_g_ddot"), s.attenuation("A", "y_p_ddot")])
    b_loa = np.concatenate([s.attenuation("B", "y_g_ddot"), s.attenuation("B", "y_p_ddot")])
    c_loa = np.concatenate([s.attenuation("C", "y_g_ddot"), s.attenuation("C", "y_p_ddot")])
    ploa = np.concatenate([s.attenuation(r, f"x_{k}_ddot") for r in PAPER_CONTROLLERS
                           for k in "gp"])
    te = {r: s.change(r, "transmission_error_pp") for r in PAPER_CONTROLLERS}
    fn_rms = s.change("B", "normal_force_std")
    fn_orders = s.force_attenuation("B")
    loss = {r: s.change(r, "friction_loss_mean") for r in PAPER_CONTROLLERS}
    corr_km = {r: s.results[r].ripple_km_correlation for r in PAPER_CONTROLLERS}
    corr_fn_a = s.results["A"].ripple_fn_correlation
    corr_bc = s.ripple_correlation("B", "C")
    out = []

    out.append(
        f"*A cancels the gear's angular vibration at orders 1-3.* "
        f"{AGREES if min(a_own) >= 20 else DISAGREES} theta_g'' falls by "
        f"{min(a_own):.0f}-{max(a_own):.0f} dB (i.e. it is removed): it is A's own error.")

    te_a = s.te_attenuation("A")
    verdict = AGREES if te["A"] < -10 else PARTLY if te["A"] < 0 else DISAGREES
    out.append(
        f"*A reduces the TE peak-to-peak.* {verdict} TE p-p changes by {te['A']:+.1f} %, the "
        "TE at orders 1-3 by " + " / ".join(f"{-a:+.1f}" for a in te_a) + " dB. The TE's "
        "peak-to-peak here is set by the steps where a pair enters or leaves contact (K_m "
        "jumps by about 45 %), content far above order 3 that the ripple does not touch.")

    grows = min(a_loa) < -3.0
    verdict = (DISAGREES if grows or max(a_loa) >= 6 else AGREES)
    out.append(
        f"*A attenuates the LOA shaft accelerations only a little.* {verdict} y_g'' and "
        f"y_p'' change by {min(a_loa):+.1f} to {max(a_loa):+.1f} dB"
        + (": A gives no attenuation, as the paper's point is, but here the LOA vibration "
           "grows. A supplies the torque the mesh force takes from the gear (eq. 2), so "
           "the mesh force's fluctuation at the orders grows with it (see F_N at the "
           "orders), and that force drives both bearings (eqs. 6, 8)." if grows else "."))

    out.append(
        f"*A's torque ripple follows K_m(t).* {AGREES if corr_km['A'] > 0.5 else DISAGREES} "
        f"At orders 1-3 the correlation of A's ripple with K_m(t) is {corr_km['A']:+.2f}, "
        f"with the normal force F_N(t) {corr_fn_a:+.2f}: A's ripple follows the mesh force "
        "that it compensates at the gear (eq. 2), and in this model F_N's low orders are "
        "not in phase with K_m's. B's and C's ripples are the ones that follow K_m here "
        f"({corr_km['B']:+.2f}, {corr_km['C']:+.2f}), as eq. 22 says of a ripple that holds "
        "the mesh deflection and force steady.")

    out.append(
        f"*B removes the LOA vibration of both shafts at the targeted orders.* "
        f"{AGREES if min(b_loa) >= 20 else PARTLY} y_g'' (its error) and y_p'' fall by "
        f"{min(b_loa):.0f}-{max(b_loa):.0f} dB: both bearings are driven by the same normal "
        "force (eqs. 6, 8).")

    verdict = (DISAGREES if te["B"] <= te["A"] else PARTLY if te["B"] >= 0 else AGREES)
    out.append(
        f"*B reduces the TE peak-to-peak less than A.* {verdict} TE p-p changes by "
        f"{te['B']:+.1f} % with B and {te['A']:+.1f} % with A"
        + (": B does not reduce it at all." if te["B"] >= 0 else "."))

    out.append(
        f"*B flattens the normal-force fluctuation.* "
        f"{AGREES if min(fn_orders) >= 20 and fn_rms < -10 else PARTLY} At orders 1-3 F_N "
        "falls by "
        + " / ".join(f"{a:.0f}" for a in fn_orders)
        + f" dB; its rms over all frequencies changes by only {fn_rms:+.1f} %, because most "
        "of F_N's fluctuation is in the steps at the contact-zone boundaries (higher "
        "orders), which no ripple at orders 1-3 can flatten.")

    out.append(
        f"*C is more effective than A on y_g'' and y_p''.* "
        f"{AGREES if _mean(c_loa) > _mean(a_loa) else DISAGREES} Mean attenuation over "
        f"orders 1-3 of both shafts: C {_mean(c_loa):+.1f} dB, A {_mean(a_loa):+.1f} dB; F_N at "
        "the orders: C " + " / ".join(f"{a:+.0f}" for a in s.force_attenuation("C"))
        + " dB, A " + " / ".join(f"{a:+.0f}" for a in s.force_attenuation("A"))
        + " dB. Holding the pinion's angular acceleration (C) reduces the mesh force at the "
        "orders (eq. 3: the pinion is driven by r_bp F_N against its load shaft), the force "
        "that also drives the bearings; holding the gear's (A) raises it.")

    out.append(
        f"*C's torque profile resembles B's.* {AGREES if corr_bc > 0.7 else DISAGREES} The "
        f"correlation of the two ripples over the window is {corr_bc:+.2f}.")

    out.append(
        f"*No controller changes the PLOA vibration noticeably.* "
        f"{AGREES if bool(np.all(np.abs(ploa) < 3)) else DISAGREES} x_g'' and x_p'' change "
        f"by {ploa.min():+.2f} to {ploa.max():+.2f} dB: they are driven by the sliding "
        "friction, whose force follows the load share and the sliding direction (reversing "
        "at the pitch point), both set by the geometry, not by the ripple.")

    out.append(
        f"*No controller changes the friction power loss noticeably.* "
        f"{AGREES if bool(all(abs(v) < 2 for v in loss.values())) else DISAGREES} The loss "
        "changes by " + ", ".join(f"{r} {v:+.2f} %" for r, v in loss.items())
        + ": the ripple moves the normal force by a few newtons at the orders; the mean "
        "load, and with it mu F |V_s|, stays.")
    return out


def write(study: Study, out: Path) -> Path:
    path = Path(out) / "report.md"
    path.write_text(report(study))
    return path
