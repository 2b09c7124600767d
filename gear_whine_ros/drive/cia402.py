"""CiA 402 cyclic synchronous torque over CANopen (python-canopen): the sink and an
emulated drive (no ROS).

The object dictionary is `config/can/cia402_torque_drive.eds`: RPDO1 carries the
controlword 0x6040, the target torque 0x6071 (INT16, per mille of the rated torque
0x6076) and the mode of operation 0x6060; TPDO1 the statusword 0x6041, the actual
torque 0x6077 and the mode display 0x6061. The sink drives canopen's 402 profile
(`BaseNode402`): NMT operational, mode 10 (cyclic synchronous torque), the state
machine to OPERATION ENABLED, then one RPDO per `service()` with the guarded torque
quantised to per mille; at close zero torque, then SWITCHED ON (torque off).

The emulated drive is a canopen `LocalNode` (it answers SDO) whose RPDO handler runs
the CiA 402 state machine on the controlword, applies the target torque only in
OPERATION ENABLED and mode 10 and while RPDOs keep coming (a wall-clock RPDO timeout:
a killed controller leaves the motor at zero torque, as a real drive's
communication-loss reaction, configured there, should), and answers each RPDO with
TPDO1; it runs in the network's own thread, as a drive runs on its own.
"""

from __future__ import annotations

import contextlib
import logging
import math
import struct
import threading
import time

import can
import canopen

from gear_whine_ros.drive.drive_command import DriveCommand
from gear_whine_ros.drive.ripple_guard import RippleGuard
from gear_whine_ros.errors import InputFileError, ParameterError
from gear_whine_ros.physics.motor import HarmonicRipple
from gear_whine_ros.resources import config_dir

EDS = config_dir() / "can" / "cia402_torque_drive.eds"
NODE_IDS = range(1, 128)  # CANopen node ids
MODE_CST = 10  # cyclic synchronous torque
PER_MILLE = 1000
INT16 = (-(2**15), 2**15 - 1)
SETUP_TIMEOUT = 5.0  # [s] for the drive to reach OPERATION ENABLED
# Statuswords of the states (canopen.profiles.p402.State402.SW_MASK values).
STATUS = {"SWITCH ON DISABLED": 0x40, "READY TO SWITCH ON": 0x21, "SWITCHED ON": 0x23,
          "OPERATION ENABLED": 0x27}
_RPDO = struct.Struct("<Hhb")  # controlword, target torque, mode of operation
_TPDO = struct.Struct("<Hhb")  # statusword, actual torque, mode display


def load_od(node_id: int, path=EDS) -> canopen.ObjectDictionary:
    if not (isinstance(node_id, int) and node_id in NODE_IDS):
        raise ParameterError(f"CANopen node id {node_id!r} is outside 1-127")
    try:
        return canopen.import_od(str(path), node_id=node_id)
    except FileNotFoundError:
        raise InputFileError(f"object dictionary not found: {path}") from None
    except Exception as exc:  # the EDS parser's errors: not a usable file
        raise InputFileError(f"object dictionary {path}: {' '.join(str(exc).split())}") \
            from None


RPDO1_OBJECTS = (0x6040, 0x6071, 0x6060)  # what the sink writes, in this order (_RPDO)
TPDO1_OBJECTS = (0x6041, 0x6077, 0x6061)


def check_mapping(od: canopen.ObjectDictionary, path) -> None:
    """The EDS must map RPDO1 and TPDO1 as this module sends and reads them."""
    for mapping, objects, what in ((0x1600, RPDO1_OBJECTS, "RPDO1"),
                                   (0x1A00, TPDO1_OBJECTS, "TPDO1")):
        try:
            entry = od[mapping]
            count = entry[0].default
            mapped = tuple(entry[i].default >> 16 for i in range(1, count + 1))
        except (KeyError, TypeError):
            raise InputFileError(f"object dictionary {path}: no {what} mapping "
                                 f"0x{mapping:04X}") from None
        if mapped != objects:
            raise InputFileError(
                f"object dictionary {path}: {what} maps "
                f"{', '.join(f'0x{o:04X}' for o in mapped)}, the sink needs "
                f"{', '.join(f'0x{o:04X}' for o in objects)}")


def per_mille(torque: float, rated: float) -> int:
    """The INT16 target torque 0x6071 for `torque` [N m] (rounded, saturated)."""
    return min(max(round(torque / rated * PER_MILLE), INT16[0]), INT16[1])


def next_state(state: str, controlword: int) -> str:
    """The CiA 402 state after a controlword (the transitions a drive makes, DS402 fig. 4)."""
    if controlword & 0x82 == 0x00 or controlword & 0x86 == 0x02:  # disable voltage, quick stop
        return "SWITCH ON DISABLED"
    if controlword & 0x87 == 0x06:  # shutdown
        return "READY TO SWITCH ON"
    if controlword & 0x8F == 0x07 and state in ("READY TO SWITCH ON", "OPERATION ENABLED",
                                                "SWITCHED ON"):
        return "SWITCHED ON"  # switch on, or disable operation
    if controlword & 0x8F == 0x0F and state in ("SWITCHED ON", "OPERATION ENABLED"):
        return "OPERATION ENABLED"
    return state


