"""Operating maps: a grid of operating points x controllers, each cell an offline run
analysed from its bag, on a Dask cluster (no ROS).

`gear-whine sweep --mesh-frequencies F [F ...] --loads L [L ...] --controllers C [C ...]
[--workers N | --scheduler ADDRESS | --serial] --out DIR` writes

    DIR/cells/f<F>_l<L>_<C>/bag, result.json   each cell: its bag and its figures
    DIR/results.csv      one row per cell and signal: mesh frequency, load, controller,
                         signal, attenuation at orders 1-3 [dB]
    DIR/heatmaps/<C>.png attenuation over the grid, a panel per signal

A cell is the pair of runs at one operating point: the uncontrolled baseline (the cell
with controller `none`, shared by the point's controllers) and the controlled run; its
attenuation is analysis.analyse's order amplitudes of the two bags over the same window.
Every cell is deterministic (the same parameters, the same samples), so a local cluster,
a remote one and a serial run give identical results. A cell whose result.json exists is
not run again: an interrupted sweep resumes where it stopped.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.studies import analysis

DURATION = 2.5  # [s] per run
CONTROL_START = 0.5  # [s]
WINDOW = (2.0, 2.5)  # [s] the analysis window (1.5 s after switching on)
# The paper's controllers (contract.error_signals.PAPER_CONTROLLERS): the map of the
# study's operating points; D is studied on its own (studies/virtual_sensing.py).
CONTROLLER_CHOICES = ("A", "B", "C")
BASELINE = "none"
RESULT = "result.json"


@dataclass(frozen=True)
class Cell:
    """One run of the grid: an operating point and a controller (or none)."""

    mesh_frequency: float  # [Hz]
    load: float  # [N m]
    controller: str  # A, B, C or none

    @property
    def name(self) -> str:
        return f"f{self.mesh_frequency:g}_l{self.load:g}_{self.controller}"


def grid(mesh_frequencies: Iterable[float], loads: Iterable[float],
         controllers: Iterable[str]) -> list[Cell]:
    """Every cell of the grid: each point's baseline, then its controllers."""
    mesh_frequencies, loads = list(mesh_frequencies), list(loads)
    controllers = list(dict.fromkeys(controllers))
    for c in controllers:
        if c not in CONTROLLER_CHOICES:
            raise ParameterError(f"--controllers {c!r}: not one of A, B, C")
    for name, values in (("--mesh-frequencies", mesh_frequencies), ("--loads", loads)):
        if not values or len(set(values)) != len(values):
            raise ParameterError(f"{name}: give one or more distinct values")
    return [Cell(f, load, c) for f in mesh_frequencies for load in loads
            for c in (BASELINE, *controllers)]


def check_cells(cells: list[Cell]) -> None:
    """Refuse, before anything runs, a cell the rig or its controller would refuse: its
    parameters, the PID's limits for its load, the FxLMS's table at its orders."""
    from gear_whine_ros.contract.error_signals import CONTROLLERS
    from gear_whine_ros.control.fxlms import FxlmsConfig, FxlmsController
    from gear_whine_ros.control.pid import PidGains
    from gear_whine_ros.control.secondary_path import load_secondary_path
    from gear_whine_ros.core.resources import secondary_path_file
    from gear_whine_ros.physics.parameters import RigParameters

    gains = PidGains()
    for cell in cells:
        params = RigParameters.from_mapping({"mesh_frequency": cell.mesh_frequency,
                                             "load_torque": cell.load}, origin=cell.name)
        needed = cell.load * params.teeth_gear / params.teeth_pinion
        if not gains.output_min < needed < gains.output_max:
            raise ParameterError(f"cell {cell.name}: load {cell.load:g} N m needs {needed:.4g} "
                                 f"N m of drive torque, outside the PID's limits")
        if cell.controller != BASELINE:
            signal = CONTROLLERS[cell.controller]
            FxlmsController(FxlmsConfig(error_signal=signal),
                            load_secondary_path(secondary_path_file(signal, True)),
                            params.sensor_period, params.teeth_gear, cell.mesh_frequency)


