"""Where the package's shipped files are: the source tree's config/, or the ROS share dir."""

from __future__ import annotations

from pathlib import Path

from gear_whine_ros.core.errors import InputFileError

PACKAGE = "gear_whine_ros"


def config_dir() -> Path:
    """config/ beside the package in a checkout, else share/gear_whine_ros/config."""
    source = Path(__file__).resolve().parents[2] / "config"
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (ImportError, LookupError):
        raise InputFileError(
            f"cannot find the config directory of {PACKAGE} (neither {source} nor an "
            "ament index entry)"
        ) from None


def secondary_path_file(error_signal: str, blocks: bool = True,
                        directory: Path | None = None) -> Path:
    """The shipped secondary-path table of an error signal (default operating point),
    or its name in `directory`.

    blocks: the harmonic-command path (block transport: the motor synthesises the
    ripple, no command slot); else the per-sample command path (samples transport:
    a torque sample held over the next period, one period late).
    """
    kind = "harmonic_" if blocks else ""
    return (directory or config_dir()) / f"secondary_path_{kind}{error_signal}.csv"
