"""The sinks' lifecycle (drive/lifecycle.py) step by step on the virtual bus with the
emulated drives: the frames each transition puts on the bus, heard by an independent
listener and decoded from the documents (CiA 301's SDO and NMT layouts, the EDS's
RPDO1, ODrive's DBC), and the state each leaves the drive in."""

from __future__ import annotations

import struct
import uuid

import pytest

from gear_whine_ros.drive import ds402_states as ds402
from gear_whine_ros.drive.cia402_od import EDS
from gear_whine_ros.drive.emulated_odrive import EmulatedOdrive
from gear_whine_ros.drive.lifecycle import DriveError
from gear_whine_ros.drive.odrive import (
    AXIS_CLOSED_LOOP,
    AXIS_IDLE,
    OdriveFrames,
    OdriveSink,
    load_dbc,
    open_bus,
)
from gear_whine_ros.drive.ripple_guard import GuardConfig, RippleGuard
from tests.drive.cia402_link import FRAME, NODE, Link

RPDO, TPDO, SDO_REQUEST, NMT, SYNC = 0x200 + NODE, 0x180 + NODE, 0x600 + NODE, 0x000, 0x080
ENABLE = (0x06, 0x07, 0x0F)  # shutdown, switch on, enable operation


def _sdo(frames) -> list[tuple]:
    """SDO requests (CiA 301: command byte, index, sub-index, expedited data)."""
    out = []
    for cob, data in frames:
        if cob != SDO_REQUEST:
            continue
        command, index, sub = struct.unpack_from("<BHB", data)
        if command >> 5 == 1:  # initiate download, expedited, size in bits 3-2
            size = 4 - (command >> 2 & 3) if command & 1 else 4
            out.append(("write", index, sub, int.from_bytes(data[4:4 + size], "little")))
        elif command >> 5 == 2:
            out.append(("read", index, sub))
    return out


def _rpdos(frames) -> list[tuple[int, int]]:
    """(controlword, target torque) of RPDO1, laid out as the EDS's 0x1600 maps them."""
    return [struct.unpack("<Hh", data) for cob, data in frames if cob == RPDO]


def _controlwords(frames) -> list[int]:
    return [cw for cw, _ in _rpdos(frames)]


@pytest.fixture
def link():
    lk = Link(activate=False)
    yield lk
    lk.close()


def test_cia402_configure_sets_the_link_and_enables_nothing(link) -> None:
    link.heard()
    link.sink.configure(link.sink_bus)
    got = link.heard()
    assert _sdo(got) == [
        ("read", 0x1018, 1), ("read", 0x1018, 2),  # identity: vendor, product code
        ("write", 0x1017, 0, 100),  # the drive's heartbeat every 100 ms
        ("write", 0x1016, 1, 127 << 16 | 500),  # it watches node 127's, lost after 500 ms
        ("write", 0x6007, 0, 1),  # abort connection: fault
        ("write", 0x605A, 0, 2),  # quick stop, then SWITCH ON DISABLED
        ("write", 0x1400, 2, 255),  # RPDO1 event driven (no SYNC)
        ("write", 0x1006, 0, 0),  # no SYNC cycle
        ("read", 0x6041, 0)]
    assert (NMT, bytes([0x01, NODE])) in got  # NMT start
    assert _controlwords(got) == [0x00]  # disable voltage only: no enable frame
    status = link.sink.status()
    assert (status.lifecycle, status.drive_state, status.fault) == (
        "inactive", ds402.SWITCH_ON_DISABLED, None)
    assert link.drive.state == ds402.SWITCH_ON_DISABLED


