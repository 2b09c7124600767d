"""The robustness study's report and figures (DIR/report.md, DIR/figures/*.png).

Levels in dB against stated references: accelerations re 1 um/s^2, angular
accelerations re 1 rad/s^2 (densities per sqrt(Hz)), with the noise floor drawn.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis
from gear_whine_ros.studies.robustness import (
    CONTROLLER_NAMES,
    DURATION,
    OWN,
    SEGMENT_PERIODS,
    WHINE,
    WINDOW_START,
    Robustness,
    noise_floor,
    quantisation_floor,
)

REFERENCES = analysis.DB_REFERENCES
UNITS = analysis.UNITS
NEEDED_DB = 20.0  # the encoder sweep's question: the resolution for this on every order


def cell(study: Robustness, rig: str, controller: str, label: str) -> str:
    """Attenuation at orders 1-3 as 'a / b / c' dB; '>=' where at the floor."""
    run = study.runs[rig, controller]
    att, at_floor = study.attenuation(rig, controller, label)
    text = " / ".join(f"{'>=' if f else ''}{a:.1f}" for a, f in zip(att, at_floor,
                                                                     strict=True))
    return text + (" (diverged, faded)" if run.diverged else "")


def _table(study: Robustness, rigs: list[str], label_of) -> list[str]:
    head = " | ".join(f"{c}: {label_of(c)}" for c in CONTROLLER_NAMES)
    lines = [f"| rig | {head} |", "|---|" + "---|" * len(CONTROLLER_NAMES)]
    for rig in rigs:
        lines.append(f"| {rig} | " + " | ".join(cell(study, rig, c, label_of(c))
                                               for c in CONTROLLER_NAMES) + " |")
    return lines


def needed_resolution(study: Robustness, controller: str) -> int | None:
    """The fewest encoder counts (of the sweep) from which on the controller's own error
    stays >= NEEDED_DB at every order; None if none does."""
    found = None
    for rig in reversed(study.groups["encoder"]):
        att, _ = study.attenuation(rig, controller, OWN[controller])
        if np.all(att >= NEEDED_DB) and not study.runs[rig, controller].diverged:
            found = study.rigs[rig].sensors.encoder_counts
        else:
            break
    return found


def phase_margin(study: Robustness, controller: str) -> tuple[float | None, float | None]:
    """(largest phase error that converged, smallest that was detected diverged) [deg]."""
    converged = diverged = None
    for rig in study.groups["phase"]:
        deg = study.rigs[rig].path_phase_error
        run = study.runs[rig, controller]
        if run.convergence is not None and not run.diverged:
            converged = float(deg)
        if run.diverged and diverged is None:
            diverged = float(deg)
    return converged, diverged


def report(study: Robustness, params: RigParameters | None = None) -> str:
    params = params or RigParameters()
    period = params.sensor_period
    segment = SEGMENT_PERIODS / params.mesh_frequency
    preset = study.preset
    lines = [
        "# Robustness: what a real rig costs controllers A, B and C",
        "",
        f"Every run: {DURATION:g} s offline (block transport), the FxLMS on at 0.5 s, "
        f"measured over {WINDOW_START:g}-{DURATION:g} s from what the rig's sensors give. "
        f"Order levels are RMS-averaged over segments of {SEGMENT_PERIODS} mesh periods "
        f"({segment * 1e3:.0f} ms, Hann), the noise floor (the median of the bins between "
        "the orders in the uncontrolled run) taken out; a controlled level at that floor "
        "gives an attenuation marked >=, a lower bound: the residual has gone into the "
        "sensors' noise. Attenuation in dB at orders 1 / 2 / 3 against the same rig "
        "without control. Each case identifies its own secondary-path tables on its own "
        "rig (the identification's chirp), so the inverter and the sensors' gains are "
        "in them; the sweeps use the ideal rig's tables.",
        "",
        "## The non-idealities one by one (config/realistic.yaml's groups)",
        "",
        "Each controller's own error:",
        "",
        *_table(study, study.groups["cases"], lambda c: OWN[c]),
        "",
        "The whine, y_g'' at the drive-shaft bearing, under each controller:",
        "",
        *_table(study, study.groups["cases"], lambda c: WHINE),
        "",
        *_case_findings(study, segment),
        "",
    ]
    if "encoder" in study.groups:
        lines += _encoder_section(study, params, period, segment)
    if "noise" in study.groups:
        lines += _noise_section(study, segment)
    if "phase" in study.groups:
        lines += _phase_section(study)
    lines += ["## The same rig, another draw of the noise", "",
              *_seed_findings(study), "",
              "## Figures", "",
              "- `figures/encoder.png`, `figures/noise.png`, `figures/phase.png`: the "
              "attenuation of each controller's own error against the sweep;",
              "- `figures/preset_psd.png`: PSDs of y_g'' (dB re 1 um/s^2/sqrt(Hz)) and "
              "theta_g'' (dB re 1 rad/s^2/sqrt(Hz)) on the preset rig, without control "
              "and with B and A, the sensors' noise floor drawn from their density;",
              "- `figures/preset_orders.png`: the averaged order spectra (dB re 1 um/s^2 "
              "and 1 rad/s^2) with the floor.", "",
              f"Preset: `{_describe(preset)}`.", "",
              f"Wall time {study.wall_time:.1f} s for {len(study.runs)} runs and their "
              "identifications."]
    return "\n".join(lines) + "\n"


def _encoder_section(study: Robustness, params: RigParameters, period: float,
                     segment: float) -> list[str]:
    return [
        "## Encoder resolution",
        "",
        "The encoder's counts give the reference phase, the speed and (here) the angular "
        "accelerations, by the DAQ's second difference of the quantised angle: a count "
        "step q = 2 pi / counts appears as q / T^2 of angular acceleration "
        f"({2 * math.pi / 2**20 / period**2:.0f} rad/s^2 at 2^20 counts and T = "
        f"{period * 1e6:.0f} us), 6 dB per bit. B's error comes from the bearing "
        "accelerometer; only its reference phase and the speed see the counts.",
        "",
        *_table(study, study.groups["encoder"], lambda c: OWN[c]),
        "",
        *_encoder_findings(study, params, segment),
        "",
    ]


def _noise_section(study: Robustness, segment: float) -> list[str]:
    return [
        "## Accelerometer noise",
        "",
        "Bearing accelerometers of the density named, angular accelerometers of 6 times "
        "it (rad/s^2 per m/s^2: the preset's ratio). The floor an order bin carries is "
        "sqrt(2 G ENBW / segment) for a density G (ENBW 1.5 bins for Hann): the "
        "attenuation a controller can show ends where its residual meets it.",
        "",
        *_table(study, study.groups["noise"], lambda c: OWN[c]),
        "",
        *_noise_findings(study, segment),
        "",
    ]


def _phase_section(study: Robustness) -> list[str]:
    lines = [
        "## Secondary-path phase error",
        "",
        "The ideal rig with each controller's table turned by the phase error at every "
        "frequency. Convergence: the time from switching on until every order stays "
        "below -20 dB (blocks of mesh periods, as gear-whine whatif measures it).",
        "",
        "| phase error | " + " | ".join(f"{c}: {OWN[c]} [dB] | {c}: converged"
                                         for c in CONTROLLER_NAMES) + " |",
        "|---|" + "---|---|" * len(CONTROLLER_NAMES),
    ]
    for rig in study.groups["phase"]:
        row = []
        for c in CONTROLLER_NAMES:
            run = study.runs[rig, c]
            status = ("diverged: detected, faded" if run.diverged else
                      "no" if run.convergence is None else f"in {run.convergence:.2f} s")
            att, _ = study.attenuation(rig, c, OWN[c])
            row.append(" / ".join(f"{a:.1f}" for a in att) + f" | {status}")
        lines.append(f"| {rig} | " + " | ".join(row) + " |")
    return [*lines, "", *_phase_findings(study), ""]


def _describe(rig) -> str:
    return (f"encoder {rig.sensors.encoder_counts} counts, accelerometers "
            f"{rig.sensors.accelerometer_noise_density:g} m/s^2/sqrt(Hz), angular "
            f"accelerometers {rig.sensors.angular_accelerometer_noise_density:g} "
            f"rad/s^2/sqrt(Hz), ADC {rig.sensors.adc_bits} bits, current loop "
            f"{rig.inverter.current_loop_bandwidth:g} Hz, delay "
            f"{rig.inverter.inverter_delay * 1e6:g} us, path model "
            f"x{rig.path_gain_error:g} / {rig.path_phase_error:+g} deg")


def _case_findings(study: Robustness, segment: float) -> list[str]:
    density = study.preset.sensors.accelerometer_noise_density
    floor = noise_floor(density, segment)
    base = study.runs["preset", "baseline"].levels["y_g_ddot"].level()[0]
    limit = 20 * np.log10(base / floor)
    att, at_floor = study.attenuation("preset", "B", "y_g_ddot")
    return [
        f"- With the preset, B reduces y_g'' at orders 1-3 by "
        f"{' / '.join(f'{a:.1f}' for a in att)} dB"
        f"{' (at the floor)' if np.all(at_floor) else ''}. What limits it is the "
        f"accelerometers' noise: {density:g} m/s^2/sqrt(Hz) puts {floor:.2e} m/s^2 in an "
        f"order bin of {segment * 1e3:.0f} ms, and the uncontrolled orders are "
        f"{' / '.join(f'{b:.3g}' for b in base)} m/s^2: at most "
        f"{' / '.join(f'{x:.1f}' for x in limit)} dB can be shown (a longer segment "
        "lowers the floor, 3 dB per doubling).",
        "- The floor of an order bin in each uncontrolled run, which bounds what can be "
        "shown; the ideal rig's is the analysis's own (leakage of the strong higher "
        "orders), so its attenuations are bounds too:",
        "",
        "| rig | " + " | ".join(f"{label} [{UNITS[label]}]" for label in OWN.values())
        + " |",
        "|---|" + "---|" * len(OWN),
        *(f"| {rig} | " + " | ".join(
            f"{study.runs[rig, 'baseline'].levels[label].floor:.2e}"
            for label in OWN.values()) + " |" for rig in study.groups["cases"]),
    ]


def _encoder_findings(study: Robustness, params: RigParameters, segment: float
                      ) -> list[str]:
    lines = []
    for c in CONTROLLER_NAMES:
        need = needed_resolution(study, c)
        lines.append(f"- {c} reaches {NEEDED_DB:.0f} dB on its own error at every order "
                     + (f"from 2^{int(math.log2(need))} counts per revolution on."
                        if need else "at no resolution of the sweep."))
    lines += ["", "A's own error at orders 1 / 2 / 3 with the controller on, measured (the "
              "order bins' RMS level, noise included), against what the counts' "
              "quantisation alone puts in those bins (robustness.quantisation_floor: a white "
              "error through the second difference), in rad/s^2:", "",
              "| counts | q [rad] | q / T^2 [rad/s^2] | A's order levels, measured | "
              "quantisation floor, predicted | measured / predicted |",
              "|---|---|---|---|---|---|"]
    orders = np.asarray(analysis.ORDERS, dtype=float)
    for rig in study.groups["encoder"]:
        counts = study.rigs[rig].sensors.encoder_counts
        q = 2 * math.pi / counts
        measured = study.runs[rig, "A"].levels[OWN["A"]].measured
        predicted = np.array([quantisation_floor(counts, params.sensor_period,
                                                 h * params.mesh_frequency, segment)
                              for h in orders])
        lines.append(f"| 2^{round(math.log2(counts))} | {q:.3g} | "
                     f"{q / params.sensor_period**2:.3g} | "
                     + " / ".join(f"{m:.3g}" for m in measured) + " | "
                     + " / ".join(f"{p:.3g}" for p in predicted) + " | "
                     + " / ".join(f"{m / p:.2f}" for m, p in zip(measured, predicted,
                                                                  strict=True)) + " |")
    lines += ["", "Two more bits divide q by 4: the residual and the floor fall by 12 dB, "
              "which is why the angular-acceleration controllers need fine encoders. The "
              "count step reaches the error as q / T^2 (the DAQ's second difference over "
              "T^2); the second difference is a high-pass, 16 sin^4(pi f T) in power, so "
              "at the orders (f T = 0.02-0.06) the floor is 45-25 dB below the band's "
              "mean q^2 / (2 T^4) and rises 12 dB per octave of frequency. Where the "
              "measured level follows the prediction (ratio near 1) the encoder limits "
              "the controller; a ratio below 1 means the error is not white there (at a "
              "steady speed the increments alternate between two counts, a pattern the "
              "vibration only partly dithers), above 1 that something else (the "
              "controller's own residual, the other sensors) does. Below 2^14 counts the "
              "gear turns only a few counts per sample and the angular acceleration is "
              "mostly zeros and spikes of q / T^2: no controller on it works."]
    return lines


def _noise_findings(study: Robustness, segment: float) -> list[str]:
    lines = ["| density [m/s^2/sqrt(Hz)] | floor in an order bin, bearing [m/s^2] | "
             "B's largest showable attenuation at orders 1-3 [dB] |", "|---|---|---|"]
    for rig in study.groups["noise"]:
        density = study.rigs[rig].sensors.accelerometer_noise_density
        floor = noise_floor(density, segment)
        base = study.runs[rig, "baseline"].levels["y_g_ddot"].level()[0]
        lines.append(f"| {density:g} | {floor:.3g} | "
                     + " / ".join(f"{20 * np.log10(max(b / floor, 1.0)):.1f}" for b in base)
                     + " |")
    return ["The floor each density implies, and the attenuation it leaves for B:", "",
            *lines]


def _phase_findings(study: Robustness) -> list[str]:
    lines = []
    for c in CONTROLLER_NAMES:
        converged, diverged = phase_margin(study, c)
        lines.append(f"- {c}: converges up to {converged:g} deg of phase error"
                     if converged is not None else f"- {c}: converges nowhere")
        lines[-1] += (f"; from {diverged:g} deg on the divergence is detected and the "
                      "ripple faded out." if diverged is not None else
                      "; no divergence detected in the sweep.")
    lines.append("- Theory: the FxLMS's gradient is turned by the model's phase error; "
                 "its projection on the true one, cos(error), is positive below 90 deg "
                 "(convergence, slower as it shrinks) and negative beyond (divergence). "
                 "Near the limit the leakage's bias and the slow convergence leave more "
                 "residual in the window.")
    return lines


def _seed_findings(study: Robustness) -> list[str]:
    if not study.groups.get("seed"):
        return []
    other = study.groups["seed"][0]
    lines = ["| controller | signal | seed " f"{study.preset.sensors.noise_seed} [dB] | "
             f"next seed [dB] | largest difference [dB] |", "|---|---|---|---|---|"]
    worst = 0.0
    for c in CONTROLLER_NAMES:
        for label in dict.fromkeys((OWN[c], WHINE)):
            a, _ = study.attenuation("preset", c, label)
            b, _ = study.attenuation(other, c, label)
            worst = max(worst, float(np.max(np.abs(a - b))))
            lines.append(f"| {c} | {label} | {cell(study, 'preset', c, label)} | "
                         f"{cell(study, other, c, label)} | {np.max(np.abs(a - b)):.2f} |")
    return [*lines, "", f"Largest difference between the two draws: {worst:.2f} dB."]


def figures(study: Robustness, out: Path, params: RigParameters | None = None
            ) -> list[Path]:
    """The sweeps' figures and the preset's spectra (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    params = params or RigParameters()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    sweeps = (("encoder", lambda r: r.sensors.encoder_counts,
               "encoder counts per revolution", "log2"),
              ("noise", lambda r: r.sensors.accelerometer_noise_density,
               "bearing accelerometer noise density [m/s^2/sqrt(Hz)] (angular: 6x in "
               "rad/s^2)", "log"),
              ("phase", lambda r: r.path_phase_error,
               "phase error of the secondary-path model [deg]", "linear"))
    for group, x_of, xlabel, scale in sweeps:
        if group not in study.groups:
            continue
        xs = [x_of(study.rigs[r]) for r in study.groups[group]]
        fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), sharey=True)
        for ax, c in zip(axes, CONTROLLER_NAMES, strict=True):
            atts = np.array([study.attenuation(r, c, OWN[c])[0]
                             for r in study.groups[group]])
            for i in range(atts.shape[1]):
                ax.plot(xs, atts[:, i], "o-", label=f"order {i + 1}")
            diverged = [x for x, r in zip(xs, study.groups[group], strict=True)
                        if study.runs[r, c].diverged]
            if diverged:
                ax.plot(diverged, np.zeros(len(diverged)), "kx", ms=9,
                        label="diverged: detected, faded")
            if scale == "log2":
                ax.set_xscale("log", base=2)
            elif scale == "log":
                ax.set_xscale("log")
            if group == "phase":
                ax.axvline(90, color="grey", ls=":")
            ax.axhline(NEEDED_DB, color="grey", ls="--", lw=0.8)
            ax.set_title(f"{c}: {OWN[c]}")
            ax.set_xlabel(xlabel)
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("attenuation [dB] (to the floor: a bound)")
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        written.append(analysis.save_figure(fig, out / f"{group}.png", plt))
    if study.spectra:
        written += _spectra(study, out, params, plt)
    return written


