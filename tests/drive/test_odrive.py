"""ODrive CANSimple on python-can's virtual bus: the frames, the sink, the emulated drive,
checked by an independent listener on the same bus, decoding with the DBC, and the frames
themselves against the layouts of ODrive's CAN protocol documentation (not the DBC)."""

from __future__ import annotations

import math
import struct
import uuid

import cantools
import numpy as np
import pytest

from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.drive.emulated_odrive import EmulatedOdrive
from gear_whine_ros.drive.odrive import (
    AXIS_CLOSED_LOOP,
    AXIS_IDLE,
    DBC,
    OdriveFrames,
    OdriveSink,
    load_dbc,
    open_bus,
)
from gear_whine_ros.drive.ripple_guard import GuardConfig, RippleGuard

NODE = 3
FRAME = 1e-3


@pytest.fixture
def buses():
    channel = f"odrive-{uuid.uuid4()}"  # a bus of this test's own
    opened = [open_bus("virtual", channel) for _ in range(3)]  # sink, drive, listener
    yield opened
    for bus in opened:
        bus.shutdown()


def _active(sink_bus, drive_bus, guard: GuardConfig, now: list[float],
            frame_period: float = 1e-4) -> tuple[OdriveSink, EmulatedOdrive]:
    """The emulated drive heartbeating, the sink configured and activated."""
    frames = OdriveFrames(NODE, load_dbc())
    drive = EmulatedOdrive(drive_bus, frames)
    drive.poll(now[0])
    sink = OdriveSink(frames, RippleGuard(guard), clock=lambda: now[0],
                      frame_period=frame_period)
    sink.configure(sink_bus)
    sink.activate()
    return sink, drive


def _listen(bus) -> list[tuple[int, bytes]]:
    got = []
    while (msg := bus.recv(timeout=0.0)) is not None:
        got.append((msg.arbitration_id, bytes(msg.data)))
    return got


def test_sink_frames_decode_to_the_commands_and_the_drive_applies_them(buses) -> None:
    sink_bus, drive_bus, listener = buses
    now = [0.0]
    sink, drive = _active(sink_bus, drive_bus, GuardConfig(fade_time=1e-3), now, FRAME)
    commands = 0.4 * np.sin(2 * math.pi * 600 * np.arange(100) * FRAME + 0.3)
    sent, applied = [], []
    for k, y in enumerate(commands):
        now[0] = k * FRAME
        sink.send(k, float(y))
        sent.append(sink.service())
        drive.poll(now[0])
        applied.append(drive.torque(now[0]))
    assert drive.axis_state == AXIS_CLOSED_LOOP
    # The independent listener: plain cantools on the repo's DBC, its own bus handle.
    db = cantools.database.load_file(str(DBC))
    torque_id = NODE << 5 | db.get_message_by_name("Set_Input_Torque").frame_id
    on_bus = [db.decode_message(frame_id & 0x1F, data)["Input_Torque"]
              for frame_id, data in _listen(listener) if frame_id == torque_id]
    on_bus = np.array(on_bus[1:])  # after the zero sent at start
    step = np.spacing(np.float32(0.4))  # one float32 quantisation step near the peak
    np.testing.assert_allclose(on_bus, sent, atol=step)
    np.testing.assert_allclose(applied, on_bus, atol=0)
    np.testing.assert_allclose(sent[5:], commands[5:], atol=step)  # after the fade in


def test_close_sends_zero_then_idle_and_nan_never_reaches_the_bus(buses) -> None:
    sink_bus, drive_bus, listener = buses
    now = [0.0]
    sink, drive = _active(sink_bus, drive_bus, GuardConfig(), now, FRAME)
    frames = sink.frames
    for k in range(60):
        now[0] = k * FRAME
        sink.send(k, 0.5 if k < 30 else math.nan)
        sink.service()
    sink.close()
    drive.poll(now[0])
    decoded = [got for m in iter(lambda: listener.recv(timeout=0.0), None)
               if (got := frames.decode(m))[0] != "Heartbeat"]  # the sink's frames only
    torques = [s["Input_Torque"] for name, s in decoded if name == "Set_Input_Torque"]
    assert all(math.isfinite(t) for t in torques)
    assert torques[-1] == 0.0 and decoded[-1] == ("Set_Axis_State",
                                                  {"Axis_Requested_State": AXIS_IDLE})
    assert drive.torque(now[0]) == 0.0 and drive.axis_state == AXIS_IDLE


