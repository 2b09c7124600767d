"""The study end to end: report, tables, figures and bags, from one command."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.studies.reproduce import RUNS, report, run_study

pytestmark = pytest.mark.slow  # the paper's whole study


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("study") / "out"
    return run_study(out, log=lambda *_: None), out


def test_study_writes_bags_tables_and_figures(study) -> None:
    s, out = study
    assert sorted(p.name for p in (out / "bags").iterdir()) == sorted(
        (*RUNS, "blocks", "virtual_sensing"))
    assert sorted(p.name for p in (out / "bags" / "blocks").iterdir()) == sorted(RUNS)
    assert len(list((out / "secondary_paths").glob("secondary_path_harmonic_*.csv"))) == 4
    assert len(list((out / "secondary_paths").glob("*.csv"))) == 8
    for run in ("A", "B", "C", "D"):
        assert (out / "figures" / run / "psd.png").stat().st_size > 10_000
    assert all(abs(db) < 1.0 and abs(deg) < 10.0 for _, _, db, deg in s.dwell_check)


def test_report_table_and_the_paper_findings(study) -> None:
    s, _ = study
    text = report(s)
    assert "| drive-shaft LOA y_g'' |" in text
    # Finding by finding (the paper's findings 1-11, in the report's order), the verdict.
    verdicts = [line.split("**")[1] for line in text.splitlines()
                if re.match(r"\d+\. \*", line)]
    assert verdicts == ["Agrees.", "Agrees in part.", "Disagrees.", "Disagrees.", "Agrees.",
                        "Agrees in part.", "Agrees in part.", "Agrees.", "Agrees.", "Agrees.",
                        "Agrees."]
    # The headline results, with margin: B removes y_g'' at orders 1-3, C helps y_g'' and
    # A does not, nothing moves the PLOA vibration or the friction loss much.
    assert min(s.attenuation("B", "y_g_ddot")) > 30
    assert min(s.attenuation("C", "y_g_ddot")) > 5
    assert max(s.attenuation("A", "y_g_ddot")) < 6
    for run in ("A", "B", "C"):
        assert abs(max(s.attenuation(run, "x_g_ddot"), key=abs)) < 3
        assert abs(s.change(run, "friction_loss_mean")) < 2


def test_reproduce_refuses_a_used_directory(tmp_path: Path, capsys) -> None:
    (tmp_path / "x").write_text("keep me")
    with pytest.raises(InputFileError, match="not empty"):
        run_study(tmp_path, log=lambda *_: None)
    assert cli_main(["reproduce", "--out", str(tmp_path)]) == 2
    assert "not empty" in capsys.readouterr().err


def test_report_compares_the_transports(study) -> None:
    s, _ = study
    text = report(s)
    assert "## Samples against blocks transport" in text
    assert "{" not in text  # every placeholder filled
    c = s.transports
    for run in ("A", "B", "C", "D"):
        for transport in ("samples", "blocks"):
            # Both transports remove the own error's orders (beyond 40 dB: "removed",
            # the report's measure) and converge near the design's 2 / kappa ln 10 = 0.23 s.
            assert min(c.attenuation[run, transport]) > 40, (run, transport)
            assert 0.15 < c.convergence[run, transport] < 0.35, (run, transport)
        # Blocks keep the depth of samples (docs/graph.md): within 3 dB at each order,
        # or beyond 120 dB, a residual below 1e-6 of the baseline (A at order 2: 5 dB
        # short at 139 dB).
        samples, blocks = c.attenuation[run, "samples"], c.attenuation[run, "blocks"]
        assert np.all((blocks >= samples - 3.0) | (blocks > 120.0)), (run, samples, blocks)
        assert f"| {run} | `" in text


def test_report_goes_beyond_the_paper_with_the_realistic_rig(study) -> None:
    s, _ = study
    text = report(s)
    assert "## Beyond the paper: a realistic rig" in text
    assert "| B | `y_g_ddot` | >=" in text  # B's whine down to the accelerometers' floor
    att, _ = s.beyond.attenuation("preset", "B", "y_g_ddot")
    assert all(att >= 10.0)


def test_report_has_controller_d_against_the_truth(study) -> None:
    """D (virtual sensing): the estimate within 1 dB of /rig/mesh's F_N at orders 1-3, and
    F_N >= 20 dB lower with D on the ideal rig, >= 10 dB on the realistic one."""
    s, _ = study
    text = report(s)
    assert "## Beyond the paper: controller D, a virtual sensor of the mesh force" in text
    for rig, least in (("ideal", 20.0), ("realistic", 10.0)):
        f = s.virtual[rig]
        assert np.all(np.abs(f.estimate_error_db) <= 1.0), (rig, f.estimate_error_db)
        assert np.all(f.fn_attenuation["D"] >= least), (rig, f.fn_attenuation)
    assert np.all(s.force_attenuation("D") >= 20.0)  # the study's own run, samples
