"""The OpenCR board on the bus: its register units, the virtual board answering the plain
dynamixel-sdk as the OP3 firmware does, and the bridge's reader."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest
from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, PacketHandler, PortHandler

from hardware import opencr as oc
from hardware.bus import Bus
from hardware.control_table import StatusError
from hardware.mock_rig import MockRig, MockRigConfig, MockServoSpec
from hardware.mock_rig.opencr import VirtualOpenCR, level_at_rest
from hardware.port import open_port
from hardware.servo_map import parse_servo_map
from robopfnn.geometry import quat_to_rpy

READING = oc.ImuReading(gyro=np.array([0.5, -1.25, 2.0]), acc=np.array([1.0, -2.0, 9.5]),
                        rpy=np.array([0.1, -0.2, 3.0]))


def _signed(raw: int) -> int:
    """A 2-byte register's value as the int16 it holds."""
    return raw - 0x10000 if raw >= 0x8000 else raw


@pytest.fixture
def rig() -> Iterator[MockRig]:
    """One servo (ID 1) and an OpenCR (ID 200) reading :data:`READING`."""
    r = MockRig([MockServoSpec(1, "XL430-W250")], MockRigConfig(),
                devices=[VirtualOpenCR(source=lambda: READING)])
    r.start()
    yield r
    r.close()


@pytest.fixture
def sdk(rig: MockRig) -> Iterator[tuple[PortHandler, PacketHandler]]:
    port = PortHandler(rig.port_path)
    assert port.openPort() and port.setBaudRate(1_000_000)
    yield port, PacketHandler(2.0)
    port.closePort()


def test_register_units_are_the_firmware_scale_factors() -> None:
    """1 deg/s is 16.4 units, 1 g is 16384, 0.1 deg is 1 (open_cr_module, dxl_hw_op3)."""
    r = oc.ImuReading(np.array([math.radians(100.0), 0, 0]),
                      np.array([0, 0, oc.STANDARD_GRAVITY]), np.radians([12.3, 0, 0]))
    words = np.frombuffer(oc.encode_imu_block(r), "<i2")
    assert words.tolist() == [1640, 0, 0, 0, 0, 16384, 123, 0, 0]
    back = oc.decode_imu_block(oc.encode_imu_block(r))
    assert np.allclose(back.gyro, r.gyro) and np.allclose(back.acc, r.acc)
    assert np.allclose(back.rpy, r.rpy)


def test_round_trip_is_exact_to_half_a_unit_and_yaw_wraps() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        r = oc.ImuReading(rng.uniform(-30, 30, 3), rng.uniform(-19, 19, 3),
                          np.r_[rng.uniform(-1.5, 1.5, 2), rng.uniform(-9, 9)])
        b = oc.decode_imu_block(oc.encode_imu_block(r))
        assert np.all(np.abs(b.gyro - r.gyro) <= oc.GYRO_UNIT_RAD_S / 2 + 1e-12)
        assert np.all(np.abs(b.acc - r.acc) <= oc.ACC_UNIT_M_S2 / 2 + 1e-12)
        assert np.all(np.abs(b.rpy[:2] - r.rpy[:2]) <= oc.RPY_UNIT_RAD / 2 + 1e-12)
        dyaw = (b.rpy[2] - r.rpy[2] + math.pi) % (2 * math.pi) - math.pi
        assert abs(dyaw) <= oc.RPY_UNIT_RAD / 2 + 1e-12 and -math.pi <= b.rpy[2] < math.pi


def test_rpy_and_quaternion_are_inverse() -> None:
    rng = np.random.default_rng(1)
    for _ in range(100):
        rpy = np.r_[rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3)]
        q = oc.rpy_to_quat(rpy)
        assert abs(np.linalg.norm(q) - 1) < 1e-12
        assert np.allclose(quat_to_rpy(q), rpy, atol=1e-9)
    # yaw 90 deg about z: (cos 45, 0, 0, sin 45)
    assert np.allclose(oc.rpy_to_quat([0, 0, math.pi / 2]), [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])