def test_cia402_transitions_send_the_standards_controlwords(link) -> None:
    sink, drive = link.sink, link.drive
    sink.configure(link.sink_bus)
    link.heard()
    sink.activate()
    got = link.heard()
    assert ("write", 0x6060, 0, 10) in _sdo(got) and ("read", 0x6061, 0) in _sdo(got)
    assert _rpdos(got) == [(cw, 0) for cw in ENABLE]
    states = [ds402.state_of(struct.unpack("<Hb", d)[0]) for c, d in got if c == TPDO]
    assert states[-3:] == [ds402.READY, ds402.SWITCHED_ON, ds402.OPERATION_ENABLED]
    link.settle()
    link.run(0.25)
    got = link.heard()
    beats = [d for c, d in got if c == 0x77F]
    assert beats == [bytes([0x05])] * 3  # the sink's heartbeat, 10 Hz, NMT operational
    assert [d for c, d in got if c == 0x700 + NODE] == [bytes([0x05])] * 3  # the drive's
    assert max(t for _, t in _rpdos(got)) == 3 and drive.torque() == pytest.approx(0.3)

    sink.deactivate()  # fade to zero, then disable operation
    got = _rpdos(link.heard())
    targets = [t for _, t in got[:-1]]
    assert targets[0] > 0 and targets[-1] == 0 and targets == sorted(targets, reverse=True)
    assert all(cw == 0x0F for cw, _ in got[:-1]) and got[-1] == (0x07, 0)
    assert drive.state == ds402.SWITCHED_ON and sink.status().lifecycle == "inactive"
    assert link.step().frame == 0.0 and _rpdos(link.heard()) == []  # inactive: no RPDO

    sink.activate()  # from SWITCHED ON: enable operation only
    assert _controlwords(link.heard()) == [0x0F] and drive.state == ds402.OPERATION_ENABLED

    link.run(0.05)
    link.heard()
    sink.quick_stop()
    assert _rpdos(link.heard()) == [(0x02, 0)]
    assert drive.state == ds402.QUICK_STOP_ACTIVE and drive.torque() == 0.0
    assert link.step().frame == 0.0 and drive.state == ds402.SWITCH_ON_DISABLED  # 0x605A 2
    assert sink.status().lifecycle == "inactive" and sink.fault is None
    sink.activate()
    assert _controlwords(link.heard()) == list(ENABLE)

    drive.fault()
    link.sync()
    link.run(0.05)
    assert sink.fault is not None and drive.state == ds402.FAULT
    assert _controlwords(link.heard())[-1] == 0x07  # zero reached: out of operation
    sink.clear_fault()  # the fault reset's rising edge, then back to operation
    assert _controlwords(link.heard()) == [0x80, *ENABLE]
    assert sink.fault is None and drive.state == ds402.OPERATION_ENABLED
    assert drive.error_code == 0 and sink.status().lifecycle == "active"
    assert max(s.frame for s in link.run(0.05)) == pytest.approx(0.3)  # faded in again
    link.heard()

    sink.cleanup()
    got = link.heard()
    assert _rpdos(got) == [(0x07, 0), (0x00, 0)]  # zero torque off, then disable voltage
    assert _sdo(got) == [("write", 0x1016, 1, 0), ("write", 0x1006, 0, 0)]  # watches off
    assert (NMT, bytes([0x80, NODE])) in got  # NMT pre-operational
    assert drive.state == ds402.SWITCH_ON_DISABLED and drive.torque() == 0.0
    assert sink.status().lifecycle == "unconfigured" and sink.service() == 0.0


def test_cia402_a_latched_fault_is_cleared_by_cleanup_then_configure(link) -> None:
    sink, drive = link.sink, link.drive
    sink.configure(link.sink_bus)
    sink.activate()
    link.settle()
    drive.warn(0x4310, 0x09)
    link.sync()
    link.run(0.05)
    assert "EMCY 0x4310" in sink.fault
    with pytest.raises(DriveError, match=r"^configure: the sink is active, not unconfigured"):
        sink.configure(link.sink_bus)
    sink.cleanup()
    link.sink_bus = open_bus("virtual", link.channel)  # cleanup shut its bus down
    sink.configure(link.sink_bus)
    assert sink.fault is None
    sink.activate()
    assert drive.state == ds402.OPERATION_ENABLED


def test_cia402_a_drive_in_fault_at_configure_is_latched_and_reset_by_activate(link) -> None:
    link.drive.fault()
    link.drive.poll()
    link.sink.configure(link.sink_bus)
    assert link.sink.fault == (f"CiA 402 node {NODE}: FAULT at configure (statusword 0x0208, "
                               "error code 0x603F = 0x2310)")
    link.heard()
    link.sink.activate()
    assert _controlwords(link.heard()) == [0x80, *ENABLE] and link.sink.fault is None
    assert link.drive.state == ds402.OPERATION_ENABLED


