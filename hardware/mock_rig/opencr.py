"""A virtual OpenCR board on the mock bus: the IMU of a legged robot (see :mod:`hardware.opencr`
for its control table and units).

It answers Ping (its model number 0x7400 and firmware), Read, Write and Sync/Bulk Read/Write,
as the OP3 firmware does; other instructions get Instruction Error and the Fast reads are
ignored. The IMU registers (gyro, accelerometer, roll/pitch/yaw) are refreshed from an
:data:`ImuSource` whenever they are read: the physics rig's trunk
(``sim.physics_rig.PhysicsPlant.imu``), or :func:`level_at_rest` (no physics: a level robot
standing still).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hardware import opencr as oc
from hardware import protocol as proto
from hardware.control_table import BAUD_CODES, RETURN_DELAY_UNIT_S, StatusError

ImuSource = Callable[[], oc.ImuReading]
"""What the board's sensor reads now."""

_SUPPORTED = frozenset({proto.Instruction.PING, proto.Instruction.READ, proto.Instruction.WRITE,
                        proto.Instruction.SYNC_READ, proto.Instruction.SYNC_WRITE,
                        proto.Instruction.BULK_READ, proto.Instruction.BULK_WRITE})
_WRITABLE = frozenset({oc.ADDR_ID, oc.ADDR_BAUD_RATE, oc.ADDR_RETURN_DELAY_TIME,
                       oc.ADDR_STATUS_RETURN_LEVEL, oc.ADDR_DYNAMIXEL_POWER, 25, 26, 27, 28, 29,
                       oc.ADDR_IMU_CONTROL})
"""Bytes a Write may change (the firmware's RW attributes); others are skipped silently."""


def level_at_rest() -> oc.ImuReading:
    """A level board at rest: no rotation, gravity's reaction up its z axis."""
    return oc.ImuReading(np.zeros(3), np.array([0.0, 0.0, oc.STANDARD_GRAVITY]), np.zeros(3))


class VirtualOpenCR:
    """The board (a :class:`hardware.mock_rig.dispatch.Device`).

    Args:
        device_id: Its ID (200 as on the OP3).
        baud_code: Baud Rate code it listens at (:data:`hardware.control_table.BAUD_CODES`).
        source: Its IMU's readings.
        voltage_v: Supply voltage it reports [V].
    """

    fast_read = False

    def __init__(self, device_id: int = oc.OPENCR_ID, baud_code: int = 3,
                 source: ImuSource = level_at_rest, voltage_v: float = 12.0) -> None:
        self.mem = bytearray(oc.OPENCR_TABLE_SIZE)
        self.mem[0:2] = oc.OPENCR_MODEL_NUMBER.to_bytes(2, "little")
        self.mem[oc.ADDR_FIRMWARE_VERSION] = oc.OPENCR_FIRMWARE
        self.mem[oc.ADDR_ID] = device_id
        self.mem[oc.ADDR_BAUD_RATE] = baud_code
        self.mem[oc.ADDR_STATUS_RETURN_LEVEL] = 2
        self.mem[oc.ADDR_DYNAMIXEL_POWER] = 1
        self.mem[oc.ADDR_PRESENT_VOLTAGE] = round(voltage_v * 10)
        self.source = source
        self.silent = False
        self.delay_s = 0.0
        self.offline_until = 0.0
        self.crc_probability = 0.0
        self.reads = 0

    @property
    def id(self) -> int:
        return self.mem[oc.ADDR_ID]

    @property
    def baudrate(self) -> int:
        return BAUD_CODES[self.mem[oc.ADDR_BAUD_RATE]]

    @property
    def status_return_level(self) -> int:
        return self.mem[oc.ADDR_STATUS_RETURN_LEVEL]

    @property
    def return_delay_s(self) -> float:
        return self.mem[oc.ADDR_RETURN_DELAY_TIME] * RETURN_DELAY_UNIT_S

    def supports(self, instruction: int) -> bool:
        return instruction in _SUPPORTED

    def alert(self) -> int:
        return 0

    def ping_data(self) -> bytes:
        """Model Number and Firmware Version."""
        return bytes([*self.mem[0:2], self.mem[oc.ADDR_FIRMWARE_VERSION]])

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """Read: (error, data); the IMU registers hold the sensor's reading of now."""
        end = address + length
        if address < 0 or length <= 0 or end > len(self.mem):
            return StatusError.DATA_LENGTH, b""
        a, n = oc.IMU_BLOCK
        if address < a + n and a < end:
            self.mem[a : a + n] = oc.encode_imu_block(self.source())
            self.reads += 1
        return 0, bytes(self.mem[address:end])

    def write(self, address: int, data: bytes, now: float) -> int:
        """Write: the writable bytes change, the rest are skipped (as the firmware does)."""
        if address < 0 or not data or address + len(data) > len(self.mem):
            return StatusError.DATA_LENGTH
        for k, b in enumerate(data):
            if address + k in _WRITABLE:
                self.mem[address + k] = b
        return 0

    def advance(self, now: float, last_bus_activity: float) -> None:
        """Nothing moves on its own: the sensor is read when its registers are."""
