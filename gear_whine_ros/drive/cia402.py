"""CiA 402 cyclic synchronous torque over CANopen (python-canopen): the torque sink, the
CANopen master of one drive (no ROS; the emulated drive is drive/emulated_cia402.py).

The object dictionary (drive/cia402_od.py): RPDO1 carries the controlword 0x6040 and
the target torque 0x6071 (INT16, per mille of the rated torque 0x6076); TPDO1 the
statusword 0x6041 and the mode display 0x6061, which the drive sends on each change and
on its event timer. The lifecycle (drive/lifecycle.py):

* configure(bus): the identity 0x1018 read by SDO (vendor id and product code as the
  EDS's, else DriveError); the drive's side of the link written by SDO: producer
  heartbeat 0x1017, its consumer 0x1016 of this sink's heartbeat, abort connection
  0x6007 = 1 (a lost link is a fault), quick stop option 0x605A = 2 (quick stop, then
  SWITCH ON DISABLED), RPDO1's transmission type 0x1400:2 (1 with SYNC: applied on the
  next SYNC; 255 without) and the communication cycle period 0x1006 (the frame period
  with SYNC, else 0); NMT operational; disable voltage (0x00): SWITCH ON DISABLED. A
  drive in FAULT is latched;
* activate(): a fault reset (0x80) if the drive is in FAULT; 0x6060 = 10 (cyclic
  synchronous torque) written and 0x6061 read back (another mode: DriveError); the
  controlwords 0x06, 0x07, 0x0F from where the drive is, each confirmed by the
  statusword within STATE_TIMEOUT; the ripple fades in;
* service(now): this sink's heartbeat every MASTER_HEARTBEAT_PERIOD; while active,
  RPDO1 with the guarded torque quantised to per mille; with SYNC, the SYNC (0x80)
  after it (also while inactive). Watched: the statusword (fault bit, leaving
  OPERATION ENABLED, a mode display other than 10), EMCY (0x80 + node id: its error
  code and error register), the drive's heartbeat (none for HEARTBEAT_TIMEOUT), the
  bus: each a latched fault, the ripple fades out, then disable operation (0x07);
* deactivate(): the ripple faded to zero, then disable operation (0x07): SWITCHED ON;
* cleanup(): zero torque with 0x07, disable voltage (0x00), the drive's heartbeat
  consumer and SYNC monitoring off (0x1016:1, 0x1006 = 0: the silence that follows is
  no fault), NMT pre-operational, the bus shut down;
* clear_fault(): a fault reset (0x80) if the drive is in FAULT; while active, back to
  OPERATION ENABLED as activate does;
* quick_stop(): the quick stop command (0x02): zero torque at once, QUICK STOP ACTIVE,
  then SWITCH ON DISABLED; the sink inactive.

How soon each fault path ends at zero torque: drive/cia402_timing.py (at the defaults:
21 ms after a drive fault, 0.521 s after the drive's last heartbeat; the drive itself
at zero 0.1005 s after the controller's last frame, 2.5 ms after its last SYNC).
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time

import can
import canopen

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.drive import ds402_states as ds402
from gear_whine_ros.drive.bus_load import drive_traffic
from gear_whine_ros.drive.canopen_heartbeat import (
    OPERATIONAL,
    HeartbeatConsumer,
    HeartbeatProducer,
    cob_id,
)
from gear_whine_ros.drive.cia402_od import (
    EDS,
    MODE_CST,
    NODE_IDS,
    PER_MILLE,
    RPDO1,
    SDO_OBJECTS,
    TPDO1,
    check_od,
    load_od,
    od_value,
    per_mille,
)
from gear_whine_ros.drive.cia402_timing import (
    DRIVE_HEARTBEAT_PERIOD,
    HEARTBEAT_TIMEOUT,
    MASTER_HEARTBEAT_PERIOD,
    MASTER_NODE_ID,
    STATE_TIMEOUT,
)
from gear_whine_ros.drive.lifecycle import (
    ACTIVE,
    INACTIVE,
    UNCONFIGURED,
    DriveError,
    DriveStatus,
    SinkLifecycle,
)
from gear_whine_ros.drive.ripple_guard import RippleGuard

DISABLE_VOLTAGE, SHUTDOWN, SWITCH_ON, ENABLE_OPERATION = 0x00, 0x06, 0x07, 0x0F
DISABLE_OPERATION = SWITCH_ON  # 0x07 from OPERATION ENABLED: transition 5
QUICK_STOP = 0x02  # transition 11 from OPERATION ENABLED
ABORT_FAULT = 1  # 0x6007: a lost link is a fault (transition 13)
QUICK_STOP_TO_DISABLED = 2  # 0x605A: quick stop ramp, then SWITCH ON DISABLED
# The controlwords from each state to OPERATION ENABLED, with the state each leads to.
ENABLE_PATH = {
    ds402.SWITCH_ON_DISABLED: ((SHUTDOWN, ds402.READY), (SWITCH_ON, ds402.SWITCHED_ON),
                               (ENABLE_OPERATION, ds402.OPERATION_ENABLED)),
    ds402.READY: ((SWITCH_ON, ds402.SWITCHED_ON), (ENABLE_OPERATION, ds402.OPERATION_ENABLED)),
    ds402.SWITCHED_ON: ((ENABLE_OPERATION, ds402.OPERATION_ENABLED),),
    ds402.OPERATION_ENABLED: (),
}
_BUS_ERRORS = (can.CanError, OSError, RuntimeError)  # canopen: RuntimeError, no bus
_SDO_ERRORS = (canopen.SdoCommunicationError, canopen.SdoAbortedError, *_BUS_ERRORS)


def _ms(seconds: float) -> int:
    return round(seconds * 1000)


class Cia402Sink(SinkLifecycle):
    """The FxLMS torque sink for a CiA 402 drive in cyclic synchronous torque."""

    heartbeat_timeout = HEARTBEAT_TIMEOUT

    def __init__(self, node_id: int, rated_torque: float, guard: RippleGuard,
                 clock=time.monotonic, eds=EDS, frame_period: float = 1e-4,
                 sync: bool = False, master_node_id: int = MASTER_NODE_ID,
                 bitrate: float = 1.0e6) -> None:
        if not (rated_torque > 0):
            raise ParameterError(f"rated torque {rated_torque!r} must be > 0 N m")
        od = load_od(node_id, eds)
        check_od(od, eds)
        if master_node_id not in NODE_IDS or master_node_id == node_id:
            raise ParameterError(f"the sink's CANopen node id {master_node_id!r} must be "
                                 f"1-127 and not the drive's ({node_id})")
        super().__init__(guard, clock, frame_period,
                         drive_traffic("cia402", 1.0 / frame_period, sync), bitrate)
        self.od, self.eds, self.node_id, self.rated = od, eds, node_id, rated_torque
        self.sync, self.master_id = bool(sync), master_node_id
        self.rpdo_cob = od_value(od, 0x1400, 1) & 0x7FF
        self.tpdo_cob = od_value(od, 0x1800, 1) & 0x7FF
        self.sync_cob = od_value(od, 0x1005) & 0x7FF
        self.network: canopen.Network | None = None
        self.node: canopen.RemoteNode | None = None
        # What the network's thread heard, taken by service() (the sink's cycle).
        self.inbox = threading.Condition()
        self.statusword: int | None = None
        self.mode_display: int | None = None
        self.emcys: list[canopen.emcy.EmcyError] = []
        self.beats = 0  # the drive's heartbeats heard
        self.frames_heard = 0  # the drive's TPDO1, heartbeats, EMCY, since constructed
        self.bad_frames = 0
        self.beats_seen = 0
        self.drive_heartbeat = HeartbeatConsumer(HEARTBEAT_TIMEOUT)
        self.heartbeat = HeartbeatProducer(MASTER_HEARTBEAT_PERIOD)
        self.controlword = DISABLE_VOLTAGE
        self.rpdos_sent = self.syncs_sent = 0
        # canopen's log: the sink says what failed itself (a DriveError, a latched fault).
        logging.getLogger("canopen").setLevel(logging.CRITICAL)

    @property
    def name(self) -> str:
        return f"CiA 402 node {self.node_id}"

    # The network's thread: record only.
    def _on_tpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.inbox:
            self.frames_heard += 1
            if len(data) != TPDO1.size:
                self.bad_frames += 1  # not this mapping: ignored
                return
            self.statusword, self.mode_display = TPDO1.unpack(bytes(data))
            self.inbox.notify_all()

    def _on_heartbeat(self, state: int) -> None:
        with self.inbox:
            self.frames_heard += 1
            self.beats += 1

    def _on_emcy(self, entry: canopen.emcy.EmcyError) -> None:
        with self.inbox:
            self.frames_heard += 1
            self.emcys.append(entry)

    # The lifecycle.
    def configure(self, bus: can.BusABC, timeout: float = STATE_TIMEOUT) -> None:
        """Take the bus, check the drive and set its side of the link (module doc)."""
        self._require("configure", UNCONFIGURED)
        network = canopen.Network(bus)
        network.NOTIFIER_CYCLE = 0.05  # [s] so that disconnecting takes no longer
        node = canopen.RemoteNode(self.node_id, self.od)
        network.add_node(node)
        node.nmt.add_heartbeat_callback(self._on_heartbeat)
        node.emcy.add_callback(self._on_emcy)
        network.subscribe(self.tpdo_cob, self._on_tpdo)
        with self.inbox:
            self.statusword = self.mode_display = None
            self.emcys, self.beats, self.beats_seen = [], 0, 0
        network.connect()
        self.network, self.node = network, node
        try:
            self._check_identity()
            self._write_link()
            word = self._settle(timeout)
        except DriveError:
            self._disconnect()
            raise
        with self.inbox:
            self.statusword = word
        self.lifecycle, self.fault = INACTIVE, None
        self.drive_heartbeat.expect(self.clock())
        self.heartbeat.sent_at = -math.inf
        if word & ds402.FAULT_BIT:
            code = self._quiet_read(0x603F)
            self._latch(f"{self.name}: {ds402.state_of(word)} at configure (statusword "
                        f"0x{word:04X}, error code 0x603F = "
                        f"{'?' if code is None else f'0x{code:04X}'})")

    def _check_identity(self) -> None:
        for sub, what in ((1, "vendor id"), (2, "product code")):
            want, got = od_value(self.od, 0x1018, sub), self._read("configure", 0x1018, sub)
            if got != want:
                raise DriveError(f"configure: {self.name} has {what} 0x{got:08X} (0x1018:{sub}), "
                                 f"the EDS {self.eds} describes 0x{want:08X}: another drive "
                                 "or another EDS")

    def _write_link(self) -> None:
        cycle = round(self.frame_period * 1e6) if self.sync else 0  # [us]
        for index, sub, value in (
                (0x1017, 0, _ms(DRIVE_HEARTBEAT_PERIOD)),
                (0x1016, 1, self.master_id << 16 | _ms(HEARTBEAT_TIMEOUT)),
                (0x6007, 0, ABORT_FAULT), (0x605A, 0, QUICK_STOP_TO_DISABLED),
                (0x1400, 2, 1 if self.sync else 255), (0x1006, 0, cycle)):
            self._write("configure", index, sub, value)
        try:
            self.node.nmt.state = "OPERATIONAL"
            self._transmit(DISABLE_VOLTAGE, 0)
        except _BUS_ERRORS as exc:
            raise DriveError(f"configure: {self.name}: CAN bus failed: "
                             f"{' '.join(str(exc).split())}") from None

    def _settle(self, timeout: float) -> int:
        """The statusword, once the drive is out of NOT READY TO SWITCH ON (power on)."""
        deadline = time.monotonic() + timeout
        while ds402.state_of(word := self._read("configure", 0x6041)) == ds402.NOT_READY:
            if time.monotonic() > deadline:
                raise DriveError(f"configure: {self.name} still NOT READY TO SWITCH ON "
                                 f"after {timeout:g} s (statusword 0x{word:04X})")
            time.sleep(0.01)
        return word

    def activate(self) -> None:
        """To OPERATION ENABLED in mode 10 (module doc); the ripple fades in."""
        self._require("activate", INACTIVE)
        self.fault = None
        try:
            self._enable("activate")
        except DriveError:
            # Wherever the enable stopped: out of operation at zero torque (0x07).
            with contextlib.suppress(*_BUS_ERRORS):
                self._transmit(DISABLE_OPERATION, 0)
            raise
        self._start_active()

    def _enable(self, step: str) -> None:
        state = self._reset_if_faulted(step)
        self._write(step, 0x6060, 0, MODE_CST)
        mode = self._read(step, 0x6061)
        if mode != MODE_CST:
            raise DriveError(f"{step}: {self.name} shows mode {mode} (0x6061) after 0x6060 = "
                             f"{MODE_CST} (cyclic synchronous torque): not supported?")
        if state not in ENABLE_PATH:
            raise DriveError(f"{step}: {self.name} is in {state}, no way to OPERATION ENABLED")
        for controlword, reached in ENABLE_PATH[state]:
            self._command(step, controlword)
            self._wait_state(step, reached)

    def _reset_if_faulted(self, step: str) -> str:
        """The drive's state, after a fault reset (0x80, a rising edge) if in FAULT."""
        state = self._drive_state(step)
        if state == ds402.FAULT_REACTION_ACTIVE:
            self._wait_state(step, ds402.FAULT)
            state = ds402.FAULT
        if state == ds402.QUICK_STOP_ACTIVE:  # quick stop option 2: disabled next
            self._command(step, DISABLE_VOLTAGE)
            self._wait_state(step, ds402.SWITCH_ON_DISABLED)
            state = ds402.SWITCH_ON_DISABLED
        if state != ds402.FAULT:
            return state
        if self.controlword & ds402.FAULT_RESET:
            self._command(step, DISABLE_VOLTAGE)  # bit 7 low first: the reset is its edge
        self._command(step, ds402.FAULT_RESET)
        self._wait_state(step, ds402.SWITCH_ON_DISABLED)
        return ds402.SWITCH_ON_DISABLED

    def deactivate(self) -> None:
        """The ripple faded to zero, then disable operation: SWITCHED ON. The sink is
        inactive after it even if the drive does not confirm (then a DriveError)."""
        self._require("deactivate", ACTIVE)
        self._fade_out()
        self.lifecycle = INACTIVE
        self._update_guard()
        self._command("deactivate", DISABLE_OPERATION)
        if self._drive_state("deactivate") not in (ds402.FAULT, ds402.FAULT_REACTION_ACTIVE):
            self._wait_state("deactivate", ds402.SWITCHED_ON)

    def quick_stop(self) -> None:
        """The drive's quick stop (0x02): zero torque at once, QUICK STOP ACTIVE, then
        SWITCH ON DISABLED (0x605A = 2); the sink inactive, activate() enables again."""
        self._require("quick_stop", ACTIVE, INACTIVE)
        self.guard.zero()
        self.lifecycle = INACTIVE
        self._update_guard()
        self._command("quick_stop", QUICK_STOP)
        self._wait_state("quick_stop", ds402.QUICK_STOP_ACTIVE, ds402.SWITCH_ON_DISABLED)

    def clear_fault(self) -> None:
        """The drive's fault reset and the latched fault cleared; while active, back to
        OPERATION ENABLED (the ripple fades in again)."""
        self._require("clear_fault", INACTIVE, ACTIVE)
        self.fault = None
        if self.lifecycle == ACTIVE:
            self.lifecycle = INACTIVE  # until enabled again: the watch expects no operation
            try:
                self._enable("clear_fault")
            except DriveError as exc:
                self.lifecycle = ACTIVE
                self._latch(str(exc))
                raise
            self._start_active()
        else:
            self._reset_if_faulted("clear_fault")

    def cleanup(self) -> None:
        """Zero torque, SWITCH ON DISABLED, the link's monitoring off, the bus shut down."""
        if not self._leave():
            return
        with contextlib.suppress(*_BUS_ERRORS):  # a bus gone: the drive's deadline zeroes it
            self._transmit(DISABLE_OPERATION, 0)
            self._transmit(DISABLE_VOLTAGE, 0)
        with contextlib.suppress(DriveError):  # a drive gone: nothing left to switch off
            self._write("cleanup", 0x1016, 1, 0)
            self._write("cleanup", 0x1006, 0, 0)
        with contextlib.suppress(*_BUS_ERRORS):
            self.node.nmt.state = "PRE-OPERATIONAL"
        self._disconnect()

    def _disconnect(self) -> None:
        with contextlib.suppress(Exception):  # canopen re-raises its notifier's errors here
            self.network.disconnect()  # shuts the bus down
        self.network = self.node = None

    # The cycle.
    def service(self, now: float | None = None) -> float:
        """The cycle at `now` [s] (module doc); returns the torque its RPDO carries [N m]
        (per mille steps; 0 without one)."""
        if self.lifecycle == UNCONFIGURED:
            return 0.0
        now = self.clock() if now is None else now
        try:
            self._watch(now)
            if self.heartbeat.due(now):
                self.network.send_message(cob_id(self.master_id), bytes([OPERATIONAL]))
            if self.lifecycle != ACTIVE:
                if self.sync:
                    self._send_sync()
                return 0.0
            value = per_mille(self.guard.command(now, self.command.at(now)), self.rated)
            faded = self.fault is not None and value == 0 and self.guard.gain == 0.0
            self._transmit(DISABLE_OPERATION if faded else ENABLE_OPERATION, value)
        except _BUS_ERRORS as exc:  # the drive's RPDO deadline and 0x6007 take over
            self._latch(f"{self.name}: CAN bus failed: {' '.join(str(exc).split())}")
            return 0.0
        self.sent += 1
        self.last_torque = value * self.rated / PER_MILLE
        return self.last_torque

    def _watch(self, now: float) -> None:
        with self.inbox:
            word, mode, emcys, beats = self.statusword, self.mode_display, self.emcys, self.beats
            self.emcys = []
        if beats != self.beats_seen:
            self.beats_seen = beats
            self.drive_heartbeat.beat(now)
        for e in emcys:
            if e.code & 0xFF00:  # 0x00xx: error reset, no error
                self._latch(f"{self.name}: EMCY 0x{e.code:04X} ({e.get_desc() or 'unknown'}), "
                            f"error register 0x{e.register:02X}")
        if word is not None:
            state = ds402.state_of(word)
            operating = self.lifecycle == ACTIVE and self.fault is None
            if word & ds402.FAULT_BIT:
                self._latch(f"{self.name}: {state} (statusword 0x{word:04X})")
            elif operating and state != ds402.OPERATION_ENABLED:
                self._latch(f"{self.name}: left OPERATION ENABLED for {state} "
                            f"(statusword 0x{word:04X})")
            elif operating and mode != MODE_CST:
                self._latch(f"{self.name}: mode of operation display 0x6061 = {mode}, "
                            f"not {MODE_CST}")
        if self.drive_heartbeat.lost(now):
            self._latch(f"{self.name}: no heartbeat for {self.drive_heartbeat.age(now):.2f} s "
                        f"(> {HEARTBEAT_TIMEOUT:g} s)")

    def status(self) -> DriveStatus:
        with self.inbox:
            word = self.statusword
        state = ds402.state_of(word) if word is not None else "unknown"
        return self._status(state, self.drive_heartbeat.age(self.clock()))

    # Frames and SDO.
    def _transmit(self, controlword: int, target: int) -> None:
        """RPDO1 (and with SYNC the SYNC that applies it)."""
        self.network.send_message(self.rpdo_cob, RPDO1.pack(controlword, target))
        self.controlword = controlword
        self.rpdos_sent += 1
        if self.sync:
            self._send_sync()

    def _send_sync(self) -> None:
        self.network.send_message(self.sync_cob, b"")
        self.syncs_sent += 1

    def _command(self, step: str, controlword: int) -> None:
        try:
            self._transmit(controlword, 0)
        except _BUS_ERRORS as exc:
            raise DriveError(f"{step}: {self.name}: CAN bus failed: "
                             f"{' '.join(str(exc).split())}") from None

    def _drive_state(self, step: str) -> str:
        with self.inbox:
            word = self.statusword
        return ds402.state_of(self._read(step, 0x6041) if word is None else word)

    def _wait_state(self, step: str, *states: str, timeout: float = STATE_TIMEOUT) -> None:
        """Until the statusword (TPDO1, else read by SDO at the end) shows one of `states`."""
        with self.inbox:
            self.inbox.wait_for(lambda: self.statusword is not None
                                and ds402.state_of(self.statusword) in states, timeout)
            word = self.statusword
        if word is None or ds402.state_of(word) not in states:
            word = self._read(step, 0x6041)
            with self.inbox:
                self.statusword = word
        if ds402.state_of(word) not in states:
            raise DriveError(f"{step}: {self.name} did not reach {' or '.join(states)} within "
                             f"{timeout:g} s (statusword 0x{word:04X}: {ds402.state_of(word)})")

    def _variable(self, index: int, sub: int):
        obj = self.node.sdo[index]
        return obj if isinstance(obj, canopen.sdo.SdoVariable) else obj[sub]

    def _read(self, step: str, index: int, sub: int = 0) -> int:
        try:
            return self._variable(index, sub).raw
        except _SDO_ERRORS as exc:
            raise DriveError(f"{step}: {self.name} does not answer: SDO read of "
                             f"0x{index:04X}:{sub} failed: {' '.join(str(exc).split())}") from None

    def _write(self, step: str, index: int, sub: int, value: int) -> None:
        try:
            self._variable(index, sub).raw = value
        except _SDO_ERRORS as exc:
            raise DriveError(f"{step}: {self.name} refused 0x{index:04X}:{sub} = {value} "
                             f"({SDO_OBJECTS.get(index, 'PDO')}): "
                             f"{' '.join(str(exc).split())}") from None

    def _quiet_read(self, index: int) -> int | None:
        try:
            return self._read("status", index)
        except DriveError:
            return None