def run_cell(cell: Cell, out: str) -> dict:
    """Run one cell into out/cells/<name>/ (its bag, then result.json) and return the
    result: the order amplitudes of every signal over WINDOW. Deterministic."""
    from gear_whine_ros.contract.error_signals import CONTROLLERS
    from gear_whine_ros.control.fxlms import FxlmsConfig
    from gear_whine_ros.control.secondary_path import load_secondary_path
    from gear_whine_ros.core.resources import secondary_path_file
    from gear_whine_ros.offline.simulate import Control, simulate
    from gear_whine_ros.physics.parameters import RigParameters
    from gear_whine_ros.rig.transport import Transport

    folder = Path(out) / "cells" / cell.name
    done = folder / RESULT
    if done.is_file():
        return json.loads(done.read_text())
    start = time.perf_counter()
    params = RigParameters(mesh_frequency=cell.mesh_frequency, load_torque=cell.load)
    control = None
    if cell.controller != BASELINE:
        signal = CONTROLLERS[cell.controller]
        control = Control(FxlmsConfig(error_signal=signal),
                          load_secondary_path(secondary_path_file(signal, True)),
                          start_time=CONTROL_START)
    bag = folder / "bag"
    if bag.exists():  # a cell interrupted while writing: run it again from the start
        for path in sorted(bag.rglob("*"), reverse=True):
            path.unlink() if path.is_file() else path.rmdir()
        bag.rmdir()
    folder.mkdir(parents=True, exist_ok=True)
    simulate(params, DURATION, out=bag, progress=False, keep_rows=False, control=control,
             transport=Transport())
    result = analysis.analyse(analysis.load(bag, params.teeth_gear), *WINDOW)
    record = {"mesh_frequency": cell.mesh_frequency, "load": cell.load,
              "controller": cell.controller,
              "orders": {label: [float(a) for a in amps]
                         for label, amps in result.orders.items()},
              "mesh_frequency_measured": result.mesh_frequency,
              "wall_time_s": time.perf_counter() - start}
    partial = done.with_suffix(".partial")
    partial.write_text(json.dumps(record, indent=1))
    os.replace(partial, done)  # whole or absent: a resumed sweep never reads half a file
    return record


@dataclass
class SweepResult:
    cells: list[Cell]
    records: dict[str, dict]  # cell name -> run_cell's record
    ran: int  # cells run now (the rest were done before)
    wall_time: float  # [s]
    workers: str  # how it ran

    def attenuation(self, cell: Cell, label: str) -> np.ndarray:
        """[dB] at orders 1-3 of a controlled cell against its point's baseline."""
        base = Cell(cell.mesh_frequency, cell.load, BASELINE)
        before = np.array(self.records[base.name]["orders"][label])
        after = np.array(self.records[cell.name]["orders"][label])
        return 20 * np.log10(before / after)

    def rows(self) -> list[dict]:
        """results.csv's rows: one per controlled cell and signal."""
        out = []
        for cell in self.cells:
            if cell.controller == BASELINE:
                continue
            for label in analysis.SIGNALS:
                att = self.attenuation(cell, label[0])
                out.append({"mesh_frequency": cell.mesh_frequency, "load": cell.load,
                            "controller": cell.controller, "signal": label[0],
                            **{f"order_{h}_db": round(float(a), 6)
                               for h, a in zip(analysis.ORDERS, att, strict=True)}})
        return out


