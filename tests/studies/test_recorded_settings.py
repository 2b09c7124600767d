"""The settings in a bag, read back by the analysis and the what-if: no option to retype,
an option given overrides and says so. Checked with readers this project did not write
(rosbags, mcap, the metadata as YAML)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from gear_whine_ros.bag.cdr_template import TYPESTORE
from gear_whine_ros.cli.main import main as cli_main
from gear_whine_ros.contract import run_config
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.control.secondary_path import load_secondary_path
from gear_whine_ros.core.resources import secondary_path_file
from gear_whine_ros.offline.simulate import Control, simulate
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.studies import analysis, whatif

pytestmark = pytest.mark.slow

TEETH = 60  # not the default 70: a reader that assumed 70 would be found out
STEP = 30.0


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("settings") / "b"
    path = load_secondary_path(secondary_path_file("gear_bearing_loa", True))
    control = Control(FxlmsConfig(error_signal="gear_bearing_loa", step_size=STEP), path,
                      start_time=0.2)
    simulate(RigParameters(teeth_gear=TEETH, mesh_frequency=200.0 * TEETH / 70), 0.6,
             out=out, progress=False, control=control)
    return out


def test_the_settings_are_latched_messages_and_custom_data(bag: Path) -> None:
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        texts = {c.topic: [TYPESTORE.deserialize_cdr(raw, c.msgtype).data
                           for _, _, raw in reader.messages(connections=[c])]
                 for c in reader.connections if c.msgtype == "std_msgs/msg/String"}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    assert set(texts) == {"/rig/config", "/fxlms/config"}
    assert all(len(t) == 1 for t in texts.values())
    fxlms = json.loads(texts["/fxlms/config"][0])
    assert fxlms["step_size"] == STEP and fxlms["teeth_gear"] == TEETH
    assert fxlms["error_signal"] == "gear_bearing_loa" and fxlms["block_size"] == 20
    assert fxlms["secondary_path"] == "secondary_path_harmonic_gear_bearing_loa.csv"
    assert json.loads(texts["/rig/config"][0])["teeth_gear"] == TEETH
    (offered,) = qos["/fxlms/config"]
    assert offered.durability.name == "TRANSIENT_LOCAL" and offered.depth == 1
    custom = yaml.safe_load((bag / "metadata.yaml").read_text())[
        "rosbag2_bagfile_information"]["custom_data"]
    for topic, key in run_config.CUSTOM_DATA.items():
        assert custom[key] == texts[topic][0]
    with next(bag.glob("*.mcap")).open("rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert "rosbag2" in records


def test_analysis_and_whatif_read_the_tooth_count_and_the_settings(bag: Path) -> None:
    data = analysis.load(bag)
    assert data.teeth_gear == TEETH and data.fxlms["step_size"] == STEP
    rec = whatif.read_recording(bag)  # the error signal: the recorded FxLMS's
    assert rec.error_signal == "gear_bearing_loa" and rec.teeth_gear == TEETH


def test_an_option_given_overrides_the_bag_and_says_so(bag: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    config = tmp_path / "rig.yaml"
    config.write_text(yaml.safe_dump({"plant_node": {"ros__parameters": {"teeth_gear": 70}}}))
    assert analysis.load(bag, 70).teeth_gear == 70
    assert "teeth_gear 70 from the command line, not the bag's 60" in capsys.readouterr().out
    assert cli_main(["whatif", str(bag), "--step-size", "25", "--start", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "error signal gear_bearing_loa (the bag's FxLMS's)" in out
    assert "step_size 25.0 1/s from the command line, not the bag's 30.0 1/s" in out
    assert cli_main(["whatif", str(bag), "--start", "0.3"]) == 0
    assert "from the command line" not in capsys.readouterr().out


def test_a_bag_without_settings_says_what_it_assumes(tmp_path: Path) -> None:
    from gear_whine_ros.bag.bag_reader import read_bag
    from gear_whine_ros.bag.raw_writer import RawBagWriter

    source_path = tmp_path / "with"
    simulate(RigParameters(), 0.2, out=source_path, progress=False)
    source = read_bag(source_path)
    old = tmp_path / "old"  # as a bag recorded before the settings were
    kept = [t for t in source.topic_names if t != "/rig/config"]
    with RawBagWriter(old, tuple(run_config.RECORDED_BY_NAME[t] for t in kept)) as writer:
        for i in range(len(source.data)):
            topic = source.topic_names[source.topic_of[i]]
            if topic in kept:
                writer.write(topic, int(source.time_ns[i]), source.data[i])
    with pytest.warns(UserWarning, match="records no /rig/config: teeth_gear 70 assumed"):
        assert analysis.load(old).teeth_gear == 70
