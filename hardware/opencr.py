"""The OpenCR board as an IMU on the Dynamixel bus: its control table facts and a reader.

On ROBOTIS robots (the OP3) the OpenCR sub-controller is itself a Protocol 2.0 device on the
servo bus, ID 200, model number 0x7400, and its firmware (``OP3`` library of the OpenCR
Arduino core, ``dxl_node_op3``/``dxl_hw_op3``) publishes its IMU in a small control table
(the OP3 e-manual's "Sub Controller (OpenCR)" table; the framework's ``OPEN-CR.device``):

====  ====  ===============  =========================================================
addr  size  item             unit
====  ====  ===============  =========================================================
0     2     Model Number     0x7400
2     1     Firmware Version
3     1     ID               200
4     1     Baud Rate        Baud Rate (8) codes of the X series (3 = 1 Mbps)
5     1     Return Delay     2 us
16    1     Status Return    0..2
24    1     Dynamixel Power  0/1
31    1     Present Voltage  0.1 V
32    6     Gyro X, Y, Z     int16, 16.4 LSB per deg/s (MPU-9250 at +-2000 deg/s)
38    6     Acc X, Y, Z      int16, 16384 LSB per g (+-2 g full scale)
44    6     Roll, Pitch, Yaw int16, 0.1 deg (the board's attitude filter; z-y-x Euler)
50    1     IMU Control      calibration bits
====  ====  ===============  =========================================================

The scale factors are those of ROBOTIS's ``open_cr_module`` ("-2000 ~ 2000dps(-32800 ~
32800), scale factor : 16.4"; "-2.0 ~ 2.0g(-32768 ~ 32768)") and of the firmware
(``rpy * 10``). The accelerometer reads specific force: ``+1 g`` up the board's z axis at
rest. The yaw has no absolute reference (no magnetometer in the filter): a driver takes it
relative to its value at the start. The firmware answers Ping, Read, Write, Sync/Bulk Read and
Write, and not the Fast variants.

Here the board's axes are taken as the trunk's (x forward, y left, z up); a board mounted
otherwise needs its rotation applied (the OP3's module negates x and y). The one tick read is
:data:`IMU_BLOCK`: gyro, accelerometer and attitude in 18 bytes, one Read instruction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from dynamixel_sdk import COMM_RX_CORRUPT, COMM_SUCCESS

from hardware.bus import Bus
from robopfnn.errors import ConfigError, HardwareError
from robopfnn.geometry import rpy_to_quat, wrap_angle

FloatArray = npt.NDArray[np.float64]

OPENCR_MODEL_NUMBER = 0x7400
"""Model Number (0) of the OpenCR with the OP3 firmware (``DXL_NODE_OP3_MODEL_NUMBER``)."""
OPENCR_ID = 200
"""Its factory ID (``DXL_NODE_OP3_ID``)."""
OPENCR_FIRMWARE = 5
"""Firmware Version (2) the virtual board reports."""
OPENCR_TABLE_SIZE = 51
"""Bytes of its control table (0..50)."""

ADDR_MODEL_NUMBER = 0
ADDR_FIRMWARE_VERSION = 2
ADDR_ID = 3
ADDR_BAUD_RATE = 4
ADDR_RETURN_DELAY_TIME = 5
ADDR_STATUS_RETURN_LEVEL = 16
ADDR_DYNAMIXEL_POWER = 24
ADDR_PRESENT_VOLTAGE = 31
ADDR_GYRO = 32
ADDR_ACC = 38
ADDR_RPY = 44
ADDR_IMU_CONTROL = 50

IMU_BLOCK = (ADDR_GYRO, 18)
"""(address, size) of the tick read: Gyro X..Z, Acc X..Z, Roll, Pitch, Yaw (int16 each)."""

GYRO_LSB_PER_DPS = 16.4
"""Gyro X/Y/Z units per deg/s."""
ACC_LSB_PER_G = 16384.0
"""Acc X/Y/Z units per g."""
RPY_UNIT_DEG = 0.1
"""Roll/Pitch/Yaw unit [deg]."""
STANDARD_GRAVITY = 9.80665
"""1 g [m/s^2]."""
GYRO_UNIT_RAD_S = math.radians(1.0 / GYRO_LSB_PER_DPS)
"""One gyro unit [rad/s] (1.06e-3)."""
ACC_UNIT_M_S2 = STANDARD_GRAVITY / ACC_LSB_PER_G
"""One accelerometer unit [m/s^2] (5.99e-4)."""
RPY_UNIT_RAD = math.radians(RPY_UNIT_DEG)
"""One attitude unit [rad] (1.75e-3)."""


@dataclass(frozen=True)
class ImuReading:
    """One reading of the board, in SI units, board (= trunk) axes.

    Attributes:
        gyro: Angular velocity ``(3,)`` [rad/s].
        acc: Specific force ``(3,)`` [m/s^2] (``(0, 0, +g)`` level at rest).
        rpy: Roll, pitch, yaw ``(3,)`` [rad] (z-y-x Euler angles of the board in its frame of
            reference; yaw from wherever the filter started).
    """

    gyro: FloatArray
    acc: FloatArray
    rpy: FloatArray

    @property
    def quat(self) -> FloatArray:
        """The attitude as a unit quaternion ``(4,)`` (w, x, y, z)."""
        return rpy_to_quat(self.rpy)


def _int16(values: FloatArray) -> list[int]:
    return [int(v) for v in np.clip(np.round(values), -32768, 32767)]


def encode_imu_block(reading: ImuReading) -> bytes:
    """The 18 bytes of :data:`IMU_BLOCK` for ``reading`` (register units, rounded, saturated
    at the int16 range); yaw wrapped into [-180, 180) deg."""
    rpy = np.asarray(reading.rpy, float).copy()
    rpy[2] = wrap_angle(float(rpy[2]))
    words = (_int16(np.asarray(reading.gyro, float) / GYRO_UNIT_RAD_S)
             + _int16(np.asarray(reading.acc, float) / ACC_UNIT_M_S2)
             + _int16(rpy / RPY_UNIT_RAD))
    return b"".join(w.to_bytes(2, "little", signed=True) for w in words)


def decode_imu_block(data: bytes) -> ImuReading:
    """:class:`ImuReading` of the 18 bytes of :data:`IMU_BLOCK`.

    Raises:
        ConfigError: ``data`` is not 18 bytes.
    """
    if len(data) != IMU_BLOCK[1]:
        raise ConfigError(f"an OpenCR IMU block is {IMU_BLOCK[1]} bytes, got {len(data)}")
    w = np.array([int.from_bytes(data[k : k + 2], "little", signed=True)
                  for k in range(0, 18, 2)], float)
    return ImuReading(w[0:3] * GYRO_UNIT_RAD_S, w[3:6] * ACC_UNIT_M_S2, w[6:9] * RPY_UNIT_RAD)


class OpenCRImu:
    """The OpenCR's IMU, read through a :class:`hardware.bus.Bus` (its port, packet handler
    and lock: the reads interleave with the servo ticks on the same wire).

    Args:
        bus: The robot's bus.
        device_id: The board's ID.
    """

    def __init__(self, bus: Bus, device_id: int = OPENCR_ID) -> None:
        self.bus = bus
        self.id = device_id
        self.reads = 0
        self.retries = 0

    def verify(self) -> None:
        """Ping the board and check its model number.

        Raises:
            HardwareError: no answer, or another model at that ID.
        """
        bus = self.bus
        with bus.lock:
            number, result, _ = bus.ph.ping(bus.port, self.id)
        if result != COMM_SUCCESS:
            raise HardwareError(f"no OpenCR at ID {self.id}: the IMU of a legged robot is read "
                                "from its OpenCR board on the servo bus (check its power, ID and "
                                "baud rate, or pass the right --imu-id)")
        if number != OPENCR_MODEL_NUMBER:
            raise HardwareError(f"ID {self.id} is model number {number}, not an OpenCR "
                                f"({OPENCR_MODEL_NUMBER})")

    def read(self) -> ImuReading:
        """One Read of :data:`IMU_BLOCK` (with the bus's retries).

        Raises:
            HardwareError: the board did not answer or answered with an error.
        """
        bus = self.bus
        address, size = IMU_BLOCK
        retries = int(bus.config.retries)
        result = COMM_SUCCESS
        with bus.lock:
            for attempt in range(retries + 1):
                data, result, error = bus.ph.readTxRx(bus.port, self.id, address, size)
                if result == COMM_SUCCESS and not error & 0x7F:
                    self.reads += 1
                    return decode_imu_block(bytes(data))
                if result == COMM_SUCCESS:
                    raise HardwareError(f"OpenCR {self.id}: reading its IMU failed (status "
                                        f"error 0x{error:02X})")
                if attempt < retries:
                    self.retries += 1
                    bus.settle()
        what = "corrupted replies" if result == COMM_RX_CORRUPT else "no answer"
        raise HardwareError(f"OpenCR {self.id}: {what} to a read of its IMU")