def test_the_emulated_drive_zeroes_torque_when_frames_stop(buses) -> None:
    sink_bus, drive_bus, _ = buses
    frames = OdriveFrames(NODE, load_dbc())
    drive = EmulatedOdrive(drive_bus, frames, watchdog=0.05)
    sink_bus.send(frames.frame("Set_Controller_Mode", Control_Mode=1, Input_Mode=1))
    sink_bus.send(frames.frame("Set_Axis_State", Axis_Requested_State=AXIS_CLOSED_LOOP))
    sink_bus.send(frames.frame("Set_Input_Torque", Input_Torque=1.5))
    drive.poll(0.0)
    assert drive.torque(0.04) == 1.5
    assert drive.torque(0.06) == 0.0  # the drive's own watchdog
    other = OdriveFrames(NODE + 1, frames.db)
    sink_bus.send(other.frame("Set_Input_Torque", Input_Torque=9.0))  # another node's
    drive.poll(0.07)
    assert drive.setpoint == 1.5


def test_bad_configuration_is_a_clear_error_at_start(tmp_path) -> None:
    with pytest.raises(ParameterError, match="not one of python-can's"):
        open_bus("no_such_interface", "x")
    with pytest.raises(InputFileError, match="DBC file not found"):
        load_dbc(tmp_path / "absent.dbc")
    (tmp_path / "bad.dbc").write_text("this is not a DBC file")
    with pytest.raises(InputFileError, match="DBC file"):
        load_dbc(tmp_path / "bad.dbc")
    for node in (-1, 64, 1.5):
        with pytest.raises(ParameterError, match="node id"):
            OdriveFrames(node, load_dbc())


def test_a_drive_fault_in_its_heartbeat_fades_the_ripple_out(buses) -> None:
    sink_bus, drive_bus, _ = buses
    now = [0.0]
    sink, drive = _active(sink_bus, drive_bus, GuardConfig(fade_time=0.01), now, FRAME)
    out = []
    for k in range(400):
        now[0] = k * FRAME
        if k == 200:
            drive.fail(0x40)  # the drive reports the error in its next heartbeat
        sink.send(k, 0.3)
        out.append(sink.service())
        drive.poll(now[0])
    assert sink.fault is not None and "axis error 0x40" in sink.fault
    assert out[199] == pytest.approx(0.3, abs=1e-6)
    assert out[-1] == 0.0  # faded out after the heartbeat that said so


# ODrive's CAN protocol documentation (docs.odriverobotics.com, "CAN Protocol"): the CAN id
# is node_id << 5 | cmd_id, every frame carries 8 bytes, little endian; written out here
# so that a wrong DBC cannot pass by decoding its own mistakes.
DOCUMENTED = {  # name: (cmd_id, struct layout of the signals, then padding to 8 bytes)
    "Set_Axis_State": (0x07, "<I4x"),  # Axis_Requested_State uint32
    "Set_Controller_Mode": (0x0B, "<II"),  # Control_Mode uint32, Input_Mode uint32
    "Set_Input_Torque": (0x0E, "<f4x"),  # Input_Torque float32 [N m]
    "Clear_Errors": (0x18, "<B7x"),  # Identify uint8 (0: no LED blink)
    # The emulated drive's: Axis_Error uint32, Axis_State, Procedure_Result, Trajectory_Done
    "Heartbeat": (0x01, "<IBBBx"),
}


