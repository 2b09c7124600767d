"""The chunk decompressors: the ones rosbags requires (zstd: the standard library's on
Python 3.14+, else backports.zstd; lz4), not zstandard, which nothing installs with the
package. A missing one is its own error naming the module and how to install it: the
readers never take it for damage, and `bag repair` leaves the bag as it is (it would
otherwise drop every chunk as undecompressable).

The module is made missing in process (None in sys.modules: an import of it fails even
when it was imported before), and once in a fresh interpreter, where nothing has
imported it yet."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer as McapRos2Writer

from gear_whine_ros.bag.bag_info import info
from gear_whine_ros.bag.bag_reader import read_bag
from gear_whine_ros.bag.mcap_reader import read_mcap
from gear_whine_ros.bag.repair import repair
from gear_whine_ros.bag.rig_bag_reader import read_rig_bag
from gear_whine_ros.cli.main import main
from gear_whine_ros.core.errors import InputFileError, MissingModuleError
from gear_whine_ros.offline.simulate import simulate
from gear_whine_ros.physics.parameters import RigParameters

ZSTD = "compression.zstd" if sys.version_info >= (3, 14) else "backports.zstd"
NO_ZSTD = {"backports.zstd": None, "compression.zstd": None}
# What a missing module must never read as.
DAMAGE_WORDS = ("does not decompress", "damaged", "NOT INTACT", "repair` recovers")


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("decompressors") / "rig"
    simulate(RigParameters(), 0.12, out=path, progress=False)  # zstd chunks
    return path


@pytest.fixture
def killed(bag: Path, tmp_path: Path) -> Path:
    """The bag as a killed recorder leaves it: cut in its last chunk, no metadata.yaml
    (what `bag repair` is for)."""
    path = tmp_path / "killed"
    shutil.copytree(bag, path)
    (path / "metadata.yaml").unlink()
    data = (path / "rig.mcap").read_bytes()
    (path / "rig.mcap").write_bytes(data[: len(data) * 9 // 10])
    return path


def _block(monkeypatch: pytest.MonkeyPatch, modules: dict[str, None]) -> None:
    for name, value in modules.items():
        monkeypatch.setitem(sys.modules, name, value)


def _snapshot(path: Path) -> dict[str, bytes]:
    return {str(f.relative_to(path)): f.read_bytes() for f in sorted(path.rglob("*"))
            if f.is_file()}


def _is_the_missing_module(text: str, module: str) -> None:
    assert f"needs the Python module {module}, not installed" in text, text
    assert f"pip install {module}" in text or sys.version_info >= (3, 14), text
    assert "\n" not in text.strip()
    assert not any(word in text for word in DAMAGE_WORDS), text


def test_zstd_chunks_read_without_zstandard(bag: Path, killed: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    _block(monkeypatch, {"zstandard": None})
    assert len(read_bag(bag).data) == 10801  # 9 topics x 1200 ticks, /rig/config
    assert repair(killed).messages > 0
    assert read_bag(killed).time_ns.size > 0


def test_a_missing_zstd_decompressor_is_named_by_every_reader(
        bag: Path, killed: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _block(monkeypatch, NO_ZSTD)
    for read in (lambda: read_mcap(bag / "rig.mcap"),
                 lambda: read_mcap(bag / "rig.mcap", strict=False),  # salvage too
                 lambda: read_mcap(killed / "rig.mcap", strict=False),
                 lambda: read_bag(bag), lambda: read_bag(killed, strict=False),
                 lambda: read_rig_bag(bag), lambda: info(bag), lambda: info(killed)):
        with pytest.raises(MissingModuleError) as caught:
            read()
        assert not isinstance(caught.value, InputFileError)  # nothing takes it for damage
        _is_the_missing_module(str(caught.value), ZSTD)
        assert "cannot read bag file" in str(caught.value)


def test_repair_refuses_and_leaves_the_bag_as_it_is(killed: Path, bag: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    before = _snapshot(killed)
    _block(monkeypatch, NO_ZSTD)
    with pytest.raises(MissingModuleError, match=r"not repaired, left as it is") as caught:
        repair(killed)
    _is_the_missing_module(str(caught.value), ZSTD)
    intact = _snapshot(bag)
    with pytest.raises(MissingModuleError):
        repair(bag)
    assert _snapshot(killed) == before and _snapshot(bag) == intact  # byte for byte, no .orig
    monkeypatch.undo()  # installed again: the same bag repairs
    assert repair(killed).repaired == ["rig.mcap", "metadata.yaml"]


def test_the_bag_commands_say_it_in_one_line(killed: Path, bag: Path,
                                             monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    before = _snapshot(killed)
    _block(monkeypatch, NO_ZSTD)
    for args in (["bag", "info", str(bag)], ["bag", "info", str(killed)],
                 ["bag", "repair", str(killed)], ["analyze", str(bag)]):
        code = main(args)
        out, err = capsys.readouterr()
        assert code != 0 and not out, (args, out)
        assert err.startswith("gear-whine: error: "), err
        _is_the_missing_module(err, ZSTD)
    assert _snapshot(killed) == before


def test_a_missing_lz4_decompressor_is_named(tmp_path: Path,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "lz4.mcap"
    with path.open("wb") as f:  # another writer's bag: LZ4 chunks
        w = McapRos2Writer(f, compression=CompressionType.LZ4, chunk_size=1)
        schema = w.register_msgdef("std_msgs/msg/String", "string data")
        for k in range(10):
            w.write_message("/chatter", schema, {"data": f"m{k}"}, log_time=k)
        w.finish()
    before = path.read_bytes()
    _block(monkeypatch, {"lz4.frame": None})
    for read in (lambda: read_bag(path), lambda: info(path), lambda: repair(path)):
        with pytest.raises(MissingModuleError) as caught:
            read()
        _is_the_missing_module(str(caught.value), "lz4")
    assert path.read_bytes() == before
    monkeypatch.undo()
    assert len(read_bag(path).data) == 10


BLOCKER = """
import sys
sys.modules.update({"backports.zstd": None, "compression.zstd": None, "zstandard": None})
from gear_whine_ros.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def test_in_a_fresh_interpreter_without_the_module(killed: Path) -> None:
    """Nothing on the bag commands' way imports the module before the reader asks for
    it (rosbags' writer would, and fail with a traceback)."""
    before = _snapshot(killed)
    for command in ("info", "repair"):
        run = subprocess.run([sys.executable, "-c", BLOCKER, "bag", command, str(killed)],
                             capture_output=True, text=True, timeout=120, check=False)
        assert run.returncode == 2 and not run.stdout, (run.stdout, run.stderr)
        assert "Traceback" not in run.stderr
        _is_the_missing_module(run.stderr, ZSTD)
    assert _snapshot(killed) == before