def run_sweep(cells: list[Cell], out: Path, workers: int = 2, scheduler: str | None = None,
              serial: bool = False, log: Callable[[str], None] = print) -> SweepResult:
    """Run the cells not done yet (serially, on a local cluster of `workers` processes,
    or on the cluster at `scheduler`), then write results.csv and the heatmaps."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputFileError(f"--out {out}: exists and is not a directory")
    if not (out.parent if str(out.parent) else Path(".")).is_dir():
        raise InputFileError(f"--out {out}: parent directory does not exist")
    check_cells(cells)
    out.mkdir(exist_ok=True)
    todo = [c for c in cells if not (out / "cells" / c.name / RESULT).is_file()]
    log(f"{len(cells)} cells, {len(cells) - len(todo)} done before, {len(todo)} to run")
    start = time.perf_counter()
    records = {}
    if serial or not todo:
        how = "serial" if todo else "all done before"
        for i, cell in enumerate(todo, 1):
            records[cell.name] = run_cell(cell, str(out))
            log(f"  [{i}/{len(todo)}] {cell.name}")
    else:
        how, records = _distributed(todo, out, workers, scheduler, log)
    for cell in cells:
        if cell.name not in records:
            records[cell.name] = json.loads((out / "cells" / cell.name / RESULT).read_text())
    result = SweepResult(cells, records, len(todo), time.perf_counter() - start, how)
    write_results(result, out)
    return result


def _distributed(todo: list[Cell], out: Path, workers: int, scheduler: str | None,
                 log: Callable[[str], None]) -> tuple[str, dict[str, dict]]:
    """The cells on Dask: a local cluster of single-threaded worker processes on the
    loopback interface (the kernel holds no GIL, but a process per core is what scales
    on a cluster too), or the scheduler at an address."""
    from distributed import Client, LocalCluster, as_completed

    if scheduler is not None:
        cluster, how = None, f"scheduler {scheduler}"
        client = Client(scheduler, timeout="10s")
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client, how = Client(cluster), f"local cluster of {workers} worker(s)"
    records = {}
    try:
        futures = {client.submit(run_cell, cell, str(out.resolve()), key=f"cell-{cell.name}",
                                 pure=False): cell for cell in todo}
        for i, future in enumerate(as_completed(futures), 1):
            cell = futures[future]
            records[cell.name] = future.result()
            log(f"  [{i}/{len(todo)}] {cell.name}")
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return how, records


def write_results(result: SweepResult, out: Path) -> list[Path]:
    """results.csv and heatmaps/<controller>.png."""
    rows = result.rows()
    path = out / "results.csv"
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["mesh_frequency", "load", "controller",
                                               "signal", "order_1_db", "order_2_db",
                                               "order_3_db"])
        writer.writeheader()
        writer.writerows(rows)
    return [path, *heatmaps(result, out / "heatmaps")]


def heatmaps(result: SweepResult, out: Path) -> list[Path]:
    """Per controller: a panel per signal, mesh frequency against load, the attenuation
    averaged over orders 1-3 in colour and each order's figure in the cell."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    freqs = sorted({c.mesh_frequency for c in result.cells})
    loads = sorted({c.load for c in result.cells})
    written = []
    for controller in dict.fromkeys(c.controller for c in result.cells
                                    if c.controller != BASELINE):
        fig, axes = plt.subplots(2, 3, figsize=(15, 8))
        for ax, (label, *_rest) in zip(axes.flat, analysis.SIGNALS, strict=True):
            grid_db = np.full((len(loads), len(freqs)), math.nan)
            text = {}
            for cell in result.cells:
                if cell.controller != controller:
                    continue
                att = result.attenuation(cell, label)
                i, j = loads.index(cell.load), freqs.index(cell.mesh_frequency)
                grid_db[i, j] = float(np.mean(att))
                text[i, j] = "\n".join(f"{a:.0f}" for a in att)
            image = ax.imshow(grid_db, origin="lower", aspect="auto", cmap="RdYlGn",
                              vmin=-20, vmax=60)
            for (i, j), t in text.items():
                ax.text(j, i, t, ha="center", va="center", fontsize=7)
            ax.set_xticks(range(len(freqs)), [f"{f:g}" for f in freqs])
            ax.set_yticks(range(len(loads)), [f"{v:g}" for v in loads])
            ax.set_xlabel("mesh frequency [Hz]")
            ax.set_ylabel("load [N m]")
            ax.set_title(label)
            fig.colorbar(image, ax=ax, label="mean of orders 1-3 [dB]")
        fig.suptitle(f"Controller {controller}: attenuation against the uncontrolled run "
                     "(orders 1 / 2 / 3 in each cell)")
        fig.tight_layout()
        path = out / f"{controller}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def format_table(result: SweepResult) -> str:
    """The attenuation of each controller's own error and of y_g'' per cell."""
    from gear_whine_ros.studies.reproduce import ERROR_LABELS

    lines = ["mesh [Hz]  load [N m]  controller  own error [dB] 1/2/3       y_g'' [dB] 1/2/3"]
    for cell in result.cells:
        if cell.controller == BASELINE:
            continue
        own = result.attenuation(cell, ERROR_LABELS[cell.controller])
        whine = result.attenuation(cell, "y_g_ddot")
        lines.append(f"{cell.mesh_frequency:9g}  {cell.load:10g}  {cell.controller:10s}  "
                     + " / ".join(f"{a:6.1f}" for a in own) + "   "
                     + " / ".join(f"{a:6.1f}" for a in whine))
    return "\n".join(lines)
