"""Each fault path of the CiA 402 link ends at zero torque, both in what the drive applies
and in the frames the sink sends, within drive/cia402_timing.py's bounds (and not
before the timeouts they come from): the drive's fault in its statusword, an EMCY,
the heartbeat lost both ways (a cut cable), a stalled controller (the drive's abort
connection reaction 0x6007), a lost SYNC, a failing bus."""

from __future__ import annotations

import itertools
import struct

import can
import pytest

from gear_whine_ros.drive import ds402_states as ds402
from gear_whine_ros.drive.cia402_timing import (
    HEARTBEAT_TIMEOUT,
    RPDO_DEADLINE,
    SYNC_TIMEOUT_CYCLES,
    zero_torque_bounds,
)
from tests.drive.cia402_link import FRAME, NODE, Link, first

FADE = 0.02  # [s] the guard's default fade_time
BOUNDS = zero_torque_bounds(FRAME, FADE, sync=False)
RIPPLE = 0.3  # [N m] what the controller asks for: 3 per mille of 100 N m
EARLY = FRAME / 2  # not before the timeout, a frame's time being a float
LATE = 1e-9  # [s] and within the bound, likewise


@pytest.fixture
def link():
    opened = []

    def make(**kwargs) -> Link:
        opened.append(Link(fade_time=FADE, **kwargs))
        return opened[-1]
    yield make
    for one in opened:
        one.close()


def _rpdos(link: Link) -> list[tuple[int, int]]:
    return [struct.unpack("<Hh", data) for cob, data in link.heard() if cob == 0x200 + NODE]


def _faded(steps) -> bool:
    """The frames came down in steps of the per-mille quantum, not at once."""
    frames = [s.frame for s in steps]
    return frames[0] > 0 and all(b <= a for a, b in itertools.pairwise(frames))


def _report(what: str, measured: float, bound: float) -> None:
    print(f"\n{what}: {measured * 1e3:.1f} ms (bound {bound * 1e3:.1f} ms)")


def test_a_fault_in_the_statusword_ends_at_zero_torque(link) -> None:
    lk = link()
    lk.sink.node.sdo[0x1014].raw = 0x80000000 | 0x80 + NODE  # the drive sends no EMCY
    assert lk.run(0.05)[-1].frame == pytest.approx(RIPPLE)
    fault_at = lk.now
    lk.drive.fault()
    assert lk.drive.torque() == 0.0  # its fault reaction: the torque off at once
    lk.sync()
    steps = lk.run(0.1)
    assert all(s.applied == 0.0 for s in steps)
    zero = first(steps, lambda s: s.frame == 0.0).time - fault_at
    _report("statusword fault: the sink's frames at zero", zero, BOUNDS.drive_fault)
    assert zero <= BOUNDS.drive_fault and _faded(steps)
    assert lk.sink.fault == f"CiA 402 node {NODE}: FAULT REACTION ACTIVE (statusword 0x020F)"
    assert steps[-1].state == ds402.FAULT and not [c for c, _ in lk.heard() if c == 0x80 + NODE]


def test_an_emcy_is_a_latched_fault_with_its_code_and_register(link) -> None:
    lk = link()
    lk.run(0.05)
    lk.heard()
    warned_at = lk.now
    lk.drive.warn(0x4310, 0x09)  # excess drive temperature; generic and temperature error
    lk.sync()
    steps = lk.run(0.1)
    assert lk.sink.fault == (f"CiA 402 node {NODE}: EMCY 0x4310 (Temperature), "
                             "error register 0x09")
    zero = first(steps, lambda s: s.frame == 0.0).time - warned_at
    applied = first(steps, lambda s: s.applied == 0.0).time - warned_at
    _report("EMCY: the sink's frames at zero", zero, BOUNDS.drive_fault)
    assert zero <= BOUNDS.drive_fault and applied <= BOUNDS.drive_fault and _faded(steps)
    # The drive kept operating: the sink took it out of operation once at zero.
    assert steps[-1].state == ds402.SWITCHED_ON
    rpdos = _rpdos(lk)
    assert rpdos[-1] == (0x07, 0) and max(t for _, t in rpdos) == 3  # 0.3 N m, per mille


def test_a_cut_cable_ends_at_zero_torque_on_both_sides(link) -> None:
    lk = link()
    lk.run(0.3)  # heartbeats both ways
    last_rpdo, controller_beat = lk.now, lk.sink.heartbeat.sent_at
    drive_beat = lk.drive.heartbeat.sent_at
    lk.drive.unplug()
    steps = lk.run(0.8)
    applied = first(steps, lambda s: s.applied == 0.0).time - last_rpdo
    faulted = first(steps, lambda s: s.state == ds402.FAULT).time - controller_beat
    frames = first(steps, lambda s: s.frame == 0.0).time - drive_beat
    _report("cut cable: the drive at zero after the last RPDO", applied,
            BOUNDS.controller_lost)
    _report("cut cable: the drive in FAULT after the last controller heartbeat", faulted,
            BOUNDS.controller_lost_fault)
    _report("cut cable: the sink's frames at zero after the drive's last heartbeat", frames,
            BOUNDS.drive_lost)
    assert RPDO_DEADLINE - EARLY < applied <= BOUNDS.controller_lost + LATE
    assert HEARTBEAT_TIMEOUT - EARLY < faulted <= BOUNDS.controller_lost_fault + LATE
    assert HEARTBEAT_TIMEOUT - EARLY < frames <= BOUNDS.drive_lost + LATE
    assert lk.drive.error_code == 0x8130  # heartbeat error
    assert lk.sink.fault.startswith(f"CiA 402 node {NODE}: no heartbeat for 0.50")