def _spectra(study: Robustness, out: Path, params: RigParameters, plt) -> list[Path]:
    """The preset's PSDs and averaged order spectra: the same panels (no control and the
    controller, the floor the sensors' density implies), two ways of taking a spectrum."""
    sensors = study.preset.sensors
    densities = {"y_g_ddot": sensors.accelerometer_noise_density,
                 "theta_g_ddot": sensors.angular_accelerometer_noise_density}
    segment = SEGMENT_PERIODS / params.mesh_frequency

    def psd(run: str, label: str) -> tuple[np.ndarray, np.ndarray]:
        f, p = analysis.psd(study.spectra[run][label], params.sensor_rate)
        return f, np.sqrt(p)  # [unit/sqrt(Hz)]

    def orders(run: str, label: str) -> tuple[np.ndarray, np.ndarray]:
        return analysis.order_spectrum(study.spectra[run]["theta"], study.spectra[run][label],
                                       params.teeth_gear)

    kinds = (  # file, spectrum, floor of a density and its legend, title, x axis and its
        #        span, y unit, line style
        ("preset_psd.png", psd, lambda d: (d, f"sensor noise floor ({d:g} /sqrt(Hz))"),
         "PSD of {label} on the preset rig", "frequency [Hz]", (0, 1000), "/sqrt(Hz)", "-"),
        ("preset_orders.png", orders,
         lambda d: (noise_floor(d, segment), "floor of an order bin"),
         "Averaged order spectrum of {label} on the preset rig "
         f"({SEGMENT_PERIODS}-period Hann segments)", "mesh order", None, "", ".-"),
    )
    written = []
    for name, spectrum, floor, title, xlabel, span, per, style in kinds:
        fig, axes = plt.subplots(2, 1, figsize=(10, 8))
        for ax, (label, controller) in zip(axes, (("y_g_ddot", "B"), ("theta_g_ddot", "A")),
                                           strict=True):
            ref, ref_name = REFERENCES[UNITS[label]]
            for run in ("baseline", controller):
                x, amplitude = spectrum(run, label)
                ax.plot(x, 20 * np.log10(np.maximum(amplitude, 1e-300) / ref), style, lw=0.8,
                        label="no control" if run == "baseline" else controller)
            if densities[label]:
                level, legend = floor(densities[label])
                ax.axhline(20 * np.log10(level / ref), color="k", ls="--", lw=0.9,
                           label=legend)
            if span is not None:
                ax.set_xlim(*span)
            ax.set_title(title.format(label=label))
            ax.set_xlabel(xlabel)
            ax.set_ylabel(f"dB re {ref_name}{per}")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        written.append(analysis.save_figure(fig, out / name, plt))
    return written


def write(study: Robustness, out: Path, params: RigParameters | None = None) -> Path:
    """DIR/report.md and DIR/figures/."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputFileError(f"--out {out}: cannot create: {exc.strerror}") from None
    figures(study, out / "figures", params)
    path = out / "report.md"
    path.write_text(report(study, params))
    return path
