"""The mock rig answers the way an X-series servo does in what ROBOTIS's own SDK example
programs (DynamixelSDK python/tests/protocol2_0) do: the plain ``dynamixel_sdk`` on the rig's
pty, the same calls in the same order, with only port, baud rate and IDs chosen here.

Expected values come from the e-manual (control tables of the XM430-W350 and XL330-M288;
Protocol 2.0: Factory Reset, Clear, Fast Sync Read), not from the mock.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import pytest
from dynamixel_sdk import (
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    DXL_HIBYTE,
    DXL_HIWORD,
    DXL_LOBYTE,
    DXL_LOWORD,
    GroupBulkRead,
    GroupBulkWrite,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from hardware import protocol as proto
from hardware.control_table import Reg
from hardware.mock_rig import Fault, FaultKind, MockRig, MockRigConfig, MockServoSpec

ADDR_BAUDRATE, ADDR_OPERATING_MODE, ADDR_TORQUE_ENABLE, ADDR_LED = 8, 11, 64, 65
ADDR_GOAL_POSITION, ADDR_MOVING, ADDR_PRESENT_POSITION = 116, 122, 132


def _u32(v: int) -> list[int]:
    return [DXL_LOBYTE(DXL_LOWORD(v)), DXL_HIBYTE(DXL_LOWORD(v)),
            DXL_LOBYTE(DXL_HIWORD(v)), DXL_HIBYTE(DXL_HIWORD(v))]


@pytest.fixture
def rig_port() -> Iterator[tuple[MockRig, PortHandler, PacketHandler]]:
    """Two XM430-W350 (IDs 1, 2) at 1 Mbps on a started rig, and an SDK port opened on it."""
    rig = MockRig([MockServoSpec(1, "XM430-W350"), MockServoSpec(2, "XM430-W350", 1000.0)],
                  MockRigConfig(baudrate=1_000_000))
    rig.start()
    port = PortHandler(rig.port_path)
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield rig, port, PacketHandler(2.0)
    port.closePort()
    rig.close()


def _wait_until(cond: Callable[[], bool], timeout_s: float = 3.0) -> None:
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout_s, "condition not reached"
        time.sleep(0.01)


def test_baud_rate_register_changes_the_speed_the_servo_answers_at(
        rig_port: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    _rig, port, ph = rig_port
    # The write itself is answered at the old speed, as the status packet precedes the change.
    assert ph.write1ByteTxRx(port, 1, ADDR_BAUDRATE, 1) == (COMM_SUCCESS, 0)  # 1 = 57600
    assert ph.ping(port, 1)[1] != COMM_SUCCESS  # no longer at 1 Mbps
    assert ph.ping(port, 2)[1] == COMM_SUCCESS  # the other servo still is
    assert port.setBaudRate(57600)
    assert ph.read1ByteTxRx(port, 1, ADDR_BAUDRATE) == (1, COMM_SUCCESS, 0)
    assert ph.ping(port, 2)[1] != COMM_SUCCESS


@pytest.mark.parametrize(("option", "id_after", "baud_after"),
                         [(0x01, 2, 57600), (0x02, 2, 1_000_000), (0xFF, 1, 57600)])
def test_factory_reset_as_in_the_sdk_example(
        rig_port: tuple[MockRig, PortHandler, PacketHandler], option: int, id_after: int,
        baud_after: int) -> None:
    """factory_reset.py: reset servo 2, then find it at the factory baud rate (57600) and read
    its Baud Rate, set one by register and read it back. Option 0x02 keeps ID and baud rate,
    0x01 only the ID, 0xFF neither (factory ID 1)."""
    _rig, port, ph = rig_port
    assert ph.factoryReset(port, 2, option) == (COMM_SUCCESS, 0)
    assert port.setBaudRate(baud_after)
    value, result, error = ph.read1ByteTxRx(port, id_after, ADDR_BAUDRATE)
    assert (value, result, error) == ({57600: 1, 1_000_000: 3}[baud_after], COMM_SUCCESS, 0)
    if baud_after == 57600:
        assert ph.write1ByteTxRx(port, id_after, ADDR_BAUDRATE, 3) == (COMM_SUCCESS, 0)
        assert port.setBaudRate(1_000_000)
    assert ph.read1ByteTxRx(port, id_after, ADDR_BAUDRATE) == (3, COMM_SUCCESS, 0)


def test_broadcast_factory_reset_all_is_ignored(
        rig_port: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    _rig, port, ph = rig_port
    ph.factoryReset(port, proto.BROADCAST_ID, 0xFF)
    assert ph.ping(port, 2)[1] == COMM_SUCCESS  # still ID 2 at 1 Mbps


def test_clear_multi_turn_as_in_the_sdk_example() -> None:
    """clear_multi_turn.py: Extended Position mode, torque on, stop at the present position,
    wait, Clear Multi-Turn, read the position: now within one turn, same angle in the turn."""
    start = 3 * 4096 + 1808.0
    with MockRig([MockServoSpec(1, "XM430-W350", start)]) as rig:
        port = PortHandler(rig.port_path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = PacketHandler(2.0)
        assert ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 4) == (COMM_SUCCESS, 0)
        assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
        # Moving: the Clear instruction is refused with Result Fail.
        assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, int(start) + 3000) == (
            COMM_SUCCESS, 0)
        time.sleep(0.05)
        assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 1)
        present, result, _ = ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION)
        assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, present) == (COMM_SUCCESS, 0)
        time.sleep(0.3)
        present, result, _ = ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION)
        assert result == COMM_SUCCESS and present > 4096
        assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 0)
        after, result, _ = ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION)
        assert result == COMM_SUCCESS and after == present % 4096
        time.sleep(0.1)  # the servo holds there: its goal moved by the same whole turns
        assert abs(rig.position(1) - after) < 2
        port.closePort()


def _indirect_setup(port: PortHandler, ph: PacketHandler, dxl_id: int, addr_write: int,
                    addr_read: int) -> None:
    """The indirect_address.py mapping: write = Goal Position + LED, read = Present Position
    + Moving (torque off first, as the example does)."""
    assert ph.write1ByteTxRx(port, dxl_id, ADDR_TORQUE_ENABLE, 0) == (COMM_SUCCESS, 0)
    for k in range(4):
        assert ph.write2ByteTxRx(port, dxl_id, addr_write + 2 * k, ADDR_GOAL_POSITION + k) == (
            COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, dxl_id, addr_write + 8, ADDR_LED) == (COMM_SUCCESS, 0)
    for k in range(4):
        assert ph.write2ByteTxRx(port, dxl_id, addr_read + 2 * k,
                                 ADDR_PRESENT_POSITION + k) == (COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, dxl_id, addr_read + 8, ADDR_MOVING) == (COMM_SUCCESS, 0)
    assert ph.write1ByteTxRx(port, dxl_id, ADDR_TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)


@pytest.mark.parametrize(("model", "data_write", "data_read"),
                         [("XM430-W350", 224, 229), ("XL330-M288", 208, 213)])
def test_indirect_address_as_in_the_sdk_example(model: str, data_write: int, data_read: int
                                                ) -> None:
    """indirect_address.py: Indirect Address 1..5 (168) <- Goal Position + LED, 6..10 (178) <-
    Present Position + Moving; a Sync Write to Indirect Data 1 and Sync Reads of Indirect
    Data 6 move the servo and follow it (Indirect Data 1 is at 224 on the XM430, 208 on the
    XL330)."""
    with MockRig([MockServoSpec(1, model)]) as rig:
        port = PortHandler(rig.port_path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = PacketHandler(2.0)
        _indirect_setup(port, ph, 1, 168, 178)
        write = GroupSyncWrite(port, ph, data_write, 5)
        read = GroupSyncRead(port, ph, data_read, 5)
        assert read.addParam(1)
        for goal, led in ((3000, 1), (1200, 0)):
            assert write.addParam(1, [*_u32(goal), led])
            assert write.txPacket() == COMM_SUCCESS
            write.clearParam()

            def written(goal: int = goal, led: int = led) -> bool:
                return (rig.register(1, Reg.GOAL_POSITION), rig.register(1, Reg.LED)) == (
                    goal, led)

            _wait_until(written)

            def arrived(goal: int = goal) -> bool:
                if (result := read.txRxPacket()) == COMM_RX_TIMEOUT:
                    return False  # a stall of this shared machine past the SDK's 34 ms
                assert result == COMM_SUCCESS
                assert read.isAvailable(1, data_read, 4) and read.isAvailable(1, data_read + 4, 1)
                present = read.getData(1, data_read, 4)
                moving = read.getData(1, data_read + 4, 1)
                assert present == rig.register(1, Reg.PRESENT_POSITION) or moving
                return abs(goal - present) <= 20

            _wait_until(arrived)
        port.closePort()


def test_indirect_entries_past_256_and_the_end_of_the_table() -> None:
    with MockRig([MockServoSpec(1, "XM430-W350", 1234.0), MockServoSpec(2, "XL330-M288")]) as rig:
        port = PortHandler(rig.port_path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        ph = PacketHandler(2.0)
        # XM430: Indirect Address 29 (578) -> Indirect Data 29 (634), Protocol 2.0 only.
        assert ph.read2ByteTxRx(port, 1, 578) == (634, COMM_SUCCESS, 0)  # factory value
        for k in range(4):
            assert ph.write2ByteTxRx(port, 1, 578 + 2 * k, ADDR_PRESENT_POSITION + k) == (
                COMM_SUCCESS, 0)
        assert ph.read4ByteTxRx(port, 1, 634) == (1234, COMM_SUCCESS, 0)
        assert ph.readTxRx(port, 1, 661, 1)[1:] == (COMM_SUCCESS, 0)  # Indirect Data 56
        assert ph.readTxRx(port, 1, 661, 2)[2] != 0  # past the table
        # XL330: the table ends with Indirect Data 20 at 227.
        assert ph.readTxRx(port, 2, 227, 1)[1:] == (COMM_SUCCESS, 0)
        assert ph.readTxRx(port, 2, 228, 1)[2] != 0
        # Indirect addresses are set with torque off; an address into Indirect Data is refused.
        assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
        assert ph.write2ByteTxRx(port, 1, 168, ADDR_LED)[1] == 7  # Access Error
        assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 0) == (COMM_SUCCESS, 0)
        assert ph.write2ByteTxRx(port, 1, 168, 230)[1] == 4  # Data Range Error
        port.closePort()


def test_fast_sync_read_as_in_the_sdk_example(
        rig_port: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    """fast_sync_read.py: Sync Write goal positions, then GroupSyncRead.fastSyncRead() of
    Present Position until both servos arrive."""
    _rig, port, ph = rig_port
    for dxl_id in (1, 2):
        assert ph.write1ByteTxRx(port, dxl_id, ADDR_TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
    write = GroupSyncWrite(port, ph, ADDR_GOAL_POSITION, 4)
    read = GroupSyncRead(port, ph, ADDR_PRESENT_POSITION, 4)
    assert read.addParam(1) and read.addParam(2)
    for goal in (0, 4095):
        assert write.addParam(1, _u32(goal)) and write.addParam(2, _u32(goal))
        assert write.txPacket() == COMM_SUCCESS
        write.clearParam()

        def arrived(goal: int = goal) -> bool:
            if (result := read.fastSyncRead()) == COMM_RX_TIMEOUT:
                return False  # a stall of this shared machine past the SDK's fixed 34 ms
            assert result == COMM_SUCCESS
            assert read.isAvailable(1, ADDR_PRESENT_POSITION, 4)
            assert read.isAvailable(2, ADDR_PRESENT_POSITION, 4)
            return all(abs(goal - read.getData(i, ADDR_PRESENT_POSITION, 4)) <= 20
                       for i in (1, 2))

        _wait_until(arrived)


def test_fast_sync_read_is_one_packet_with_a_crc_per_slot() -> None:
    with MockRig([MockServoSpec(i, "XM430-W350", 100.0 * i) for i in (1, 2, 3)]) as rig:
        (reply,) = rig.feed(proto.build_packet(proto.BROADCAST_ID, proto.Instruction.FAST_SYNC_READ,
                                               bytes([132, 0, 4, 0, 3, 1, 2])))
    # 8 header bytes + 3 slots of ERR ID DATA(4) CRC(2)
    assert len(reply) == 8 + 3 * (4 + 4) and reply[4] == proto.BROADCAST_ID
    assert reply[5] | reply[6] << 8 == len(reply) - 7
    for k, dxl_id in enumerate((3, 1, 2)):
        slot = 8 + 8 * k
        assert reply[slot:slot + 2] == bytes([0, dxl_id])
        assert int.from_bytes(reply[slot + 2:slot + 6], "little") == 100 * dxl_id
        assert proto.crc16(reply[:slot + 6]) == reply[slot + 6] | reply[slot + 7] << 8


def test_fast_sync_read_with_a_silent_servo_is_cut_short(
        rig_port: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    rig, port, ph = rig_port
    rig.inject(Fault(FaultKind.SILENT, 2))
    read = GroupSyncRead(port, ph, ADDR_PRESENT_POSITION, 4)
    assert read.addParam(1) and read.addParam(2)
    assert read.fastSyncRead() != COMM_SUCCESS


def test_fast_bulk_read_as_in_the_sdk_example(
        rig_port: tuple[MockRig, PortHandler, PacketHandler]) -> None:
    """fast_bulk_read.py: Bulk Write goal position (ID 1) and LED (ID 2), then
    GroupBulkRead.fastBulkRead() of Present Position (ID 1) and LED (ID 2)."""
    _rig, port, ph = rig_port
    for dxl_id in (1, 2):
        ph.write1ByteTxRx(port, dxl_id, ADDR_TORQUE_ENABLE, 1)
    write = GroupBulkWrite(port, ph)
    read = GroupBulkRead(port, ph)
    assert read.addParam(1, ADDR_PRESENT_POSITION, 4) and read.addParam(2, ADDR_LED, 1)
    for goal, led in ((4095, 1), (0, 0)):
        assert write.addParam(1, ADDR_GOAL_POSITION, 4, _u32(goal))
        assert write.addParam(2, ADDR_LED, 1, [led])
        assert write.txPacket() == COMM_SUCCESS
        write.clearParam()

        def arrived(goal: int = goal, led: int = led) -> bool:
            if (result := read.fastBulkRead()) == COMM_RX_TIMEOUT:
                return False  # a stall of this shared machine past the SDK's fixed 34 ms
            assert result == COMM_SUCCESS
            assert read.isAvailable(1, ADDR_PRESENT_POSITION, 4)
            assert read.isAvailable(2, ADDR_LED, 1)
            assert read.getData(2, ADDR_LED, 1) == led
            return abs(goal - read.getData(1, ADDR_PRESENT_POSITION, 4)) <= 20

        _wait_until(arrived)


def test_clear_after_stopping_as_the_sdk_example_stops() -> None:
    """clear_multi_turn.py's own sequence at the factory 57600 baud: the servo turns toward a
    far goal while the example reads Present Position (the Moving flag reads 1 then), the
    example writes the last reading as the goal to stop, waits 0.3 s and sends Clear. A real
    XM430 has stopped by then, so Clear succeeds: the mock judges Moving as it is now."""
    with MockRig([MockServoSpec(1, "XM430-W350", 2048.0)], MockRigConfig(baudrate=57600)) as rig:
        port = PortHandler(rig.port_path)
        assert port.openPort() and port.setBaudRate(57600)
        ph = PacketHandler(2.0)
        assert ph.write1ByteTxRx(port, 1, ADDR_OPERATING_MODE, 4) == (COMM_SUCCESS, 0)
        assert ph.write1ByteTxRx(port, 1, ADDR_TORQUE_ENABLE, 1) == (COMM_SUCCESS, 0)
        assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, 1048575) == (COMM_SUCCESS, 0)
        t0, present = time.monotonic(), 0
        while time.monotonic() - t0 < 0.3:
            present, result, _ = ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION)
            assert result == COMM_SUCCESS
        assert present > 2048 + 100  # it was turning
        assert ph.read1ByteTxRx(port, 1, 122)[0] == 1  # Moving, as last read
        assert ph.write4ByteTxRx(port, 1, ADDR_GOAL_POSITION, present) == (COMM_SUCCESS, 0)
        time.sleep(0.3)
        assert ph.clearMultiTurn(port, 1) == (COMM_SUCCESS, 0)
        after, result, _ = ph.read4ByteTxRx(port, 1, ADDR_PRESENT_POSITION)
        assert result == COMM_SUCCESS and after == present % 4096
        port.closePort()