@pytest.mark.parametrize(("option", "ends"), [(1, ds402.FAULT),
                                              (2, ds402.SWITCH_ON_DISABLED),
                                              (3, ds402.SWITCH_ON_DISABLED)])
def test_a_stalled_controller_is_the_drives_abort_connection(link, option: int,
                                                             ends: str) -> None:
    lk = link()
    lk.sink.node.sdo[0x6007].raw = option  # 1 fault, 2 disable voltage, 3 quick stop
    lk.run(0.3)
    stalled_at, controller_beat = lk.now, lk.sink.heartbeat.sent_at
    steps = lk.run(0.7, serve=False)  # the sink's cycle stops, the drive's goes on
    applied = first(steps, lambda s: s.applied == 0.0).time - stalled_at
    reacted = first(steps, lambda s: s.state == ends).time - controller_beat
    assert RPDO_DEADLINE - EARLY < applied <= BOUNDS.controller_lost + LATE
    assert HEARTBEAT_TIMEOUT - EARLY < reacted <= BOUNDS.controller_lost_fault + LATE
    resumed = lk.run(0.05)  # it hears the drive's EMCY and state: zero from the first frame
    assert all(s.frame == 0.0 and s.applied == 0.0 for s in resumed)
    assert lk.sink.fault == (f"CiA 402 node {NODE}: EMCY 0x8130 (Monitoring), "
                             "error register 0x11")


def test_a_lost_sync_faults_the_drive_at_zero_torque(link) -> None:
    lk = link(sync=True)
    assert lk.drive.settings["rpdo_type"] == 1 and lk.drive.settings["cycle"] == 500
    assert lk.run(0.05)[-1].applied == pytest.approx(RIPPLE)
    last_sync = lk.now
    steps = lk.run(0.01, serve=False)
    faulted = first(steps, lambda s: s.state in (ds402.FAULT_REACTION_ACTIVE, ds402.FAULT)
                    and s.applied == 0.0).time - last_sync
    bound = zero_torque_bounds(FRAME, FADE, sync=True).sync_lost
    _report("lost SYNC: the drive faulted at zero after the last SYNC", faulted, bound)
    assert SYNC_TIMEOUT_CYCLES * FRAME - EARLY < faulted <= bound + LATE
    assert lk.drive.error_code == 0x8100
    resumed_at = lk.now
    zero = first(lk.run(0.05), lambda s: s.frame == 0.0).time - resumed_at
    assert zero <= BOUNDS.drive_fault  # it hears the EMCY and the statusword, and fades out
    assert lk.sink.fault == (f"CiA 402 node {NODE}: EMCY 0x8100 (Monitoring), "
                             "error register 0x11")


def test_a_synchronous_rpdo_waits_for_its_sync(link) -> None:
    lk = link(sync=True)
    lk.run(0.05)
    heard = lk.heard()
    rpdo, sync = 0x200 + NODE, 0x80
    ids = [c for c, _ in heard if c in (rpdo, sync)]
    assert ids[-20:] == [rpdo, sync] * 10  # each RPDO, then the SYNC that applies it
    assert all(data == b"" for c, data in heard if c == sync)
    lk.listener.send(can.Message(arbitration_id=rpdo, is_extended_id=False,
                                 data=struct.pack("<Hh", 0x0F, 200)))
    assert lk.drive.wait_for(lk.sink.rpdos_sent + 1)
    assert lk.drive.torque() == pytest.approx(RIPPLE)  # held until the SYNC
    lk.listener.send(can.Message(arbitration_id=sync, is_extended_id=False))
    assert lk.drive.wait_for(lk.sink.rpdos_sent + 1, lk.sink.syncs_sent + 1)
    assert lk.drive.torque() == pytest.approx(20.0)


def test_a_failing_bus_is_a_fault_not_a_traceback(link) -> None:
    lk = link()
    lk.run(0.01)
    lk.sink_bus.shutdown()  # the interface went away (bus off, unplugged)
    assert lk.step(serve=True, poll=False).frame == 0.0
    assert lk.sink.fault is not None and "CAN bus failed" in lk.sink.fault
    lk.sink.cleanup()  # still ends without a traceback
    assert lk.sink.lifecycle == "unconfigured"
