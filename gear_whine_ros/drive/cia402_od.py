"""The CiA 402 drive's object dictionary (no ROS): the EDS, and the PDO layouts the sink
and the emulated drive pack, checked against the EDS's mapping.

`config/can/cia402_torque_drive.eds` maps RPDO1 to the controlword 0x6040 and the target
torque 0x6071 (INT16, per mille of the rated torque 0x6076), TPDO1 to the statusword
0x6041 and the mode display 0x6061, and holds the objects the sink reads and writes by
SDO (the identity 0x1018 among them).
"""

from __future__ import annotations

import struct

import canopen

from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.core.resources import config_dir

EDS = config_dir() / "can" / "cia402_torque_drive.eds"
NODE_IDS = range(1, 128)  # CANopen node ids
MODE_CST = 10  # cyclic synchronous torque
PER_MILLE = 1000
INT16 = (-(2**15), 2**15 - 1)
RPDO1 = struct.Struct("<Hh")  # controlword, target torque
TPDO1 = struct.Struct("<Hb")  # statusword, mode display
RPDO1_OBJECTS = ((0x6040, 16), (0x6071, 16))  # (index, bits) as RPDO1 packs them
TPDO1_OBJECTS = ((0x6041, 16), (0x6061, 8))
# Objects the sink reads or writes by SDO (and the emulated drive keeps).
SDO_OBJECTS = {0x1005: "COB-ID SYNC", 0x1006: "communication cycle period",
               0x1014: "COB-ID EMCY", 0x1016: "consumer heartbeat time",
               0x1017: "producer heartbeat time", 0x1018: "identity",
               0x6007: "abort connection option code", 0x603F: "error code",
               0x605A: "quick stop option code", 0x6060: "modes of operation",
               0x6061: "modes of operation display"}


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


def od_value(od: canopen.ObjectDictionary, index: int, subindex: int = 0):
    """The EDS's default of an object (a variable, or a sub-index of a record or array)."""
    obj = od[index]
    if not isinstance(obj, canopen.objectdictionary.ODVariable):
        obj = obj[subindex]
    return obj.default


def check_od(od: canopen.ObjectDictionary, path) -> None:
    """The EDS must map RPDO1 and TPDO1 as RPDO1 and TPDO1 here pack them, and hold the
    objects the sink uses by SDO."""
    for mapping, objects, what in ((0x1600, RPDO1_OBJECTS, "RPDO1"),
                                   (0x1A00, TPDO1_OBJECTS, "TPDO1")):
        try:
            entry = od[mapping]
            count = entry[0].default
            mapped = tuple((entry[i].default >> 16, entry[i].default & 0xFF)
                           for i in range(1, count + 1))
        except (KeyError, TypeError):
            raise InputFileError(f"object dictionary {path}: no {what} mapping "
                                 f"0x{mapping:04X}") from None
        if mapped != objects:
            raise InputFileError(
                f"object dictionary {path}: {what} maps "
                f"{', '.join(f'0x{o:04X} ({n} bits)' for o, n in mapped)}, the sink needs "
                f"{', '.join(f'0x{o:04X} ({n} bits)' for o, n in objects)}")
    for index in (0x1400, 0x1800, *SDO_OBJECTS):
        if index not in od:
            raise InputFileError(f"object dictionary {path}: no object 0x{index:04X} "
                                 f"({SDO_OBJECTS.get(index, 'PDO communication')})")


def per_mille(torque: float, rated: float) -> int:
    """The INT16 target torque 0x6071 for `torque` [N m] (rounded, saturated)."""
    return min(max(round(torque / rated * PER_MILLE), INT16[0]), INT16[1])