def test_the_sinks_frames_have_the_documented_ids_lengths_and_layouts(buses) -> None:
    sink_bus, drive_bus, listener = buses
    now = [0.0]
    sink, _ = _active(sink_bus, drive_bus, GuardConfig(fade_time=1e-3), now, FRAME)
    for k in range(5):  # past the fade in
        now[0] = k * FRAME
        sink.send(k, 0.25)
        sink.service()
    sink.close()
    got = {}
    while (msg := listener.recv(timeout=0.0)) is not None:
        got.setdefault(msg.arbitration_id, []).append((msg.dlc, bytes(msg.data)))
    for name, (cmd, layout) in DOCUMENTED.items():
        frames = got.pop(NODE << 5 | cmd)
        assert all(dlc == 8 and len(data) == 8 for dlc, data in frames), name
        decoded = [struct.unpack(layout, data) for _, data in frames]
        if name == "Set_Axis_State":
            assert [d[0] for d in decoded] == [AXIS_CLOSED_LOOP, AXIS_IDLE]
        elif name == "Clear_Errors":
            assert decoded == [(0,)]
        elif name == "Set_Controller_Mode":
            assert decoded == [(1, 1)]  # TORQUE_CONTROL, PASSTHROUGH
        elif name == "Heartbeat":
            assert decoded == [(0, AXIS_IDLE, 0, 0)]  # before the sink enabled it
        else:
            assert max(d[0] for d in decoded) == pytest.approx(0.25)
            assert decoded[-1] == (0.0,)  # closes at zero torque
            assert all(data[4:] == bytes(4) for _, data in frames)
    assert not got, f"frames of no documented layout: {sorted(got)}"


def test_errors_are_cleared_before_closed_loop(buses) -> None:
    sink_bus, drive_bus, listener = buses
    frames = OdriveFrames(NODE, load_dbc())
    drive = EmulatedOdrive(drive_bus, frames)
    drive.fail(0x800)  # latched from before
    drive.poll(0.0)
    sink = OdriveSink(frames, RippleGuard(GuardConfig()), clock=lambda: 0.0)
    sink.configure(sink_bus)
    drive.poll(0.0)
    assert drive.axis_state == AXIS_IDLE  # refused while the error is latched
    sink.activate()
    drive.poll(0.0)
    assert drive.axis_error == 0 and drive.axis_state == AXIS_CLOSED_LOOP
    order = [frame_id & 0x1F for frame_id, _ in _listen(listener)]
    assert order.index(0x18) < order.index(0x07)  # Clear_Errors, then Set_Axis_State


def _faded_after(sink, drive, now: list[float], stop_drive_at: float) -> list[float]:
    """Frames at 1 kHz for 1 s, a 0.2 N m command each; the drive polled (its
    heartbeats) until `stop_drive_at`; the torque each frame carried."""
    sent = []
    for k in range(1000):
        now[0] = k * FRAME
        sink.send(k, 0.2)
        sent.append(sink.service())
        if now[0] < stop_drive_at:
            drive.poll(now[0])
    return sent


def test_a_lost_heartbeat_is_a_fault_and_the_ripple_fades(buses) -> None:
    sink_bus, drive_bus, _ = buses
    now = [0.0]
    sink, drive = _active(sink_bus, drive_bus, GuardConfig(fade_time=0.02), now, FRAME)
    sent = _faded_after(sink, drive, now, stop_drive_at=0.3)
    assert sink.fault is not None and "no heartbeat" in sink.fault
    # The last heartbeat came at 0.2 s (every 0.1 s): lost after 0.7 s, faded in 20 ms.
    assert max(sent[100:690]) == pytest.approx(0.2, rel=1e-6)
    assert sent[-200:] == [0.0] * 200


def test_a_bus_that_fails_is_a_fault_not_a_traceback(buses) -> None:
    sink_bus, drive_bus, _ = buses
    sink, _ = _active(sink_bus, drive_bus, GuardConfig(), [0.0])
    sink_bus.shutdown()  # the interface went away (bus off, unplugged)
    assert sink.service() == 0.0
    assert sink.fault is not None and "CAN bus failed" in sink.fault
    sink.close()  # still ends without a traceback
