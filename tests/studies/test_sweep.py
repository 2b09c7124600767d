"""gear-whine sweep: a small grid serially, on a local Dask cluster and on an existing
one, identical; resumed after a lost cell; refused before anything runs."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.studies.sweep import RESULT, grid, run_sweep

pytestmark = pytest.mark.slow  # operating-map sweeps: each cell a run of the rig

CELLS = grid([180.0], [20.0], ["A", "B"])  # the point's baseline and two controllers


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "serial"
    run_sweep(CELLS, out, serial=True, log=lambda *_: None)
    return out


def _rows(out: Path) -> list[dict]:
    with (out / "results.csv").open() as f:
        return list(csv.DictReader(f))


def test_the_results_table_has_a_row_per_cell_and_signal(serial: Path) -> None:
    rows = _rows(serial)
    assert len(rows) == 2 * 6  # two controlled cells, six signals
    assert set(rows[0]) == {"mesh_frequency", "load", "controller", "signal", "order_1_db",
                            "order_2_db", "order_3_db"}
    b = {r["signal"]: r for r in rows if r["controller"] == "B"}
    assert min(float(b["y_g_ddot"][f"order_{h}_db"]) for h in (1, 2, 3)) > 30.0
    assert (serial / "heatmaps" / "A.png").stat().st_size > 20_000
    assert (serial / "cells" / "f180_l20_none" / "bag" / "metadata.yaml").is_file()


def test_a_local_cluster_and_an_existing_one_give_the_serial_results(
        serial: Path, tmp_path: Path) -> None:
    from distributed import LocalCluster

    local = tmp_path / "local"
    run_sweep(CELLS, local, workers=2, log=lambda *_: None)
    assert (local / "results.csv").read_bytes() == (serial / "results.csv").read_bytes()
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        remote = tmp_path / "remote"
        result = run_sweep(CELLS, remote, scheduler=cluster.scheduler_address,
                           log=lambda *_: None)
    assert result.workers.startswith("scheduler tcp://127.0.0.1:")
    assert (remote / "results.csv").read_bytes() == (serial / "results.csv").read_bytes()


def test_a_sweep_resumes_where_it_stopped(serial: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    shutil.copytree(serial, again)
    (again / "cells" / "f180_l20_B" / RESULT).unlink()  # as if stopped during this cell
    lines = []
    result = run_sweep(CELLS, again, serial=True, log=lines.append)
    assert result.ran == 1 and lines[0] == "3 cells, 2 done before, 1 to run"
    assert (again / "results.csv").read_bytes() == (serial / "results.csv").read_bytes()


def test_a_grid_the_rig_cannot_run_is_refused_before_it_starts(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="not one of A, B, C"):
        grid([200.0], [20.0], ["D"])
    with pytest.raises(ParameterError, match="distinct"):
        grid([200.0, 200.0], [20.0], ["A"])
    # Order 3 at 400 Hz of mesh is 1200 Hz, past the shipped tables' 1000 Hz.
    with pytest.raises(Exception, match="need 1200 Hz"):
        run_sweep(grid([400.0], [20.0], ["B"]), tmp_path / "high", serial=True)
    with pytest.raises(ParameterError, match="outside the PID's limits"):
        run_sweep(grid([200.0], [90.0], ["B"]), tmp_path / "heavy", serial=True)
    assert not (tmp_path / "high").exists() and not (tmp_path / "heavy").exists()
    with pytest.raises(SystemExit):  # one of --workers, --scheduler, --serial
        cli_main(["sweep", "--mesh-frequencies", "200", "--loads", "20", "--controllers",
                  "B", "--workers", "2", "--serial", "--out", str(tmp_path / "x")])
