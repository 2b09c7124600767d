"""Secondary-path tables: round trip, interpolation, and clear errors for bad files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.control.secondary_path import SecondaryPath, load_secondary_path
from gear_whine_ros.core.errors import InputFileError


def _path() -> SecondaryPath:
    f = np.array([100.0, 200.0, 300.0])
    return SecondaryPath(f, np.array([1 + 1j, 2 - 1j, -0.5 + 0j]), "gear_bearing_loa",
                         coherence=np.array([0.99, 1.0, 0.98]))


def test_round_trip(tmp_path: Path) -> None:
    file = tmp_path / "s.csv"
    _path().save(file, comment="operating point: 200 Hz, 20 N m")
    back = load_secondary_path(file)
    assert back.error_signal == "gear_bearing_loa"
    np.testing.assert_allclose(back.gain, _path().gain, rtol=1e-11)
    np.testing.assert_allclose(back.coherence, _path().coherence)


def test_linear_interpolation_of_real_and_imaginary_parts() -> None:
    assert _path()(150.0) == pytest.approx(1.5 + 0j)
    assert _path()(250.0) == pytest.approx(0.75 - 0.5j)


@pytest.mark.parametrize(("text", "message"), [
    ("# error_signal: x\nfrequency_hz,re,im\n1,2,3\n4,5,6\n", "missing column(s) real, imag"),
    ("frequency_hz,real,imag\n1,2,3\n4,5,6\n", "missing '# error_signal: NAME' line"),
    ("# error_signal: x\nfrequency_hz,real,imag\n1,2,3\n", "at least 2 rows"),
    ("# error_signal: x\nfrequency_hz,real,imag\n1,2,3\n4,a,6\n", "line 4 is not numeric"),
    ("# error_signal: x\nfrequency_hz,real,imag\n1,2,3\n4,5\n", "line 4 has 2 values"),
    ("# error_signal: x\nfrequency_hz,real,imag\n4,2,3\n1,5,6\n", "increasing"),
])
def test_bad_files_name_the_file_and_the_problem(tmp_path: Path, text: str,
                                                 message: str) -> None:
    file = tmp_path / "bad.csv"
    file.write_text(text)
    with pytest.raises(InputFileError, match=r"bad\.csv") as info:
        load_secondary_path(file)
    assert message in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputFileError, match="cannot read"):
        load_secondary_path(tmp_path / "none.csv")
