"""Where the FxLMS torque goes, and the limits on it: the fxlms_node's `drive.*` parameters.

ROS-free, validated like the rig's parameters. `sink: topic` (the default) is the
emulated motor's /drive/torque_ripple as before; `sink: odrive` sends ODrive
CANSimple frames, `sink: cia402` CiA 402 cyclic synchronous torque RPDOs (with `sync`,
SYNC-synchronous), both through a RippleGuard to the drive on `interface`/`channel`
(python-can: `virtual` here, `socketcan` on a rig). With `emulated_drive` the drive's
far side runs in the node's process on the same virtual bus and publishes the torque
it applies as /drive/torque_ripple, so the plant closes the loop over CAN.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import can

from gear_whine_ros.core.errors import ParameterError
from gear_whine_ros.core.options import check, spec
from gear_whine_ros.drive.bus_load import MAX_LOAD, bus_load, drive_traffic
from gear_whine_ros.drive.ripple_guard import GuardConfig

SINKS = ("topic", "odrive", "cia402")


def check_interface(interface: str) -> None:
    """A ParameterError unless python-can has an interface of that name."""
    if interface not in can.interfaces.VALID_INTERFACES:
        raise ParameterError(f"CAN interface {interface!r} is not one of python-can's "
                             f"({', '.join(sorted(can.interfaces.VALID_INTERFACES))})")


@dataclass(frozen=True)
class DriveOptions:
    """The torque sink of fxlms_node (parameters `drive.<name>`)."""

    sink: str = spec("topic", "-", "topic: the emulated motor's command topic "
                      "(/drive/ripple_coefficients with blocks, /drive/torque_ripple with "
                      "samples); "
                      "odrive: ODrive CANSimple frames; cia402: CANopen CiA 402 cyclic "
                      "synchronous torque (RPDO1: target torque INT16 per mille)", "chosen",
                      choices=SINKS)
    interface: str = spec("virtual", "-", "python-can interface (virtual: in-process bus; "
                           "socketcan on a rig)", "python-can")
    channel: str = spec("gear_whine", "-", "CAN channel (socketcan: e.g. can0)", "chosen")
    node_id: int = spec(1, "-", "the drive's CAN node id (ODrive 0-63, CANopen 1-127)",
                         "ODrive CANSimple, CiA 301", low=0, high=127)
    dbc: str = spec("", "path", "the frames' description: a DBC (odrive) or EDS (cia402) "
                     "file (empty: the shipped one in config/can/)", "chosen")
    rated_torque: float = spec(100.0, "N m", "cia402: the motor's rated torque 0x6076, "
                                "the unit of the per-mille target torque", "drive data sheet",
                                low=0.0, low_open=True, high=1e5)
    send_rate: float = spec(2000.0, "Hz", "torque frames per second; the drive holds each "
                             "one (at least twice the highest controlled order: 1.2 kHz for "
                             "order 3 at 200 Hz; with blocks the frames come from the "
                             "coefficients, see bench/can_drive.py for samples); the bus load "
                             "must stay within drive/bus_load.py's share of drive.bitrate",
                             "chosen: within half of a 1 Mbit/s bus for both sinks, with "
                             "the frames the drive sends back", low=0.0, low_open=True,
                             high=20000.0)
    bitrate: float = spec(1.0e6, "bit/s", "the CAN bus's bitrate (set on the interface, "
                           "e.g. ip link set can0 type can bitrate 1000000): the bus-load "
                           "budget's capacity", "ISO 11898-1: classical CAN, at most 1 Mbit/s",
                           low=1.0e4, high=1.0e6)
    limit: float = spec(20.0, "N m", "|torque ripple| sent, at most", "chosen", low=0.0,
                         low_open=True, high=1e4)
    slew_rate: float = spec(5.0e4, "N m/s", "change of the ripple sent, at most", "chosen",
                             low=0.0, low_open=True, high=1e9)
    watchdog: float = spec(0.01, "s", "without fresh encoder and error data for this long "
                            "the ripple fades to zero", "chosen", low=0.0, low_open=True,
                            high=10.0)
    fade_time: float = spec(0.02, "s", "ramp of the ripple to zero (stale input, disable) "
                             "and back (enable)", "chosen", low=0.0, low_open=True, high=10.0)
    enabled: bool = spec(True, "-", "the ripple is sent (false: faded out); may be set at "
                          "run time: ros2 param set /fxlms_node drive.enabled false",
                          "chosen")
    sync: bool = spec(False, "-", "cia402: a SYNC producer: RPDO1 synchronous "
                       "(transmission type 1), applied by the drive at the SYNC (COB-ID 0x80, "
                       "no counter) the sink sends after each RPDO; 0x1006 = the frame period; "
                       "the drive takes 3 periods without a SYNC as a lost link (0x6007: "
                       "fault). A Python timer's jitter may exceed a real drive's SYNC "
                       "monitoring: check its tolerance first", "CiA 301 (SYNC, 0x1005, 0x1006), "
                       "CiA 402-2 (cyclic synchronous torque)")
    master_node_id: int = spec(127, "-", "cia402: this controller's CANopen node id, its "
                                "heartbeat's COB-ID 0x700 + id that the drive's consumer "
                                "0x1016 watches (not the drive's node_id)", "CiA 301 "
                                "(heartbeat)", low=1, high=127)
    emulated_drive: bool = spec(True, "-", "run the drive's far side in this process on the "
                                 "virtual bus and publish the torque it applies "
                                 "(/drive/ripple_samples per block with blocks, "
                                 "/drive/torque_ripple with samples; false: a real drive)",
                                 "chosen")

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            check(f, getattr(self, f.name))
        if self.sink != "topic":  # at start, not at configure when the bus is opened
            check_interface(self.interface)
        if self.sink != "topic" and self.emulated_drive and self.interface != "virtual":
            raise ParameterError("parameter 'drive.emulated_drive' needs drive.interface "
                                 f"'virtual' (the emulated drive shares the bus in-process), "
                                 f"not {self.interface!r}")
        if self.dbc and not Path(self.dbc).is_file():
            raise ParameterError(f"parameter 'drive.dbc': file not found: {self.dbc}")
        if self.sync and self.sink != "cia402":
            raise ParameterError("parameter 'drive.sync' applies to drive.sink cia402 only, "
                                 f"not {self.sink!r}")
        if self.sink == "cia402" and self.master_node_id == self.node_id:
            raise ParameterError(f"parameter 'drive.master_node_id' = {self.master_node_id} is "
                                 "the drive's drive.node_id: two nodes cannot share an id")
        if self.sink != "topic":
            traffic = drive_traffic(self.sink, self.send_rate, self.sync)
            load = bus_load(traffic, self.bitrate)
            if load > MAX_LOAD:
                frames = ", ".join(f"{t.name} {t.rate:g} Hz" for t in traffic)
                raise ParameterError(
                    f"parameter 'drive.send_rate' = {self.send_rate:g} Hz loads the "
                    f"{self.bitrate / 1e3:g} kbit/s bus (drive.bitrate) to {100 * load:.1f} % "
                    f"({frames}), above {100 * MAX_LOAD:.0f} %: lower the rate or raise the "
                    "bitrate")

    def guard(self) -> GuardConfig:
        return GuardConfig(self.limit, self.slew_rate, self.watchdog, self.fade_time)

    def frame_every(self, tick_period: float) -> int:
        """Ticks per frame when frames follow the ticks (lock-step, emulated drive)."""
        return max(1, math.floor(1.0 / (self.send_rate * tick_period) + 1e-9))