def test_ping_gives_the_opencr_model_number(sdk: tuple[PortHandler, PacketHandler]) -> None:
    port, ph = sdk
    number, result, error = ph.ping(port, 200)
    assert (result, error, number) == (COMM_SUCCESS, 0, 0x7400)
    found, _ = ph.broadcastPing(port)
    assert found[200] == [0x7400, oc.OPENCR_FIRMWARE] and 1 in found


def test_reads_give_the_table_in_its_units(sdk: tuple[PortHandler, PacketHandler]) -> None:
    port, ph = sdk
    raw, result, _ = ph.read2ByteTxRx(port, 200, oc.ADDR_GYRO + 2)  # Gyro Y
    assert result == COMM_SUCCESS
    assert _signed(raw) == round(-1.25 / oc.GYRO_UNIT_RAD_S)
    raw, _, _ = ph.read2ByteTxRx(port, 200, oc.ADDR_ACC + 4)  # Acc Z
    assert _signed(raw) == round(9.5 / oc.ACC_UNIT_M_S2)
    raw, _, _ = ph.read2ByteTxRx(port, 200, oc.ADDR_RPY + 2)  # Pitch, 0.1 deg
    assert _signed(raw) == round(math.degrees(-0.2) * 10)
    assert ph.read1ByteTxRx(port, 200, oc.ADDR_ID)[0] == 200
    assert ph.read1ByteTxRx(port, 200, oc.ADDR_PRESENT_VOLTAGE)[0] == 120


def test_sync_read_with_the_servos_and_refusals(sdk: tuple[PortHandler, PacketHandler]) -> None:
    """Sync Read of the IMU block answers; an instruction the firmware lacks gets Instruction
    Error; Fast Sync Read is ignored; a write to a read-only register changes nothing."""
    port, ph = sdk
    g = GroupSyncRead(port, ph, *oc.IMU_BLOCK)
    g.addParam(200)
    assert g.txRxPacket() == COMM_SUCCESS
    data = bytes(g.getData(200, oc.IMU_BLOCK[0] + k, 1) for k in range(oc.IMU_BLOCK[1]))
    assert data == oc.encode_imu_block(READING)
    result, error = ph.reboot(port, 200)
    assert result == COMM_SUCCESS and error == StatusError.INSTRUCTION
    assert ph.write2ByteTxRx(port, 200, oc.ADDR_GYRO, 7)[0] == COMM_SUCCESS
    raw, _, _ = ph.read2ByteTxRx(port, 200, oc.ADDR_GYRO)
    assert _signed(raw) == round(0.5 / oc.GYRO_UNIT_RAD_S)
    assert ph.syncReadTx(port, oc.IMU_BLOCK[0], oc.IMU_BLOCK[1], [200], 1, True) == COMM_SUCCESS
    _, result = ph.rxPacket(port, True)
    port.is_using = False
    assert result != COMM_SUCCESS


def test_the_bridge_reads_the_imu_on_the_servo_bus(rig: MockRig) -> None:
    servo_map = parse_servo_map({"robot": "t", "baudrate": 1_000_000, "servo": [
        {"joint": "j", "id": 1, "model": "XL430-W250", "direction": 1, "zero_offset": 2048,
         "min_rad": -1.0, "max_rad": 1.0}]})
    bus = Bus(open_port(rig.port_path, 1_000_000, 15.0), servo_map)
    try:
        imu = oc.OpenCRImu(bus)
        imu.verify()
        r = imu.read()
        assert np.all(np.abs(r.gyro - READING.gyro) <= oc.GYRO_UNIT_RAD_S / 2)
        assert np.all(np.abs(r.rpy - READING.rpy) <= oc.RPY_UNIT_RAD / 2)
        assert np.allclose(r.quat, oc.rpy_to_quat(r.rpy))
        with pytest.raises(Exception, match="not an OpenCR"):
            oc.OpenCRImu(bus, 1).verify()
    finally:
        bus.close()


def test_a_level_board_at_rest_reads_one_g_up() -> None:
    board = VirtualOpenCR(source=level_at_rest)
    err, data = board.read(*oc.IMU_BLOCK)
    assert err == 0
    assert np.frombuffer(data, "<i2").tolist() == [0, 0, 0, 0, 0, 16384, 0, 0, 0]
