"""CiA 402 cyclic synchronous torque: the sink against the emulated drive on the virtual
bus, the RPDOs decoded by an independent listener with canopen's PDO map of the EDS;
the EDS itself as canopen reads it; bad configurations as clear errors."""

from __future__ import annotations

import configparser

import canopen
import numpy as np
import pytest

from gear_whine_ros.core.errors import InputFileError, ParameterError
from gear_whine_ros.drive.cia402 import Cia402Sink
from gear_whine_ros.drive.cia402_od import EDS, load_od, per_mille
from gear_whine_ros.drive.cia402_timing import RPDO_DEADLINE, STATUS_PERIOD
from gear_whine_ros.drive.ripple_guard import GuardConfig, RippleGuard
from tests.drive.cia402_link import NODE, RATED, Link


def test_per_mille_rounds_and_saturates_to_int16() -> None:
    assert per_mille(0.26, RATED) == 3 and per_mille(-0.24, RATED) == -2
    assert per_mille(1e6, RATED) == 32767 and per_mille(-1e6, RATED) == -32768


def test_the_eds_as_canopen_reads_it() -> None:
    od = canopen.import_od(str(EDS), node_id=NODE)
    identity = od[0x1018]
    assert isinstance(identity, canopen.objectdictionary.ODRecord) and identity[0].default == 4
    assert [identity[s].name for s in (1, 2, 3, 4)] == [
        "Vendor-ID", "Product code", "Revision number", "Serial number"]
    assert all(identity[s].data_type == canopen.objectdictionary.UNSIGNED32
               and not identity[s].writable for s in (1, 2, 3, 4))
    info = configparser.ConfigParser()
    info.read(EDS)
    device = info["DeviceInfo"]  # the identity again, as the EDS's header says it
    assert int(device["VendorNumber"], 0) == identity[1].default
    assert int(device["ProductNumber"], 0) == identity[2].default
    assert int(device["RevisionNumber"], 0) == identity[3].default
    listed = {int(v, 0) for section in ("MandatoryObjects", "OptionalObjects")
              for k, v in info[section].items() if k != "supportedobjects"}
    assert listed == {index for index in od.indices}
    for section in ("MandatoryObjects", "OptionalObjects"):
        assert int(info[section]["SupportedObjects"]) == len(info[section]) - 1
    assert od[0x1005].default == 0x80 and od[0x1014].default == 0x80 + NODE  # SYNC, EMCY
    assert od[0x1016][1].data_type == canopen.objectdictionary.UNSIGNED32
    assert od[0x6007].default == 1 and od[0x605A].default == 2  # fault; quick stop, then off
    assert od[0x6502].default & 0x200  # cyclic synchronous torque supported
    assert od[0x1400][5].default == RPDO_DEADLINE * 1000  # [ms], as cia402_timing says
    assert od[0x1800][5].default == STATUS_PERIOD * 1000
    assert [od[0x1600][i].default for i in (1, 2)] == [0x60400010, 0x60710010]
    assert [od[0x1A00][i].default for i in (1, 2)] == [0x60410010, 0x60610008]


def test_the_emulated_drive_answers_its_eds_identity() -> None:
    link = Link()
    try:
        sdo = link.sink.node.sdo
        od = load_od(NODE)
        assert [sdo[0x1018][s].raw for s in (1, 2, 3, 4)] == [od[0x1018][s].default
                                                             for s in (1, 2, 3, 4)]
        assert sdo[0x1017].raw == 100 and sdo[0x1016][1].raw == 127 << 16 | 500
    finally:
        link.close()


def test_the_rpdos_carry_the_quantised_torque_and_the_drive_applies_it() -> None:
    link = Link(fade_time=1e-3)
    try:
        link.heard()
        commands = 0.4 * np.sin(np.arange(200) * 0.3)
        steps = [link.step(float(y)) for y in commands]
        # The independent listener: canopen's RPDO1 map of the EDS decodes the frames.
        node = canopen.RemoteNode(NODE, canopen.import_od(str(EDS), node_id=NODE))
        canopen.Network().add_node(node)  # not connected: a decoder only
        node.rpdo.read(from_od=True)
        rpdo = node.rpdo[1]
        targets = []
        for cob, data in link.heard():
            if cob == rpdo.cob_id:
                rpdo.data = bytearray(data)
                targets.append((rpdo["Controlword"].raw, rpdo["Target torque"].raw))
        assert all(cw == 0x0F for cw, _ in targets)
        sent = np.array([s.frame for s in steps])
        on_bus = np.array([t for _, t in targets]) * RATED / 1000
        np.testing.assert_allclose(on_bus, sent, atol=1e-12)
        np.testing.assert_allclose([s.applied for s in steps], sent, atol=1e-12)
        np.testing.assert_allclose(sent[20:], commands[20:], atol=RATED / 1000 / 2 + 1e-12)
        link.now += RPDO_DEADLINE * 1.5  # the controller silent (killed): torque off
        assert link.drive.torque() == 0.0 and link.drive.state == "OPERATION ENABLED"
    finally:
        link.close()


def test_bad_cia402_configuration_is_a_clear_error(tmp_path) -> None:
    guard = RippleGuard(GuardConfig())
    for node in (0, 128):
        with pytest.raises(ParameterError, match="node id"):
            load_od(node)
    with pytest.raises(InputFileError, match="object dictionary not found"):
        load_od(NODE, tmp_path / "absent.eds")
    other = tmp_path / "other.eds"  # an RPDO1 mapping the sink does not write
    other.write_text(EDS.read_text().replace("DefaultValue=0x60710010", "DefaultValue=0x607A0020"))
    with pytest.raises(InputFileError, match=r"RPDO1 maps 0x6040 \(16 bits\), 0x607A \(32 bits\)"):
        Cia402Sink(NODE, RATED, guard, eds=other)
    no_identity = tmp_path / "no_identity.eds"
    no_identity.write_text(EDS.read_text().replace("[1018", "[2018"))
    with pytest.raises(InputFileError, match=r"no object 0x1018 \(identity\)"):
        Cia402Sink(NODE, RATED, guard, eds=no_identity)
    with pytest.raises(ParameterError, match="rated torque"):
        Cia402Sink(NODE, 0.0, guard)
    with pytest.raises(ParameterError, match="not the drive's"):
        Cia402Sink(NODE, RATED, guard, master_node_id=NODE)