class EmulatedCia402:
    """A CiA 402 torque drive on the bus (its own canopen network and thread)."""

    def __init__(self, bus: can.BusABC, node_id: int, rated_torque: float,
                 watchdog: float = 0.1) -> None:
        self.rated = rated_torque
        self.watchdog = watchdog  # [s] wall: no RPDO for this long, torque off (as 0x6007)
        self.last_rpdo = -math.inf
        self.network = canopen.Network(bus)
        self.node = canopen.LocalNode(node_id, load_od(node_id))
        self.network.add_node(self.node)
        self.state = "SWITCH ON DISABLED"
        self.mode = 0
        self.target = 0  # per mille
        self.rpdos = 0
        self.applied = threading.Condition()
        self.network.subscribe(0x200 + node_id, self._on_rpdo)
        self.network.connect()
        self.node.nmt.state = "PRE-OPERATIONAL"

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        if len(data) < _RPDO.size:
            return  # not a frame of this mapping: ignored, as a drive would
        controlword, target, mode = _RPDO.unpack_from(bytes(data))
        with self.applied:
            self.state = next_state(self.state, controlword)
            self.mode, self.target = mode, target
            self.rpdos += 1
            self.last_rpdo = time.monotonic()
            self.applied.notify_all()
        self.network.send_message(0x180 + self.node.id, _TPDO.pack(
            STATUS[self.state], self.torque_per_mille(), mode))

    def torque_per_mille(self) -> int:
        """The applied target: in OPERATION ENABLED, mode 10, and RPDOs still coming."""
        live = time.monotonic() - self.last_rpdo <= self.watchdog
        return self.target if (self.state == "OPERATION ENABLED" and self.mode == MODE_CST
                               and live) else 0

    def torque(self) -> float:
        """[N m] what the motor applies now."""
        return self.torque_per_mille() * self.rated / PER_MILLE

    def wait_for(self, rpdos: int, timeout: float = 1.0) -> bool:
        """Until `rpdos` RPDOs were handled (the loop applies the torque they set)."""
        with self.applied:
            return self.applied.wait_for(lambda: self.rpdos >= rpdos, timeout)

    def close(self) -> None:
        self.network.disconnect()


class Cia402Sink:
    """The FxLMS torque sink for a CiA 402 drive in cyclic synchronous torque."""

    def __init__(self, bus: can.BusABC, node_id: int, rated_torque: float,
                 guard: RippleGuard, clock=time.monotonic, eds=EDS,
                 frame_period: float = 1e-4) -> None:
        if not (rated_torque > 0):
            raise ParameterError(f"rated torque {rated_torque!r} must be > 0 N m")
        self.rated, self.guard, self.clock = rated_torque, guard, clock
        self.network = canopen.Network(bus)
        od = load_od(node_id, eds)
        check_mapping(od, eds)
        self.node = canopen.BaseNode402(node_id, od)
        self.network.add_node(self.node)
        self.network.connect()
        self.command = DriveCommand(frame_period)
        self.sent = 0
        self.closed = False
        logging.getLogger("canopen").setLevel(logging.ERROR)  # its warnings: not the user's
        self.node.rpdo.read(from_od=True)  # the mapping of the EDS, not uploaded
        self.node.tpdo.read(from_od=True)
        self.rpdo = self.node.rpdo[1]
        try:
            self.node.setup_402_state_machine(read_pdos=False)
            self.node.nmt.state = "OPERATIONAL"
            self._transmit(0, 0x00, mode=MODE_CST)  # disable voltage: the drive says its state
            self.node.state = "OPERATION ENABLED"  # the profile's transitions, RPDO and TPDO
        except Exception as exc:  # canopen's timeouts, SDO aborts, queue.Empty: no drive
            with contextlib.suppress(Exception):
                self.network.disconnect()
            raise ParameterError(f"CiA 402 drive {node_id} on the bus did not reach OPERATION "
                                 f"ENABLED ({' '.join(str(exc).split())}): is it there, "
                                 "powered, free of faults?") from None

    def _transmit(self, target: int, controlword: int | None = None, mode: int = MODE_CST):
        self.rpdo["Target torque"].raw = target
        self.rpdo["Modes of operation"].raw = mode
        if controlword is not None:
            self.rpdo["Controlword"].raw = controlword
        self.rpdo.transmit()

    def send(self, stamp_ns: int, torque: float) -> None:
        self.command.torque(torque)
        self.guard.feed(self.clock())

    def send_harmonic(self, ripple: HarmonicRipple, angle: float, speed: float) -> None:
        now = self.clock()
        self.command.harmonic(ripple, angle, speed, now)
        self.guard.feed(now)

    def service(self, now: float | None = None) -> float:
        """Send the RPDO of `now`; returns the torque it carries [N m] (per mille steps)."""
        if self.closed:
            return 0.0
        now = self.clock() if now is None else now
        value = per_mille(self.guard.command(now, self.command.at(now)), self.rated)
        self._transmit(value)
        self.sent += 1
        return value * self.rated / PER_MILLE

    def close(self) -> None:
        """Zero torque, then SWITCHED ON (operation disabled): the drive ends at zero."""
        if self.closed:
            return
        self.closed = True
        self.guard.zero()
        with contextlib.suppress(can.CanError):  # a bus gone: the drive's watchdog zeroes it
            self._transmit(0, 0x07)
        with contextlib.suppress(Exception):  # canopen re-raises its notifier's errors here
            self.network.disconnect()
