"""CiA 402 cyclic synchronous torque: canopen's 402 profile against the emulated drive
on the virtual bus, the RPDOs checked by an independent listener with the EDS."""

from __future__ import annotations

import math
import struct
import time
import uuid

import numpy as np
import pytest

from gear_whine_ros.drive.cia402 import (
    EDS,
    Cia402Sink,
    EmulatedCia402,
    load_od,
    next_state,
    per_mille,
)
from gear_whine_ros.drive.odrive import open_bus
from gear_whine_ros.drive.ripple_guard import GuardConfig, RippleGuard
from gear_whine_ros.errors import InputFileError, ParameterError

NODE, RATED = 5, 100.0


def test_per_mille_rounds_and_saturates_to_int16() -> None:
    assert per_mille(0.26, RATED) == 3 and per_mille(-0.24, RATED) == -2
    assert per_mille(1e6, RATED) == 32767 and per_mille(-1e6, RATED) == -32768


@pytest.mark.parametrize(("state", "controlword", "after"), [
    ("SWITCH ON DISABLED", 0x06, "READY TO SWITCH ON"),
    ("READY TO SWITCH ON", 0x07, "SWITCHED ON"),
    ("SWITCHED ON", 0x0F, "OPERATION ENABLED"),
    ("OPERATION ENABLED", 0x07, "SWITCHED ON"),  # disable operation
    ("OPERATION ENABLED", 0x00, "SWITCH ON DISABLED"),  # disable voltage
    ("OPERATION ENABLED", 0x02, "SWITCH ON DISABLED"),  # quick stop
    ("SWITCH ON DISABLED", 0x0F, "SWITCH ON DISABLED"),  # no skipping states
])
def test_the_emulated_state_machine_follows_ds402(state: str, controlword: int,
                                                  after: str) -> None:
    assert next_state(state, controlword) == after


def test_sink_enables_the_drive_and_its_rpdos_carry_the_quantised_torque() -> None:
    channel = f"cia402-{uuid.uuid4()}"
    drive_bus, sink_bus, listener = (open_bus("virtual", channel) for _ in range(3))
    drive = EmulatedCia402(drive_bus, NODE, RATED)
    now = [0.0]
    sink = Cia402Sink(sink_bus, NODE, RATED, RippleGuard(GuardConfig(fade_time=1e-3)),
                      clock=lambda: now[0])
    try:
        assert sink.node.state == "OPERATION ENABLED" and drive.state == "OPERATION ENABLED"
        setup = drive.rpdos  # the state machine's RPDOs, all answered
        while listener.recv(timeout=0.0) is not None:
            pass  # the set-up's frames
        commands = 0.4 * np.sin(np.arange(200) * 0.3)
        sent = []
        for k, y in enumerate(commands):
            now[0] = k * 1e-4
            sink.send(k, float(y))
            sent.append(sink.service())
        assert drive.wait_for(setup + len(commands))  # it runs in its own thread
        assert drive.torque() == pytest.approx(sent[-1])
        time.sleep(drive.watchdog * 1.5)  # the controller silent (killed): torque off
        assert drive.torque() == 0.0 and drive.state == "OPERATION ENABLED"
        sink.close()
        deadline = time.monotonic() + 2.0
        while drive.state != "SWITCHED ON" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert drive.state == "SWITCHED ON" and drive.torque() == 0.0  # torque off at close
        # The independent listener: RPDO1 laid out by the EDS's mapping 0x1600.
        od = load_od(NODE)
        layout = [od[0x1600][i].default for i in range(1, od[0x1600][0].default + 1)]
        assert [m >> 16 for m in layout] == [0x6040, 0x6071, 0x6060]
        rpdos = []
        while (msg := listener.recv(timeout=0.0)) is not None:
            if msg.arbitration_id == 0x200 + NODE:
                rpdos.append(struct.unpack("<Hhb", bytes(msg.data)))
        targets = np.array([t for _, t, _ in rpdos[:-1]]) * RATED / 1000
        step = RATED / 1000
        np.testing.assert_allclose(targets, sent, atol=1e-12)
        np.testing.assert_allclose(targets[20:], commands[20:], atol=step / 2 + 1e-12)
        assert all(mode == 10 for _, _, mode in rpdos)  # cyclic synchronous torque
        assert rpdos[-1][:2] == (0x07, 0)  # the last frame: zero torque, operation disabled
        assert all(math.isfinite(t) for t in targets)
    finally:
        drive.close()
        for bus in (drive_bus, sink_bus, listener):
            bus.shutdown()


def test_bad_cia402_configuration_is_a_clear_error(tmp_path) -> None:
    for node in (0, 128):
        with pytest.raises(ParameterError, match="node id"):
            load_od(node)
    with pytest.raises(InputFileError, match="object dictionary not found"):
        load_od(NODE, tmp_path / "absent.eds")
    assert EDS.is_file()
    other = tmp_path / "other.eds"  # an RPDO1 mapping the sink does not write
    other.write_text(EDS.read_text().replace("DefaultValue=0x60710010", "DefaultValue=0x607A0020"))
    with pytest.raises(InputFileError, match="RPDO1 maps"):
        Cia402Sink(None, NODE, RATED, RippleGuard(GuardConfig()), eds=other)
    channel = f"cia402-{uuid.uuid4()}"
    bus = open_bus("virtual", channel)
    try:
        with pytest.raises(ParameterError, match="rated torque"):
            Cia402Sink(bus, NODE, 0.0, RippleGuard(GuardConfig()))
        with pytest.raises(ParameterError, match="did not reach OPERATION ENABLED"):
            Cia402Sink(bus, NODE, RATED, RippleGuard(GuardConfig()))  # no drive on the bus
    finally:
        bus.shutdown()
