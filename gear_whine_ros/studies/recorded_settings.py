"""The settings a bag records (contract.run_config), as the analysis and the what-if use
them: the recorded value unless the command line gives one, which then says so."""

from __future__ import annotations

import warnings
from pathlib import Path

from gear_whine_ros.contract import run_config
from gear_whine_ros.physics.parameters import RigParameters


def rig_of(data: dict, bag: str | Path) -> dict | None:
    """The bag's /rig/config, None in a bag that records none (written before it existed)."""
    return run_config.recorded(data, run_config.RIG_CONFIG.name, f"bag {bag}")


def fxlms_of(data: dict, bag: str | Path) -> dict | None:
    """The bag's /fxlms/config, None in a bag without an FxLMS (a baseline)."""
    return run_config.recorded(data, run_config.FXLMS_CONFIG.name, f"bag {bag}")


def bearing_model(data: dict, bag: str | Path, rate: float) -> dict:
    """The rig settings the mesh-force estimate needs (bearing masses, stiffness,
    damping, sensor rate): the bag's, else the rig parameters' defaults at the bag's
    measured rate `rate` [Hz] (teeth_gear warns of the missing settings)."""
    return rig_of(data, bag) or {**run_config.rig_settings(RigParameters()),
                                 "sensor_rate": float(rate)}


def teeth_gear(data: dict, bag: str | Path, given: int | None) -> int:
    """z_g of a bag's run: `given` (a parameter file's) over the recorded one; a bag that
    records none falls back to the rig parameters' default, with a warning."""
    rig = rig_of(data, bag)
    recorded = None if rig is None else rig["teeth_gear"]
    if given is None and recorded is None:
        default = RigParameters().teeth_gear
        warnings.warn(f"bag {bag} records no {run_config.RIG_CONFIG.name}: teeth_gear "
                      f"{default} assumed (the rig parameters' default); give --config "
                      "with the run's parameter file", stacklevel=2)
        return default
    return pick("teeth_gear", given, recorded)


def pick(name: str, given: object, recorded: object, unit: str = "") -> object:
    """`given` if not None (said in one line when the bag records another), else `recorded`."""
    if given is None:
        return recorded
    if recorded is not None and given != recorded:
        shown = f" {unit}" if unit else ""
        print(f"{name} {given}{shown} from the command line, not the bag's {recorded}{shown}",
              flush=True)
    return given
