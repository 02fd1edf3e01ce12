"""The mock rig's control-table semantics, driven by the stock SDK and by a raw client."""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator

import pytest
import serial
from dynamixel_sdk import (
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupBulkRead,
    PacketHandler,
    PortHandler,
)

from hardware import protocol as p
from hardware.control_table import Reg, StatusError
from hardware.mock_rig import Fault, FaultKind, MockRig, MockRigConfig, MockServoSpec
from hardware.servo_map import ServoMap
from robopfnn.errors import ConfigError


@pytest.fixture
def sdk_rig() -> Iterator[tuple[MockRig, PortHandler, PacketHandler]]:
    rig = MockRig([MockServoSpec(1, "XM430-W350", 2048), MockServoSpec(2, "XL430-W250", 1000)],
                  MockRigConfig(baudrate=1_000_000, time_constant_s=0.01))
    rig.start()
    port = PortHandler(rig.port_path)  # the stock SDK port, opened by path
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield rig, port, PacketHandler(2.0)
    port.closePort()
    rig.close()


def test_ping_read_and_model_numbers(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]
                                     ) -> None:
    _, port, ph = sdk_rig
    assert ph.ping(port, 1)[:2] == (1020, COMM_SUCCESS)
    assert ph.ping(port, 2)[:2] == (1060, COMM_SUCCESS)
    assert ph.ping(port, 3)[1] == COMM_RX_TIMEOUT
    assert ph.read4ByteTxRx(port, 2, 132) == (1000, COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, 9)[0] == 250  # factory return delay 500 us
    found, _ = ph.broadcastPing(port)
    assert found == {1: [1020, 52], 2: [1060, 52]}


def test_eeprom_locked_while_torque_on(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]
                                       ) -> None:
    rig, port, ph = sdk_rig
    assert ph.write1ByteTxRx(port, 1, 11, 1) == (COMM_SUCCESS, 0)  # torque off: writable
    assert ph.write1ByteTxRx(port, 1, 11, 3) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 1, 11, 1) == (COMM_SUCCESS, StatusError.ACCESS)
    assert rig.register(1, Reg.OPERATING_MODE) == 3
    assert ph.write2ByteTxRx(port, 1, 132, 5)[1] == StatusError.ACCESS  # read-only
    assert ph.write2ByteTxRx(port, 1, 116, 5)[1] == StatusError.DATA_LENGTH  # half a register
    assert ph.write1ByteTxRx(port, 2, 11, 0)[1] == StatusError.DATA_RANGE  # XL430: no current mode


def test_position_limits_and_motion(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]
                                    ) -> None:
    _, port, ph = sdk_rig
    assert ph.write4ByteTxRx(port, 1, 48, 3000)[1] == 0
    assert ph.write1ByteTxRx(port, 1, 64, 1)[1] == 0
    assert ph.write4ByteTxRx(port, 1, 116, 3500)[1] == StatusError.DATA_LIMIT
    assert ph.write4ByteTxRx(port, 1, 116, 2400)[1] == 0
    positions = []
    for _ in range(6):
        time.sleep(0.03)
        positions.append(ph.read4ByteTxRx(port, 1, 132)[0])
    assert all(a <= b for a, b in itertools.pairwise(positions))
    assert abs(positions[-1] - 2400) <= 2 and positions[0] > 2048


def test_bus_watchdog_stops_and_locks_goals(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]
                                            ) -> None:
    rig, port, ph = sdk_rig
    ph.write1ByteTxRx(port, 1, 64, 1)
    assert ph.write1ByteTxRx(port, 1, 98, 2)[1] == 0  # 40 ms
    ph.write4ByteTxRx(port, 1, 116, 4000)
    time.sleep(0.15)  # bus quiet for longer than 40 ms
    assert rig.register(1, Reg.BUS_WATCHDOG) == -1
    stopped = rig.position(1)
    assert stopped < 3990
    assert ph.write4ByteTxRx(port, 1, 116, 3000)[1] == StatusError.DATA_RANGE
    time.sleep(0.05)
    assert abs(rig.position(1) - stopped) < 1.0  # holds where the watchdog stopped it
    assert ph.write1ByteTxRx(port, 1, 98, 0)[1] == 0  # clears the watchdog error
    assert ph.write4ByteTxRx(port, 1, 116, 3000)[1] == 0


