"""Secondary-path lookup table: complex gain from the torque ripple to an error signal.

The paper (Section 3, after Kuo) replaces the convolution of the reference with the
secondary-path impulse response by a complex multiplication with a table of S(f) at
discrete frequencies, linearly interpolated in between. The file is a CSV:

    # error_signal: gear_bearing_loa
    # unit: (m/s^2)/(N m)
    frequency_hz,real,imag[,coherence]
    50.0,1.2e-3,-4.0e-4,0.999
    ...

S includes everything between the torque command and the sampled error: the motor's
zero-order hold, the rig, the DAQ filter and the one-tick command delay.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.core.errors import InputFileError, read_text_file

REQUIRED_COLUMNS = ("frequency_hz", "real", "imag")


@dataclass(frozen=True)
class SecondaryPath:
    """S(f) at increasing frequencies [Hz], complex, for one error signal."""

    frequency: np.ndarray
    gain: np.ndarray  # complex, [error unit / (N m)]
    error_signal: str
    coherence: np.ndarray | None = None
    source: str = ""
    file: str = ""  # the table's file name ("" for one identified in memory)

    def __post_init__(self) -> None:
        f = np.asarray(self.frequency, dtype=float)
        if f.ndim != 1 or len(f) < 2 or not np.all(np.diff(f) > 0) or not np.all(np.isfinite(f)):
            raise ValueError("secondary path: frequencies must be finite and increasing (>= 2)")
        if np.shape(self.gain) != f.shape or not np.all(np.isfinite(self.gain)):
            raise ValueError("secondary path: one finite complex gain per frequency")

    def __call__(self, frequency: np.ndarray | float) -> np.ndarray:
        """S at the given frequencies [Hz], linear interpolation of real and imaginary parts."""
        f = np.asarray(frequency, dtype=float)
        return (np.interp(f, self.frequency, self.gain.real)
                + 1j * np.interp(f, self.frequency, self.gain.imag))

    def missing(self, frequencies: np.ndarray) -> list[float]:
        """The frequencies [Hz] the table does not cover (no extrapolation)."""
        return [float(f) for f in np.atleast_1d(frequencies)
                if not self.frequency[0] <= f <= self.frequency[-1]]

    def require(self, frequencies: np.ndarray, error_signal: str | None = None) -> None:
        """Raise a clear error if the table is for another signal or misses a frequency."""
        where = self.source or "secondary path"
        if error_signal is not None and error_signal != self.error_signal:
            raise InputFileError(
                f"{where}: is for error signal '{self.error_signal}', the controller uses "
                f"'{error_signal}'"
            )
        gap = self.missing(frequencies)
        if gap:
            raise InputFileError(
                f"{where}: covers {self.frequency[0]:g}-{self.frequency[-1]:g} Hz, the "
                f"targeted orders need {', '.join(f'{f:g}' for f in gap)} Hz"
            )

    def save(self, path: str | Path, comment: str = "") -> None:
        path = Path(path)
        lines = [f"# error_signal: {self.error_signal}"]
        lines += [f"# {line}" for line in comment.splitlines() if line]
        columns = list(REQUIRED_COLUMNS) + (["coherence"] if self.coherence is not None else [])
        lines.append(",".join(columns))
        for i, f in enumerate(self.frequency):
            row = [f"{f:.6f}", f"{self.gain[i].real:.12e}", f"{self.gain[i].imag:.12e}"]
            if self.coherence is not None:
                row.append(f"{self.coherence[i]:.6f}")
            lines.append(",".join(row))
        try:
            path.write_text("\n".join(lines) + "\n")
        except OSError as exc:
            raise InputFileError(f"secondary path {path}: cannot write: {exc.strerror}") from None


def load_secondary_path(path: str | Path) -> SecondaryPath:
    """Read a table written by :meth:`SecondaryPath.save` (or by hand, same format)."""
    path = Path(path)
    text = read_text_file(path, "secondary path")
    error_signal = ""
    header: list[str] | None = None
    rows: list[list[float]] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            if key.strip() == "error_signal":
                error_signal = value.strip()
            continue
        cells = [c.strip() for c in line.split(",")]
        if header is None:
            header = cells
            missing = [c for c in REQUIRED_COLUMNS if c not in header]
            if missing:
                raise InputFileError(
                    f"secondary path {path}: missing column(s) {', '.join(missing)} "
                    f"(header has {', '.join(header)}; needs {', '.join(REQUIRED_COLUMNS)})"
                )
            continue
        try:
            values = [float(c) for c in cells]
        except ValueError:
            raise InputFileError(f"secondary path {path}: line {number} is not numeric") from None
        if len(values) != len(header):
            raise InputFileError(
                f"secondary path {path}: line {number} has {len(values)} values for "
                f"{len(header)} columns"
            )
        rows.append(values)
    if header is None or len(rows) < 2:
        raise InputFileError(f"secondary path {path}: needs a header and at least 2 rows")
    if not error_signal:
        raise InputFileError(f"secondary path {path}: missing '# error_signal: NAME' line")
    data = np.asarray(rows)
    col = {name: i for i, name in enumerate(header)}
    try:
        return SecondaryPath(
            frequency=data[:, col["frequency_hz"]],
            gain=data[:, col["real"]] + 1j * data[:, col["imag"]],
            error_signal=error_signal,
            coherence=data[:, col["coherence"]] if "coherence" in col else None,
            source=f"secondary path {path}",
            file=Path(path).name,
        )
    except ValueError as exc:
        raise InputFileError(f"secondary path {path}: {exc}") from None


# The header line naming the command path a table holds (the transport it is for;
# identification writes it).
COMMAND_PATH = {True: "harmonic", False: "held samples"}


def command_path_of(path: str) -> bool | None:
    """True (harmonic) or False (held samples) from a table's header; None: not stated."""
    for line in read_text_file(Path(path), "secondary path").splitlines():
        if line.startswith("# command path:"):
            text = line.split(":", 1)[1].strip()
            return next((b for b, name in COMMAND_PATH.items() if text.startswith(name)),
                        None)
    return None


def command_path_mismatch(path: str, blocks: bool) -> str | None:
    """What is wrong if the table holds the other transport's command path (its phase is
    off by the hold), else None."""
    recorded = command_path_of(path)
    if recorded is None or recorded == blocks:
        return None
    kind = "harmonic" if recorded else "held-sample"
    return (f"secondary path {path} holds the {kind} command path, the run uses transport "
            f"{'blocks' if blocks else 'samples'}: its phase is off by the hold (identify "
            "one for this transport: gear-whine identify --transport)")
