"""An emulated CiA 402 torque drive on the bus (no ROS): a canopen `LocalNode` answering
SDO from the EDS's object dictionary, running the DS402 state machine of
drive/ds402_states.py, for the tests and the emulated-drive node.

The network's thread handles the frames, as a drive's CAN stack would: NMT, SDO,
RPDO1 (controlword, target torque: applied at once with transmission type 255, at the
next SYNC with 1-240), SYNC, the controller's heartbeat. `poll(now)` is the drive's
cycle on its clock: the automatic transitions (power on done, fault reaction done,
quick stop done), its heartbeat (0x1017), TPDO1's event timer (0x1800:5), and the
monitoring: the controller's heartbeat (0x1016) and the SYNC (SYNC_TIMEOUT_CYCLES x
0x1006) lost are an abort connection event, with an EMCY, handled as 0x6007 says
(0: nothing, 1: fault, 2: disable voltage, 3: quick stop). Both watches start at the
first heartbeat or SYNC (CiA 301).

TPDO1 (statusword, mode display) goes out on each change and on its event timer, in
NMT operational. The torque is the target (per mille of the rated torque), applied in
OPERATION ENABLED, mode 10 and NMT operational only, and while RPDO1 keeps coming
within its deadline (0x1400:5): a controller that stops leaves the motor at zero. A
fault (`fault()`, or a lost link with 0x6007 = 1) enters FAULT REACTION ACTIVE with
the torque off at once and FAULT at the next cycle; 0x603F and 0x1001 say what, and an
EMCY goes out (on 0x1014, unless its bit 31 says there is none). A fault reset clears
them and sends the EMCY error reset.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time

import can
import canopen

from gear_whine_ros.drive import ds402_states as ds402
from gear_whine_ros.drive.canopen_heartbeat import (
    HeartbeatConsumer,
    HeartbeatProducer,
    cob_id,
)
from gear_whine_ros.drive.cia402_od import (
    EDS,
    MODE_CST,
    PER_MILLE,
    RPDO1,
    TPDO1,
    check_od,
    load_od,
    od_value,
)
from gear_whine_ros.drive.cia402_timing import SYNC_TIMEOUT_CYCLES

HEARTBEAT_LOST = 0x8130  # EMCY error codes (CiA 301): life guard or heartbeat error
SYNC_LOST = 0x8100  # communication, generic (as couplers report their SYNC monitoring)
OVERCURRENT = 0x2310  # CiA 402: continuous over current
COMMUNICATION_ERROR = 0x11  # error register 0x1001: generic error, communication error
CURRENT_ERROR = 0x03  # generic error, current
EMCY = struct.Struct("<HB5x")  # error code, error register, manufacturer's 5 bytes
EMCY_NOT_VALID = 0x80000000  # 0x1014 bit 31
VALUE_RANGE_EXCEEDED = 0x06090030  # SDO abort code
NMT_CODES = {"INITIALISING": 0x00, "STOPPED": 0x04, "OPERATIONAL": 0x05,
             "PRE-OPERATIONAL": 0x7F}
# The objects whose value the drive acts on: (index, sub-index).
SETTINGS = {"heartbeat": (0x1017, 0), "consumer": (0x1016, 1), "abort": (0x6007, 0),
            "quick_stop": (0x605A, 0), "cycle": (0x1006, 0), "rpdo_type": (0x1400, 2),
            "rpdo_deadline": (0x1400, 5), "tpdo_timer": (0x1800, 5), "emcy": (0x1014, 0),
            "modes": (0x6502, 0)}
_BUS_ERRORS = (can.CanError, OSError, RuntimeError)


class EmulatedCia402:
    """A CiA 402 torque drive on the bus (its own canopen network and thread)."""

    def __init__(self, bus: can.BusABC, node_id: int, rated_torque: float,
                 clock=time.monotonic, eds=EDS) -> None:
        od = load_od(node_id, eds)
        check_od(od, eds)
        self.rated, self.clock = rated_torque, clock
        self.settings = {name: od_value(od, *key) for name, key in SETTINGS.items()}
        self.lock = threading.Condition()
        self.state = ds402.NOT_READY
        self.controlword = 0
        self.mode = 0  # 0x6061, what it runs
        self.target = 0  # [per mille] applied
        self.pending: tuple[int, int] | None = None  # a synchronous RPDO until its SYNC
        self.rpdo_at = -math.inf  # [s]
        self.error_code = self.error_register = 0
        self.warning = False
        self.rpdos = self.syncs = self.bad_frames = 0
        self.frames_sent = 0  # boot-up, heartbeats, TPDO1, EMCY (not SDO answers)
        self.tpdo_sent: tuple[int, int] | None = None
        self.tpdo_at = -math.inf
        self.heartbeat = HeartbeatProducer(self.settings["heartbeat"] / 1000)
        self.controller = HeartbeatConsumer(0.0)
        self.controller_cob: int | None = None
        self.sync_watch = HeartbeatConsumer(0.0)
        self.unplugged = False
        self.node = canopen.LocalNode(node_id, od)
        # canopen's NMT slave sends the heartbeat from a thread on wall time once 0x1017
        # is written; this drive sends it from its cycle, on its clock.
        self.node.nmt.start_heartbeat = lambda heartbeat_time_ms: None
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        self.network = canopen.Network(bus)
        self.network.NOTIFIER_CYCLE = 0.05  # [s] so that disconnecting takes no longer
        self.network.add_node(self.node)
        self.rpdo_cob = od_value(od, 0x1400, 1) & 0x7FF
        self.tpdo_cob = od_value(od, 0x1800, 1) & 0x7FF
        self.network.subscribe(self.rpdo_cob, self._on_rpdo)
        self.network.subscribe(od_value(od, 0x1005) & 0x7FF, self._on_sync)
        self.network.subscribe(0x000, self._on_nmt)  # after the NMT slave's own handler
        self._set_consumer(self.settings["consumer"])
        self._set_cycle(self.settings["cycle"])
        self.network.connect()
        self._send(cob_id(node_id), bytes([0x00]))  # boot-up
        self.node.nmt.state = "PRE-OPERATIONAL"

    @property
    def operational(self) -> bool:
        return self.node.nmt.state == "OPERATIONAL"

    # SDO: the objects that are the drive's state, and the settings it acts on.
    def _on_read(self, index: int, subindex: int, od) -> int | None:
        with self.lock:
            return {0x6041: self._statusword(), 0x6061: self.mode, 0x603F: self.error_code,
                    0x1001: self.error_register,
                    0x6077: self.target if self._applying(self.clock()) else 0}.get(index)

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        value = od.decode_raw(data)
        with self.lock:
            if index == 0x6060:
                self._select_mode(value)
            for name, key in SETTINGS.items():
                if key == (index, subindex):
                    self._set(name, value)

    def _set(self, name: str, value: int) -> None:
        if name == "quick_stop" and value not in ds402.QUICK_STOP_OPTIONS:
            raise canopen.SdoAbortedError(VALUE_RANGE_EXCEEDED)
        if name == "abort" and value not in range(4):
            raise canopen.SdoAbortedError(VALUE_RANGE_EXCEEDED)
        self.settings[name] = value
        if name == "heartbeat":
            self.heartbeat.period = value / 1000
        elif name == "consumer":
            self._set_consumer(value)
        elif name == "cycle":
            self._set_cycle(value)

    def _select_mode(self, mode: int) -> None:
        """0x6060: a mode 0x6502 lists is run (0x6061 shows it); another one is not, and
        0x6061 keeps showing the mode it runs (a master must read it back)."""
        supported = mode == 0 or (mode == MODE_CST and self.settings["modes"] & 0x200)
        if supported:
            self.mode = mode
            self._tpdo_on_change()

    def _set_consumer(self, value: int) -> None:
        """0x1016:1: bits 16-23 the controller's node id, bits 0-15 its time [ms]."""
        if self.controller_cob is not None:
            self.network.unsubscribe(self.controller_cob, self._on_controller_heartbeat)
            self.controller_cob = None
        self.controller = HeartbeatConsumer((value & 0xFFFF) / 1000)
        node = value >> 16 & 0x7F
        if node and value & 0xFFFF:
            self.controller_cob = cob_id(node)
            self.network.subscribe(self.controller_cob, self._on_controller_heartbeat)

    def _set_cycle(self, cycle_us: int) -> None:
        self.sync_watch = HeartbeatConsumer(SYNC_TIMEOUT_CYCLES * cycle_us * 1e-6)

    # Frames, in the network's thread.
    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self.rpdos += 1
            if len(data) != RPDO1.size:
                self.bad_frames += 1  # not this mapping: ignored, as a drive would
            elif self.operational:
                self.rpdo_at = self.clock()
                command = RPDO1.unpack(bytes(data))
                if 1 <= self.settings["rpdo_type"] <= 240:
                    self.pending = command
                else:
                    self._apply(*command)
            self.lock.notify_all()

    def _on_sync(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self.syncs += 1
            self.sync_watch.beat(self.clock())
            if self.pending is not None:
                self._apply(*self.pending)
                self.pending = None
            self.lock.notify_all()

    def _on_nmt(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self._tpdo_on_change()  # operational now: TPDO1 says the state

    def _on_controller_heartbeat(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.lock:
            self.controller.beat(self.clock(), data[0] if data else None)

    def _apply(self, controlword: int, target: int) -> None:
        rising = controlword & ds402.FAULT_RESET and not self.controlword & ds402.FAULT_RESET
        self.state = ds402.next_state(self.state, controlword, self.controlword,
                                      self.settings["quick_stop"])
        if rising:
            self._reset_errors()
        self.controlword, self.target = controlword, target
        self._tpdo_on_change()

    # The drive's cycle.
    def poll(self, now: float | None = None) -> None:
        """One cycle at `now` [s] (module doc)."""
        now = self.clock() if now is None else now
        with self.lock:
            self.state = ds402.automatic(self.state, self.settings["quick_stop"])
            if self.controller.lost(now):
                self._abort_connection(HEARTBEAT_LOST)
            if self.sync_watch.lost(now):
                self._abort_connection(SYNC_LOST)
            self._tpdo_on_change()
            if self.heartbeat.due(now):
                self._send(cob_id(self.node.id), bytes([NMT_CODES.get(self.node.nmt.state, 0)]))
            timer = self.settings["tpdo_timer"] / 1000
            if self.operational and timer > 0 and now - self.tpdo_at >= timer:
                self._send_tpdo(now)

    def _abort_connection(self, code: int) -> None:
        """A lost link: the EMCY, then the reaction 0x6007 asks for."""
        option = self.settings["abort"]
        self._emcy(code, COMMUNICATION_ERROR)
        if option == 1:
            self._fault(code, COMMUNICATION_ERROR, emcy=False)
        elif option in (2, 3):  # as a disable voltage (0x00) or a quick stop (0x02) would
            self.state = ds402.next_state(self.state, 0x00 if option == 2 else 0x02,
                                          self.controlword, self.settings["quick_stop"])
            self._tpdo_on_change()

    def fault(self, code: int = OVERCURRENT, register: int = CURRENT_ERROR) -> None:
        """An error the drive detects itself (an overcurrent by default)."""
        with self.lock:
            self._fault(code, register)

    def warn(self, code: int, register: int) -> None:
        """A warning: statusword bit 7 and an EMCY; the drive keeps its state."""
        with self.lock:
            self.warning = True
            self._emcy(code, register)
            self._tpdo_on_change()

    def _fault(self, code: int, register: int, emcy: bool = True) -> None:
        if self.state in (ds402.FAULT_REACTION_ACTIVE, ds402.FAULT):
            return
        self.error_code, self.error_register = code, register
        self.state = ds402.FAULT_REACTION_ACTIVE  # transition 13: the torque off now
        self._tpdo_on_change()
        if emcy:
            self._emcy(code, register)

    def _reset_errors(self) -> None:
        had = self.error_code or self.warning
        self.error_code = self.error_register = 0
        self.warning = False
        if had:
            self._emcy(0x0000, 0x00)  # error reset

    # What goes out.
    def _statusword(self) -> int:
        return ds402.statusword(self.state, self.warning)

    def _tpdo_on_change(self) -> None:
        if self.operational and (self._statusword(), self.mode) != self.tpdo_sent:
            self._send_tpdo(self.clock())

    def _send_tpdo(self, now: float) -> None:
        self.tpdo_sent, self.tpdo_at = (self._statusword(), self.mode), now
        self._send(self.tpdo_cob, TPDO1.pack(*self.tpdo_sent))

    def _emcy(self, code: int, register: int) -> None:
        cob = self.settings["emcy"]
        if not cob & EMCY_NOT_VALID:
            self._send(cob & 0x7FF, EMCY.pack(code, register))

    def _send(self, cob: int, data: bytes) -> None:
        if self.unplugged:
            return
        with contextlib.suppress(*_BUS_ERRORS):  # a lost bus: the monitoring sees to it
            self.network.send_message(cob, data)
            self.frames_sent += 1

    # For the owner.
    def _applying(self, now: float) -> bool:
        deadline = self.settings["rpdo_deadline"] / 1000
        fresh = deadline <= 0 or now - self.rpdo_at <= deadline
        return (self.state == ds402.OPERATION_ENABLED and self.mode == MODE_CST
                and self.operational and fresh)

    def torque(self, now: float | None = None) -> float:
        """[N m] what the motor applies at `now` [s]."""
        now = self.clock() if now is None else now
        with self.lock:
            return self.target * self.rated / PER_MILLE if self._applying(now) else 0.0

    def statusword(self) -> int:
        with self.lock:
            return self._statusword()

    def wait_for(self, rpdos: int, syncs: int = 0, timeout: float = 1.0) -> bool:
        """Until `rpdos` RPDOs and `syncs` SYNCs were handled (it runs in its own thread)."""
        with self.lock:
            return self.lock.wait_for(lambda: self.rpdos >= rpdos and self.syncs >= syncs,
                                      timeout)

    def unplug(self) -> None:
        """Off the bus (a cut cable): it hears and sends nothing, its monitoring goes on."""
        with self.lock:
            self.unplugged = True
        self.close()

    def close(self) -> None:
        if self.network.bus is not None:
            with contextlib.suppress(Exception):  # canopen re-raises its notifier's errors
                self.network.disconnect()
