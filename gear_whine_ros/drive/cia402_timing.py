"""The CiA 402 link's periods and timeouts, and how soon they bring the torque to zero
(no ROS, no canopen: the sink, the emulated drive and the bus-load budget share them).

The sink writes the drive's side at configure (0x1017, 0x1016, 0x1006); the RPDO
deadline and the TPDO1 event timer are the EDS's (0x1400:5, 0x1800:5, checked equal
by the tests). Heartbeats at 10 Hz either way, lost after five periods (one or two late
frames are no fault), as the ODrive sink's.

Zero-torque bounds (`zero_torque_bounds`), `T` the frame period (the sink's cycle,
and the emulated drive's), `F` the guard's fade_time:

* the drive faults (statusword fault bit, EMCY): the drive applies zero from the
  fault on (its fault reaction), the sink's frames are zero within 2 T + F (heard at
  the next frame, then the fade);
* the drive is lost (no heartbeat for HEARTBEAT_TIMEOUT): the sink's frames are zero
  within HEARTBEAT_TIMEOUT + 2 T + F of its last heartbeat;
* the controller is lost (the frames stop, a cable cut): the drive applies zero within
  RPDO_DEADLINE + T of the last RPDO, and is in FAULT (0x6007 = 1) within
  HEARTBEAT_TIMEOUT + 2 T of the last controller heartbeat (the loss seen in the cycle
  after the timeout, its fault reaction done in the next);
* with SYNC, the SYNC is lost: the drive is in FAULT at zero torque within
  (SYNC_TIMEOUT_CYCLES + 2) T of the last SYNC.

At the defaults (2 kHz frames, F = 20 ms): 21 ms, 0.521 s, 0.1005 s (FAULT 0.501 s),
2.5 ms.
"""

from __future__ import annotations

from dataclasses import dataclass

DRIVE_HEARTBEAT_PERIOD = 0.1  # [s] the drive's producer heartbeat time 0x1017 (100 ms)
MASTER_HEARTBEAT_PERIOD = 0.1  # [s] the sink's own heartbeat
HEARTBEAT_TIMEOUT = 0.5  # [s] each side's consumer time (the drive's 0x1016, 500 ms)
STATUS_PERIOD = 0.1  # [s] TPDO1 (statusword) event timer 0x1800:5, and on each change
RPDO_DEADLINE = 0.1  # [s] the drive's RPDO1 deadline monitoring, event timer 0x1400:5
# SYNC lost after this many communication cycle periods 0x1006 without one: the
# emulated drive's choice (CiA 301 defines the period, a drive its monitoring).
SYNC_TIMEOUT_CYCLES = 3
STATE_TIMEOUT = 0.5  # [s] for one state machine transition (canopen's 402 profile: 0.4)
MASTER_NODE_ID = 127  # the sink's node id by default: its heartbeat's COB-ID 0x77F


@dataclass(frozen=True)
class ZeroTorqueBounds:
    """[s] from each loss to zero torque at most (see the module doc)."""

    drive_fault: float  # the sink's frames, from the fault
    drive_lost: float  # the sink's frames, from the drive's last heartbeat
    controller_lost: float  # what the drive applies, from the last RPDO
    controller_lost_fault: float  # the drive in FAULT, from the last controller heartbeat
    sync_lost: float | None  # the drive in FAULT at zero, from the last SYNC (None: no SYNC)


def zero_torque_bounds(frame_period: float, fade_time: float, sync: bool) -> ZeroTorqueBounds:
    frames = 2 * frame_period + fade_time
    return ZeroTorqueBounds(
        drive_fault=frames, drive_lost=HEARTBEAT_TIMEOUT + frames,
        controller_lost=RPDO_DEADLINE + frame_period,
        controller_lost_fault=HEARTBEAT_TIMEOUT + 2 * frame_period,
        sync_lost=(SYNC_TIMEOUT_CYCLES + 2) * frame_period if sync else None)
