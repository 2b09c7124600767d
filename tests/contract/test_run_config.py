"""The recorded settings' contract: what encode writes, decode reads back; anything else
is one clear error naming the key."""

from __future__ import annotations

import json

import pytest

from gear_whine_ros.contract import run_config
from gear_whine_ros.control.fxlms import FxlmsConfig
from gear_whine_ros.core.errors import InputFileError
from gear_whine_ros.physics.parameters import RigParameters
from gear_whine_ros.rig.transport import Transport

FXLMS = run_config.FXLMS_CONFIG.name
RIG = run_config.RIG_CONFIG.name


def _fxlms() -> dict:
    return run_config.fxlms_settings(FxlmsConfig(step_size=30.0, harmonics=(1, 3)),
                                     "table.csv", Transport(), 0.5, 70, 48)


def test_the_settings_come_back_as_written() -> None:
    settings = _fxlms()
    assert run_config.decode(FXLMS, run_config.encode(FXLMS, settings), "x") == settings
    assert settings["step_size"] == 30.0 and settings["harmonics"] == [1, 3]
    rig = run_config.rig_settings(RigParameters(teeth_gear=60))
    assert run_config.decode(RIG, run_config.encode(RIG, rig), "x")["teeth_gear"] == 60


@pytest.mark.parametrize(("change", "message"), [
    ({"step_size": "20"}, r"'step_size' = '20' is not a finite number > 0 \[1/s\]"),
    ({"step_size": float("nan")}, "'step_size' = nan is not a finite number"),
    ({"harmonics": [1, 2.5]}, "'harmonics' = .* is not a list of integers"),
    ({"block_size": True}, "'block_size' = True is not an integer > 0"),
    ({"teeth_gear": 0}, "'teeth_gear' = 0 is not an integer > 0"),
    ({"leakage": -1.0}, "'leakage' = -1.0 is not a finite number >= 0"),
])
def test_a_wrong_kind_is_named(change: dict, message: str) -> None:
    text = json.dumps(_fxlms() | change)
    with pytest.raises(InputFileError, match=message):
        run_config.decode(FXLMS, text, "bag b")


def test_a_missing_key_or_no_json_object_is_named() -> None:
    settings = _fxlms()
    del settings["leakage"]
    with pytest.raises(InputFileError, match="bag b: /fxlms/config has no 'leakage'"):
        run_config.decode(FXLMS, json.dumps(settings), "bag b")
    with pytest.raises(InputFileError, match="is not JSON"):
        run_config.decode(FXLMS, "{step", "bag b")
    with pytest.raises(InputFileError, match="is not a JSON object"):
        run_config.decode(RIG, "[70]", "bag b")


def test_every_key_is_documented_in_the_recordings_doc() -> None:
    from pathlib import Path

    doc = (Path(__file__).parents[2] / "docs" / "recordings.md").read_text()
    for topic in run_config.KEYS:
        assert run_config.keys_markdown_table(topic) in doc