def test_cia402_steps_that_cannot_complete_are_clear_errors(tmp_path) -> None:
    torque_only = tmp_path / "profiled_torque.eds"  # supports profiled torque (4), not 10
    torque_only.write_text(EDS.read_text().replace("DefaultValue=0x00000200",
                                                   "DefaultValue=0x00000008"))
    lk = Link(activate=False, drive_eds=torque_only)
    try:
        lk.sink.configure(lk.sink_bus)
        with pytest.raises(DriveError, match=r"^activate: CiA 402 node 5 shows mode 0 \(0x6061\)"
                           r" after 0x6060 = 10 \(cyclic synchronous torque\)"):
            lk.sink.activate()
        assert lk.sink.status().lifecycle == "inactive"
        assert lk.drive.state == ds402.SWITCH_ON_DISABLED  # nothing enabled
    finally:
        lk.close()
    other = tmp_path / "other.eds"  # another product's identity
    other.write_text(EDS.read_text().replace("DefaultValue=0x00000402",
                                             "DefaultValue=0x00000403"))
    lk = Link(activate=False, drive_eds=other)
    try:
        with pytest.raises(DriveError, match=r"^configure: CiA 402 node 5 has product code "
                           r"0x00000403 \(0x1018:2\)"):
            lk.sink.configure(lk.sink_bus)
        assert lk.sink.status().lifecycle == "unconfigured"
    finally:
        lk.close()
    lk = Link(activate=False)
    try:
        lk.drive.unplug()  # nobody there
        with pytest.raises(DriveError, match=r"^configure: CiA 402 node 5 does not answer: "
                           r"SDO read of 0x1018:1 failed"):
            lk.sink.configure(lk.sink_bus)
        with pytest.raises(DriveError, match=r"^activate: the sink is unconfigured"):
            lk.sink.activate()
    finally:
        lk.close()


def test_cia402_with_sync_configures_synchronous_rpdos(tmp_path) -> None:
    lk = Link(sync=True, activate=False)
    try:
        lk.sink.configure(lk.sink_bus)
        writes = _sdo(lk.heard())
        assert ("write", 0x1400, 2, 1) in writes  # synchronous, every SYNC
        assert ("write", 0x1006, 0, round(FRAME * 1e6)) in writes  # [us]
        lk.sink.activate()
        lk.settle()
        lk.run(0.01)
        ids = [c for c, _ in lk.heard() if c in (RPDO, SYNC)]
        assert ids[-4:] == [RPDO, SYNC, RPDO, SYNC]
        lk.sink.deactivate()
        lk.heard()
        lk.step()  # inactive with SYNC: the SYNC goes on (the drive watches it)
        assert [c for c, _ in lk.heard() if c in (RPDO, SYNC)] == [SYNC]
    finally:
        lk.close()


# ODrive: the frames by name, from the repo's DBC (its layouts are checked against ODrive's
# documentation in test_odrive.py).
ODRIVE_NODE = 3


class Odrive:
    """An ODrive sink, the emulated ODrive and a listener on a bus of their own."""

    def __init__(self) -> None:
        self.channel = f"odrive-{uuid.uuid4()}"
        self.bus, drive_bus, self.listener = (open_bus("virtual", self.channel)
                                              for _ in range(3))
        self.buses = [self.bus, drive_bus, self.listener]
        self.frames = OdriveFrames(ODRIVE_NODE, load_dbc())
        self.now = 0.0
        self.drive = EmulatedOdrive(drive_bus, self.frames)
        self.sink = OdriveSink(self.frames, RippleGuard(GuardConfig(fade_time=0.01)),
                               clock=lambda: self.now, frame_period=1e-3)

    def heard(self) -> list[tuple[str, dict]]:
        """The sink's frames since the last call (not the drive's heartbeats)."""
        got = []
        while (msg := self.listener.recv(timeout=0.0)) is not None:
            decoded = self.frames.decode(msg)
            if decoded[0] != "Heartbeat":
                got.append(decoded)
        return got

    def run(self, frames: int, torque: float = 0.3, poll: bool = True) -> list[float]:
        out = []
        for _ in range(frames):
            self.now += 1e-3
            self.sink.send(0, torque)
            out.append(self.sink.service())
            if poll:
                self.drive.poll(self.now)
        return out


@pytest.fixture
def od():
    rig = Odrive()
    yield rig
    rig.sink.cleanup()
    for bus in rig.buses:
        bus.shutdown()