def test_shutdown_alert_and_reboot(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    rig, port, ph = sdk_rig
    ph.write1ByteTxRx(port, 2, 64, 1)
    rig.inject(Fault(FaultKind.ALERT, 2, value=0x20))  # overload is in Shutdown (0x34)
    value, result, error = ph.read1ByteTxRx(port, 2, 70)
    assert (value, result, error) == (0x20, COMM_SUCCESS, 0x80)
    assert rig.register(2, Reg.TORQUE_ENABLE) == 0
    assert ph.write1ByteTxRx(port, 2, 64, 1) == (COMM_SUCCESS, 0x80)
    assert rig.register(2, Reg.TORQUE_ENABLE) == 0  # only a reboot re-enables torque
    assert ph.reboot(port, 2) == (COMM_SUCCESS, 0)
    time.sleep(0.08)
    assert ph.read1ByteTxRx(port, 2, 70) == (0, COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, 2, 64, 1) == (COMM_SUCCESS, 0)


def test_bulk_read(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    _, port, ph = sdk_rig
    g = GroupBulkRead(port, ph)
    assert g.addParam(1, 144, 2) and g.addParam(2, 146, 1)
    assert g.txRxPacket() == COMM_SUCCESS
    assert g.getData(1, 144, 2) == 120 and g.getData(2, 146, 1) == 30  # 12.0 V, 30 degC


def test_silent_servo_blanks_the_sdk_sync_read(
        sdk_rig: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    """The failure the bus works around: with servo 1 silent the SDK's GroupSyncRead gets
    nothing usable, not even servo 2's reply."""
    from dynamixel_sdk import GroupSyncRead

    rig, port, ph = sdk_rig
    g = GroupSyncRead(port, ph, 132, 4)
    g.addParam(1)
    g.addParam(2)
    assert g.txRxPacket() == COMM_SUCCESS
    rig.inject(Fault(FaultKind.SILENT, 1))
    assert g.txRxPacket() == COMM_RX_TIMEOUT
    assert not g.isAvailable(2, 132, 4)


def test_wrong_baud_gets_no_answer(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    _, port, ph = sdk_rig
    assert port.setBaudRate(57600)
    assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    assert port.setBaudRate(1_000_000)
    assert ph.ping(port, 1)[1] == COMM_SUCCESS


def test_raw_client_without_the_sdk(small_map: Callable[..., ServoMap]) -> None:
    """Any Protocol 2.0 client works: plain pyserial plus our packet functions."""
    with MockRig.from_servo_map(small_map(), MockRigConfig(wire_time=True)) as rig:
        ser = serial.Serial(rig.port_path, 1_000_000, timeout=0.5)
        ser.write(p.sync_read_packet(132, 4, [1, 2, 3]))
        parser = p.PacketParser()
        got: list[p.Packet | p.CorruptPacket] = []
        deadline = time.monotonic() + 2
        while len(got) < 3 and time.monotonic() < deadline:
            got.extend(parser.feed(ser.read(64)))
        ser.close()
    assert [(g.id, g.error, int.from_bytes(g.data, "little")) for g in got
            if isinstance(g, p.Packet)] == [(1, 0, 2048), (2, 0, 2048), (3, 0, 2048)]


def test_fault_spec_parsing() -> None:
    assert Fault.parse("delay:3=5") == Fault(FaultKind.DELAY, 3, 0, 5.0)
    assert Fault.parse("alert:2@100=32") == Fault(FaultKind.ALERT, 2, 100, 32.0)
    assert Fault.parse("disconnect@50") == Fault(FaultKind.DISCONNECT, None, 50, None)
    with pytest.raises(ConfigError, match="expected KIND"):
        Fault.parse("melt:1")
    with pytest.raises(ConfigError, match="needs a servo id"):
        Fault.parse("crc")


def test_faults_scheduled_by_packet_count(sdk_rig: tuple[MockRig, PortHandler, PacketHandler]
                                          ) -> None:
    ph = sdk_rig[2]
    rig2 = MockRig([MockServoSpec(1, "XL330-M288")],
                   MockRigConfig(faults=(Fault(FaultKind.SILENT, 1, after=3),)))
    with rig2:
        port2 = PortHandler(rig2.port_path)
        port2.openPort()
        results = [ph.ping(port2, 1)[1] for _ in range(4)]
        port2.closePort()
    assert results == [COMM_SUCCESS, COMM_SUCCESS, COMM_RX_TIMEOUT, COMM_RX_TIMEOUT]


def test_profile_velocity_and_acceleration_shape_the_motion() -> None:
    """Speed never exceeds Profile Velocity and grows no faster than Profile Acceleration."""
    from hardware.mock_rig import VirtualServo

    s = VirtualServo(MockServoSpec(1, "XM430-W350", 1000), baud_code=3, time_constant_s=0.02,
                     now=0.0)
    assert s.write(108, (50).to_bytes(4, "little"), 0.0) == 0  # 50 x 214.577 rev/min^2
    assert s.write(112, (100).to_bytes(4, "little"), 0.0) == 0  # 100 x 0.229 rev/min
    assert s.write(64, b"\x01", 0.0) == 0
    assert s.write(116, (3000).to_bytes(4, "little"), 0.0) == 0
    accel = 50 * 214.577 * 4096 / 3600  # [ticks/s^2]
    vmax = 100 * 0.229 * 4096 / 60  # [ticks/s]
    t, v_prev = 0.0, 0.0
    for _ in range(300):
        t += 0.005
        s.advance(t, t)
        assert abs(s.velocity) <= vmax + 1e-6
        assert abs(s.velocity - v_prev) <= accel * 0.005 + 1e-6
        v_prev = s.velocity
    assert abs(s.position - 3000) < 1.0  # 1.5 s is enough: ~1.3 s at 1563 ticks/s


def test_feed_answers_synchronously() -> None:
    rig = MockRig([MockServoSpec(3, "XL330-M288", 1234)], MockRigConfig())
    try:
        (reply,) = rig.feed(p.read_packet(3, 132, 4))
        (pkt,) = p.PacketParser().feed(reply)
        assert isinstance(pkt, p.Packet) and int.from_bytes(pkt.data, "little") == 1234
        assert rig.feed(p.sync_write_packet(116, 4, {3: (1300).to_bytes(4, "little")})) == []
    finally:
        rig.close()


def test_a_fault_on_a_servo_the_rig_lacks_is_refused() -> None:
    from hardware.mock_rig import Fault, MockRig, MockRigConfig, MockServoSpec
    from robopfnn.errors import ConfigError

    cfg = MockRigConfig(faults=(Fault.parse("silent:99@5"),))
    with pytest.raises(ConfigError, match=r"fault silent names servo 99, which the rig does not "
                       r"have \(its servos: 1, 2\)"):  # fmt: skip
        MockRig([MockServoSpec(1, "XL430-W250", 2048.0), MockServoSpec(2, "XL430-W250", 2048.0)],
                cfg)  # fmt: skip