ODRIVE_ENABLE = [("Set_Controller_Mode", {"Control_Mode": 1, "Input_Mode": 1}),
                 ("Set_Input_Torque", {"Input_Torque": 0.0}), ("Clear_Errors", {"Identify": 0}),
                 ("Set_Axis_State", {"Axis_Requested_State": AXIS_CLOSED_LOOP})]
ODRIVE_IDLE = ("Set_Axis_State", {"Axis_Requested_State": AXIS_IDLE})


def test_odrive_transitions_send_the_documented_frames(od) -> None:
    sink, drive = od.sink, od.drive
    drive.poll(0.0)  # its heartbeat
    sink.configure(od.bus)
    assert od.heard() == [] and sink.status().drive_state == "IDLE"  # configure: nothing
    sink.activate()
    assert od.heard() == ODRIVE_ENABLE  # Clear_Errors, then closed loop
    assert max(od.run(50)) == pytest.approx(0.3) and drive.axis_state == AXIS_CLOSED_LOOP
    od.heard()
    sink.deactivate()
    got = od.heard()
    torques = [s["Input_Torque"] for name, s in got[:-1]]
    assert all(name == "Set_Input_Torque" for name, _ in got[:-1]) and got[-1] == ODRIVE_IDLE
    assert torques[0] > 0 and torques[-1] == 0.0 and torques == sorted(torques, reverse=True)
    drive.poll(od.now)
    assert drive.axis_state == AXIS_IDLE and sink.status().lifecycle == "inactive"
    od.run(5)
    assert od.heard() == [] and sink.fault is None  # inactive: no frames; IDLE no fault
    sink.activate()
    assert od.heard() == ODRIVE_ENABLE

    od.run(20)
    drive.fail(0x40)  # an axis error: it disarms to IDLE
    od.run(200)
    assert sink.fault == "ODrive node 3: axis error 0x40, axis state 1"
    assert od.heard()[-1] == ("Set_Input_Torque", {"Input_Torque": 0.0})
    sink.clear_fault()
    assert od.heard() == ODRIVE_ENABLE and sink.fault is None
    assert max(od.run(200)) == pytest.approx(0.3) and drive.axis_state == AXIS_CLOSED_LOOP
    od.heard()

    sink.cleanup()
    assert od.heard() == [("Set_Input_Torque", {"Input_Torque": 0.0}), ODRIVE_IDLE]
    drive.poll(od.now)
    assert drive.axis_state == AXIS_IDLE and sink.status().lifecycle == "unconfigured"


def test_odrive_configure_needs_a_heartbeat_and_latches_an_error(od) -> None:
    with pytest.raises(DriveError, match=r"^configure: no heartbeat from ODrive node 3 "
                       r"within 0.1 s$"):
        od.sink.configure(od.bus, timeout=0.1)
    assert od.sink.status().lifecycle == "unconfigured"
    od.bus = open_bus("virtual", od.channel)  # the failed configure shut it down
    od.buses.append(od.bus)
    od.drive.fail(0x800)  # a previous run's error, latched in the drive
    od.drive.poll(0.0)
    od.sink.configure(od.bus)
    assert od.sink.fault == "ODrive node 3: axis error 0x800, axis state 1"
    od.sink.activate()  # clears it: Clear_Errors before closed loop
    od.run(5)
    assert od.sink.fault is None and od.drive.axis_error == 0
    assert od.drive.axis_state == AXIS_CLOSED_LOOP


def test_odrive_an_axis_that_never_closes_the_loop_is_a_fault(od) -> None:
    """A drive that stays IDLE (say, not calibrated): its heartbeats, sent here."""
    idle = od.frames.frame("Heartbeat", Axis_Error=0, Axis_State=AXIS_IDLE,
                           Procedure_Result=0, Trajectory_Done_Flag=0)
    od.listener.send(idle)
    od.sink.configure(od.bus)
    od.sink.activate()
    sent = []
    for k in range(700):
        if k % 100 == 0:
            od.listener.send(idle)
        sent += od.run(1, poll=False)
    assert od.sink.fault == ("ODrive node 3: not in CLOSED_LOOP_CONTROL 0.5 s after "
                             "activate (axis state 1)")
    assert max(sent[:400]) == pytest.approx(0.3) and sent[-1] == 0.0
