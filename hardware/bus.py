"""The servo bus: dynamixel-sdk Protocol 2.0 over a port passed in, checked against a servo map.

One :class:`Bus` per port. Per control tick it sends one Sync Write of Goal Position and one
read of the servos' state. After :meth:`Bus.configure` (with ``BusConfig.health_in_tick``)
each servo's Indirect Data 1..14 hold Present Current/Load, Velocity, Position, Input
Voltage, Temperature and Hardware Error Status, so one read per tick brings state and health
together; the read is a Fast Sync Read (one status packet for the whole bus; a Fast Bulk Read
where the models' Indirect Data addresses differ) when every servo answered one at
configuration, else a Sync/Bulk Read. Before that, or with the option off, the tick reads
Present Current/Load, Velocity and Position (addresses 126..135) and the health reads are
separate. The SDK's
``GroupSyncRead.rxPacket`` stops at the first missing reply (one silent servo blanks the whole
read) and drops each reply's error byte (so Alert bits are lost); here the sync read is sent
with the SDK's ``GroupSyncRead.txPacket`` and the replies are collected with the SDK's
``rxPacket`` by ID, keeping every error byte; servos that did not answer are read one by one
(bounded retries). An Alert bit makes the bus read Hardware Error Status (70) and raise
:class:`ServoAlert` with the decoded bits; a reply with another error number is not used as
data (counted in :class:`BusStats`).

Byte stuffing: dynamixel-sdk 4.1's ``txPacket`` computes the stuffed packet but sends the
unstuffed one (it drops ``addStuffing``'s return value). The bridge's packets cannot contain
``FF FF FD``: IDs are at most 252 and goal positions 0..4095 (high bytes 0x00..0x0F).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import NoReturn

import numpy as np
import numpy.typing as npt
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)

from hardware import protocol as proto
from hardware.control_table import (
    ALERT_BIT,
    BAUD_CODES,
    BUS_WATCHDOG_UNIT_S,
    FACTORY_BAUD_CODE,
    HEALTH_BLOCK_ADDRESS,
    HEALTH_BLOCK_SIZE,
    MAX_TICK,
    STATE_BLOCK_ADDRESS,
    STATE_BLOCK_SIZE,
    TICK_BLOCK_SIZE,
    TICK_BLOCK_SOURCES,
    VOLTAGE_UNIT_V,
    ControlTable,
    OperatingMode,
    Reg,
    StatusError,
    describe_hardware_error,
    model_name,
    table_for,
)
from hardware.port import PortDisconnected
from hardware.servo_map import ServoMap
from robopfnn.errors import ConfigError, HardwareError

SETTLE_S = 0.005
"""Wait before a retry [s], for a late status packet to arrive and be dropped."""

log = logging.getLogger(__name__)

_STATUS_TEXT = {
    StatusError.RESULT_FAIL: "Result Fail",
    StatusError.INSTRUCTION: "Instruction Error",
    StatusError.CRC: "CRC Error",
    StatusError.DATA_RANGE: "Data Range Error",
    StatusError.DATA_LENGTH: "Data Length Error",
    StatusError.DATA_LIMIT: "Data Limit Error",
    StatusError.ACCESS: "Access Error",
}

CHECKLIST = ("check that the servos are powered, the cable is seated, the baud rate matches "
             f"(factory default {BAUD_CODES[FACTORY_BAUD_CODE]}), the IDs match servos.toml, "
             "and the USB latency timer is 1 ms")


class ServoNotResponding(HardwareError):
    """A servo did not answer (after retries)."""

    def __init__(self, ids: Sequence[int], message: str) -> None:
        super().__init__(message)
        self.ids = tuple(ids)


class ServoChecksumError(HardwareError):
    """A servo answers, but its replies fail their CRC (after retries)."""

    def __init__(self, ids: Sequence[int], message: str) -> None:
        super().__init__(message)
        self.ids = tuple(ids)


CRC_CHECKLIST = ("check the cable and its connectors, the bus termination and supply noise, "
                 "and that no other program or adapter drives the bus")


class ServoAlert(HardwareError):
    """A servo reported a hardware error (Alert bit / Hardware Error Status)."""

    def __init__(self, servo_id: int, status: int) -> None:
        bits = describe_hardware_error(status)
        super().__init__(
            f"servo {servo_id} reports a hardware error (status 0x{status:02X}): "
            f"{'; '.join(bits) or 'alert bit set'}; torque stays off until a reboot "
            f"(robopfnn scan --port PORT --reboot {servo_id})"
        )
        self.servo_id = servo_id
        self.status = status
        self.bits = tuple(bits)


def status_error_text(error: int) -> str:
    """Readable form of a status packet's error byte."""
    parts = []
    if error & ALERT_BIT:
        parts.append("Alert (hardware error)")
    num = error & 0x7F
    if num:
        parts.append(_STATUS_TEXT.get(StatusError(num) if num <= 7 else StatusError.NONE,
                                      f"error {num}"))
    return ", ".join(parts) or "no error"


@dataclass(frozen=True)
class BusConfig:
    """Bus setup.

    Attributes:
        retries: Extra attempts of a single-servo transaction after a failure.
        return_delay: Return Delay Time written by :meth:`Bus.configure` [2 us units];
            0 removes the factory 500 us per status packet.
        profile_velocity: Profile Velocity [0.229 rev/min units], 0 = none (fastest).
        profile_acceleration: Profile Acceleration [214.577 rev/min^2 units], 0 = none.
        bus_watchdog_s: Bus Watchdog [s] (rounded to 20 ms steps, at most 2.54 s); 0 = off.
        write_position_limits: Write Min/Max Position Limit from the servo map (EEPROM).
        health_in_tick: Map state and health into Indirect Data 1..14 at configuration, so one
            read per tick brings both (Indirect Address 1..14 are overwritten).
        fast_read: Use Fast Sync/Bulk Read for that read where every servo answers one.
    """

    retries: int = 2
    return_delay: int = 0
    profile_velocity: int = 0
    profile_acceleration: int = 0
    bus_watchdog_s: float = 0.1
    write_position_limits: bool = True
    health_in_tick: bool = True
    fast_read: bool = True

    def __post_init__(self) -> None:
        if self.retries < 0:
            raise ConfigError("retries must be >= 0")
        if not 0 <= self.return_delay <= 254:
            raise ConfigError("return_delay must be in 0..254 (2 us units)")
        if not 0 <= self.bus_watchdog_s <= 127 * BUS_WATCHDOG_UNIT_S:
            raise ConfigError("bus_watchdog_s must be in 0..2.54 s")


@dataclass
class BusStats:
    """Counters of what went wrong on the bus (cumulative)."""

    sync_reads: int = 0
    partial_sync_reads: int = 0
    fallback_reads: int = 0
    failed_reads: int = 0
    corrupt_packets: int = 0
    error_replies: int = 0
    retries: int = 0
    fast_reads: int = 0


@dataclass(frozen=True)
class ServoState:
    """Raw state of all servos in servo-map order, from one tick's sync read.

    Attributes:
        position: Present Position (n,) [ticks].
        velocity: Present Velocity (n,) [0.229 rev/min units].
        effort: Present Current (n,) [model units] or Present Load on the XL430 [0.1 %].
        valid: (n,) True where the servo answered this tick.
    """

    position: npt.NDArray[np.int64]
    velocity: npt.NDArray[np.int64]
    effort: npt.NDArray[np.int64]
    valid: npt.NDArray[np.bool_]


@dataclass(frozen=True)
class Health:
    """Slow-changing condition of all servos (servo-map order).

    Attributes:
        voltage_v: Present Input Voltage (n,) [V] (NaN where unread).
        temperature_c: Present Temperature (n,) [degC] (NaN where unread).
        hardware_error: Hardware Error Status (n,) (0 where unread).
    """

    voltage_v: npt.NDArray[np.float64]
    temperature_c: npt.NDArray[np.float64]
    hardware_error: npt.NDArray[np.int64]


@dataclass(frozen=True)
class ServoLimits:
    """Limits read back from each servo's EEPROM by :meth:`Bus.configure` (servo-map order).

    Attributes:
        temperature_limit_c: Temperature Limit (31) (n,) [degC].
        min_voltage_v: Min Voltage Limit (34) (n,) [V].
        max_voltage_v: Max Voltage Limit (32) (n,) [V].
    """

    temperature_limit_c: npt.NDArray[np.float64]
    min_voltage_v: npt.NDArray[np.float64]
    max_voltage_v: npt.NDArray[np.float64]


@dataclass
class _Block:
    address: int
    size: int
    group: GroupSyncRead = field(repr=False)


@dataclass(frozen=True)
class _TickRead:
    """The read of the mapped state+health block: per servo its Indirect Data 1 address."""

    addresses: tuple[int, ...]
    size: int
    fast: bool

    @property
    def same_address(self) -> bool:
        return len(set(self.addresses)) == 1


class Bus:
    """Protocol 2.0 bus of one robot's servos over an already opened port.

    Args:
        port: An open ``PortHandler`` (e.g. from :func:`hardware.port.open_port`).
        servo_map: The robot's servos; reads and writes are in its order.
        config: Bus setup.
    """

    def __init__(self, port: PortHandler, servo_map: ServoMap, config: BusConfig | None = None
                 ) -> None:
        self.port = port
        self.servo_map = servo_map
        self.config = config or BusConfig()
        self.ph = PacketHandler(2.0)
        self.ids: tuple[int, ...] = servo_map.ids
        self.tables: tuple[ControlTable, ...] = tuple(table_for(s.model) for s in servo_map.servos)
        self.stats = BusStats()
        self.lock = threading.RLock()
        """Held for every transaction; other threads (the software watchdog) take it too."""
        goal = self.tables[0][Reg.GOAL_POSITION]
        self._goal_size = goal.size
        self._sync_write = GroupSyncWrite(port, self.ph, goal.address, goal.size)
        for i in self.ids:
            self._sync_write.addParam(i, [0] * goal.size)
        self._state = self._block(STATE_BLOCK_ADDRESS, STATE_BLOCK_SIZE)
        self._health = self._block(HEALTH_BLOCK_ADDRESS, HEALTH_BLOCK_SIZE)
        hw = self.tables[0][Reg.HARDWARE_ERROR_STATUS]
        self._hw_error = self._block(hw.address, hw.size)
        self._last_state: ServoState | None = None
        self._last_health: Health | None = None
        self._alert_pending: int | None = None
        self._tick: _TickRead | None = None
        self._corrupt: set[int] = set()
        self.corrupt_ids: frozenset[int] = frozenset()
        """Servos whose replies failed their CRC in the last read and that stayed unread."""

    def _block(self, address: int, size: int) -> _Block:
        g = GroupSyncRead(self.port, self.ph, address, size)
        for i in self.ids:
            g.addParam(i)
        return _Block(address, size, g)

    # -- single-servo transactions ------------------------------------------------------
    def ping(self, servo_id: int) -> int | None:
        """Model Number of ``servo_id``, or None if it does not answer (after retries)."""
        with self.lock:
            for attempt in range(self.config.retries + 1):
                number, result, _ = self.ph.ping(self.port, servo_id)
                if result == COMM_SUCCESS:
                    return int(number)
                if attempt < self.config.retries:
                    self.stats.retries += 1
                    self.settle()
            return None

    def broadcast_ping(self) -> dict[int, tuple[int, int]]:
        """Every servo on the bus: {id: (model number, firmware version)}."""
        with self.lock:
            found, _result = self.ph.broadcastPing(self.port)
            return {int(k): (int(v[0]), int(v[1])) for k, v in found.items()}

    def verify(self) -> None:
        """Ping every servo of the map and check its model number.

        Raises:
            ServoNotResponding: some IDs did not answer (message lists them and what to check).
            HardwareError: a servo's model differs from servos.toml.
        """
        missing: list[int] = []
        wrong: list[str] = []
        for entry, table in zip(self.servo_map.servos, self.tables, strict=True):
            number = self.ping(entry.id)
            if number is None:
                missing.append(entry.id)
            elif number != table.model_number:
                wrong.append(
                    f"ID {entry.id} ({entry.joint}) is {model_name(number)} (model number "
                    f"{number}) but servos.toml says {table.model} ({table.model_number})"
                )
        if missing:
            raise ServoNotResponding(
                missing,
                f"no answer from servo ID(s) {', '.join(map(str, missing))} on "
                f"{self.port.getPortName()} at {self.port.getBaudRate()} baud: {CHECKLIST}",
            )
        if wrong:
            raise HardwareError("servo model mismatch: " + "; ".join(wrong))

    def _entry_index(self, servo_id: int) -> int:
        try:
            return self.ids.index(servo_id)
        except ValueError:
            raise ConfigError(f"servo {servo_id} is not in the servo map {self.ids}") from None

    def settle(self) -> None:
        """Before a retry: let a late answer to the failed request arrive, then drop it, so
        it is not taken for the answer to the next one (a status packet does not say which
        request it answers)."""
        time.sleep(SETTLE_S)
        self.port.clearPort()

    def read_register(self, servo_id: int, reg: Reg) -> int:
        """Read one register of one servo (with retries); HardwareError on failure."""
        r = self.tables[self._entry_index(servo_id)][reg]
        with self.lock:
            for attempt in range(self.config.retries + 1):
                data, result, error = self.ph.readTxRx(self.port, servo_id, r.address, r.size)
                if result == COMM_SUCCESS:
                    if error & 0x7F:
                        raise HardwareError(
                            f"servo {servo_id}: reading {reg.value} ({r.address}) failed: "
                            f"{status_error_text(error)}"
                        )
                    return r.from_bytes(data)
                if result == COMM_RX_CORRUPT:
                    self.stats.corrupt_packets += 1
                if attempt < self.config.retries:
                    self.stats.retries += 1
                    self.settle()
        self._raise_unanswered(servo_id, result, f"a read of {reg.value}")

    def write_register(self, servo_id: int, reg: Reg, value: int) -> None:
        """Write one register of one servo and check its status (with retries)."""
        table = self.tables[self._entry_index(servo_id)]
        r = table[reg]
        payload = list(r.to_bytes(value))
        with self.lock:
            for attempt in range(self.config.retries + 1):
                result, error = self.ph.writeTxRx(self.port, servo_id, r.address, r.size, payload)
                if result == COMM_SUCCESS:
                    if error & 0x7F:
                        hint = ""
                        if (error & 0x7F) == StatusError.ACCESS and r.area.value == "EEPROM":
                            hint = " (EEPROM is locked while torque is on)"
                        raise HardwareError(
                            f"servo {servo_id}: writing {value} to {reg.value} ({r.address}) "
                            f"failed: {status_error_text(error)}{hint}"
                        )
                    return
                if result == COMM_RX_CORRUPT:
                    self.stats.corrupt_packets += 1
                if attempt < self.config.retries:
                    self.stats.retries += 1
                    self.settle()
        self._raise_unanswered(servo_id, result, f"writing {reg.value}")

    def _raise_unanswered(self, servo_id: int, result: int, what: str) -> NoReturn:
        """ServoChecksumError when the last reply arrived corrupted, else ServoNotResponding."""
        if result == COMM_RX_CORRUPT:
            raise ServoChecksumError([servo_id], (
                f"servo {servo_id} answered {what} with a corrupted packet (checksum/CRC "
                f"mismatch) {self.config.retries + 1} times: {CRC_CHECKLIST}"))
        raise ServoNotResponding([servo_id], f"servo {servo_id} did not answer {what}: "
                                             f"{CHECKLIST}")

    def _write_eeprom_if_changed(self, servo_id: int, reg: Reg, value: int) -> None:
        if self.read_register(servo_id, reg) != value:
            log.info("servo %d: writing %s = %d to EEPROM", servo_id, reg.value, value)
            self.write_register(servo_id, reg, value)

    def reboot(self, servo_id: int) -> None:
        """Reboot one servo (clears a shutdown; torque comes back off)."""
        with self.lock:
            result, _error = self.ph.reboot(self.port, servo_id)
        if result != COMM_SUCCESS:
            raise ServoNotResponding([servo_id], f"servo {servo_id} did not answer the reboot")

    # -- setup ------------------------------------------------------------------------------
    def set_torque(self, on: bool, ids: Iterable[int] | None = None, retries: int | None = None
                   ) -> list[int]:
        """Torque on/off; returns the IDs that could not be set (after retries)."""
        failed = []
        todo = list(self.ids if ids is None else ids)
        tries = (self.config.retries if retries is None else retries) + 1
        for servo_id in todo:
            ok = False
            for _ in range(tries):
                try:
                    self.write_register(servo_id, Reg.TORQUE_ENABLE, 1 if on else 0)
                    ok = True
                    break
                except HardwareError:
                    continue
            if not ok:
                failed.append(servo_id)
        return failed

    def position_limits_ticks(self) -> list[tuple[int, int]]:
        """(min, max) Goal Position per servo [ticks] from the map's joint limits."""
        out = []
        for s in self.servo_map.servos:
            a, b = s.to_ticks(s.min_rad), s.to_ticks(s.max_rad)
            out.append((max(0, min(a, b)), min(MAX_TICK, max(a, b))))
        return out

    def configure(self) -> ServoLimits:
        """Torque off, then return delay, Position Control Mode and position limits (EEPROM,
        written only when they differ), then profile and Bus Watchdog (RAM).

        Returns the servos' temperature and voltage limits for the health checks.
        """
        failed = self.set_torque(False)
        if failed:
            raise ServoNotResponding(failed, f"servo(s) {failed} did not accept torque off")
        limits = self.position_limits_ticks()
        temp, vmin, vmax = [], [], []
        wd_units = round(self.config.bus_watchdog_s / BUS_WATCHDOG_UNIT_S)
        for servo_id, (lo, hi) in zip(self.ids, limits, strict=True):
            err = self.read_register(servo_id, Reg.HARDWARE_ERROR_STATUS)
            if err:
                raise ServoAlert(servo_id, err)
            self._write_eeprom_if_changed(servo_id, Reg.RETURN_DELAY_TIME, self.config.return_delay)
            self._write_eeprom_if_changed(servo_id, Reg.OPERATING_MODE, OperatingMode.POSITION)
            if self.config.write_position_limits:
                self._write_eeprom_if_changed(servo_id, Reg.MIN_POSITION_LIMIT, lo)
                self._write_eeprom_if_changed(servo_id, Reg.MAX_POSITION_LIMIT, hi)
            self.write_register(servo_id, Reg.PROFILE_VELOCITY, self.config.profile_velocity)
            self.write_register(servo_id, Reg.PROFILE_ACCELERATION,
                                self.config.profile_acceleration)
            self.write_register(servo_id, Reg.BUS_WATCHDOG, 0)  # clears a fired watchdog
            if wd_units:
                self.write_register(servo_id, Reg.BUS_WATCHDOG, wd_units)
            temp.append(self.read_register(servo_id, Reg.TEMPERATURE_LIMIT))
            vmin.append(self.read_register(servo_id, Reg.MIN_VOLTAGE_LIMIT) * VOLTAGE_UNIT_V)
            vmax.append(self.read_register(servo_id, Reg.MAX_VOLTAGE_LIMIT) * VOLTAGE_UNIT_V)
        self._tick = None
        if self.config.health_in_tick:
            self._map_tick_block()
        return ServoLimits(np.array(temp, float), np.array(vmin, float), np.array(vmax, float))

    def _map_tick_block(self) -> None:
        """Point Indirect Address 1..14 of every servo at :data:`TICK_BLOCK_SOURCES` (torque
        is off), then try one Fast Sync/Bulk Read of the block: if every servo answers it
        correctly, the ticks use it."""
        targets = [a + i for a, n in TICK_BLOCK_SOURCES for i in range(n)]
        payload = b"".join(t.to_bytes(2, "little") for t in targets)
        for servo_id, table in zip(self.ids, self.tables, strict=True):
            self._write_raw(servo_id, table.indirect_address_address(1), payload)
        addresses = tuple(t.indirect_data_address(1) for t in self.tables)
        self._tick = _TickRead(addresses, TICK_BLOCK_SIZE, fast=False)
        if self.config.fast_read:
            probe = _TickRead(addresses, TICK_BLOCK_SIZE, fast=True)
            got = self._collect_fast(probe)
            if len(got) == len(self.ids):
                self._tick = probe
            else:
                log.info("Fast Sync Read not answered by every servo (%d of %d): using Sync "
                         "Read", len(got), len(self.ids))
        self._corrupt.clear()

    def _write_raw(self, servo_id: int, address: int, data: bytes) -> None:
        """Write ``data`` at ``address`` of one servo and check its status (with retries)."""
        with self.lock:
            for attempt in range(self.config.retries + 1):
                result, error = self.ph.writeTxRx(self.port, servo_id, address, len(data),
                                                  list(data))
                if result == COMM_SUCCESS:
                    if error & 0x7F:
                        raise HardwareError(f"servo {servo_id}: writing {len(data)} bytes at "
                                            f"{address} failed: {status_error_text(error)}")
                    return
                if result == COMM_RX_CORRUPT:
                    self.stats.corrupt_packets += 1
                if attempt < self.config.retries:
                    self.stats.retries += 1
                    self.settle()
        self._raise_unanswered(servo_id, result, f"writing address {address}")

    # -- per tick -----------------------------------------------------------------------------
    def write_goals(self, ticks: Sequence[int] | npt.NDArray[np.int64]) -> None:
        """One Sync Write of Goal Position (n,) [ticks] in servo-map order."""
        if len(ticks) != len(self.ids):
            raise ConfigError(f"expected {len(self.ids)} goal positions, got {len(ticks)}")
        for servo_id, t in zip(self.ids, ticks, strict=True):
            self._sync_write.changeParam(servo_id, list(int(t).to_bytes(self._goal_size, "little",
                                                                         signed=True)))
        with self.lock:
            result = self._sync_write.txPacket()
        if result != COMM_SUCCESS:
            raise HardwareError(f"sync write failed: {self.ph.getTxRxResult(result)}")

    def _collect_tick(self, tick: _TickRead) -> dict[int, tuple[int, bytes]]:
        """Sync/Bulk Read of the mapped block, replies collected by ID."""
        return self._collect(_Block(0, tick.size, self._state.group),
                             lambda: self._tx_tick_read(tick, fast=False))

    def _collect(self, block: _Block, send: Callable[[], int] | None = None
                 ) -> dict[int, tuple[int, bytes]]:
        """Send a sync read (or ``send()``) and collect the replies by ID, error bytes kept."""
        got: dict[int, tuple[int, bytes]] = {}
        with self.lock:
            result = block.group.txPacket() if send is None else send()
            if result != COMM_SUCCESS:
                self.port.is_using = False
                raise HardwareError(f"sync read failed to send: {self.ph.getTxRxResult(result)}")
            wanted = set(self.ids)
            try:
                while wanted:
                    pkt, result = self.ph.rxPacket(self.port, False)
                    if result == COMM_SUCCESS:
                        sid = pkt[4]
                        if sid in wanted:
                            wanted.discard(sid)
                            self._take(got, sid, pkt[8], bytes(pkt[9 : 9 + block.size]))
                    elif result == COMM_RX_CORRUPT and pkt and self.port.getTimeSinceStart() < \
                            self.port.packet_timeout:
                        self.stats.corrupt_packets += 1
                        if len(pkt) > 4 and pkt[4] in wanted:
                            self._corrupt.add(pkt[4])
                    else:
                        if result == COMM_RX_CORRUPT:
                            self.stats.corrupt_packets += 1
                        break
            finally:
                self.port.is_using = False
        return got

    def _tx_tick_read(self, tick: _TickRead, fast: bool) -> int:
        """Send the read of the mapped block: Sync Read where every servo has it at the same
        address, else Bulk Read; Fast variants when ``fast``."""
        n = len(self.ids)
        if tick.same_address:
            result = self.ph.syncReadTx(self.port, tick.addresses[0], tick.size, list(self.ids),
                                        n, fast)
        else:
            param: list[int] = []
            for servo_id, address in zip(self.ids, tick.addresses, strict=True):
                param += [servo_id, address & 0xFF, address >> 8, tick.size & 0xFF,
                          tick.size >> 8]
            result = self.ph.bulkReadTx(self.port, param, len(param), fast)
        return int(result)

    def _collect_fast(self, tick: _TickRead) -> dict[int, tuple[int, bytes]]:
        """Send a Fast Sync/Bulk Read of the mapped block and take the slots of its one status
        packet: all of them when the packet's CRC holds; when it does not (or the packet was
        cut short by a silent servo), the slots before the first whose own CRC (that of the
        packet up to it) fails. Error bytes are kept."""
        with self.lock:
            result = self._tx_tick_read(tick, fast=True)
            if result != COMM_SUCCESS:
                self.port.is_using = False
                raise HardwareError(f"fast read failed to send: {self.ph.getTxRxResult(result)}")
            try:
                pkt, result = self.ph.rxPacket(self.port, True)
            finally:
                self.port.is_using = False
        self.stats.fast_reads += 1
        got: dict[int, tuple[int, bytes]] = {}
        wanted = set(self.ids)
        stride = tick.size + 4  # ERR ID DATA CRC
        raw = bytes(pkt)
        if len(raw) < 8 or raw[4] != proto.BROADCAST_ID:
            return got
        intact = result == COMM_SUCCESS
        if not intact:
            self.stats.corrupt_packets += 1
        for k in range(len(self.ids)):
            start = 8 + k * stride
            end = start + stride
            if end > len(raw):
                break
            error, sid = raw[start], raw[start + 1]
            if not intact and proto.crc16(raw[: end - 2]) != (raw[end - 2] | raw[end - 1] << 8):
                if sid in wanted and end == len(raw):
                    self._corrupt.add(sid)  # its slot arrived whole but corrupted
                break
            if sid not in wanted:
                break
            wanted.discard(sid)
            self._take(got, sid, error, raw[start + 2 : start + 2 + tick.size])
        return got

    def _take(self, got: dict[int, tuple[int, bytes]], sid: int, error: int, data: bytes
              ) -> None:
        """Keep one servo's reply unless it reports an error (an Alert is raised later)."""
        if error & 0x7F:  # the servo refused the read: data not valid
            self.stats.error_replies += 1
            log.warning("servo %d: read answered with %s", sid, status_error_text(error))
            if error & ALERT_BIT:
                self._alert_pending = sid
        else:
            got[sid] = (error, data)

    def _read_block(self, block: _Block | _TickRead) -> dict[int, tuple[int, bytes]]:
        """One read of ``block`` for all servos with per-servo fallback reads for missing
        replies; servos whose replies stayed corrupted end up in :attr:`corrupt_ids`."""
        self.stats.sync_reads += 1
        self._alert_pending = None
        self._corrupt = set()
        if isinstance(block, _TickRead):
            got = self._collect_fast(block) if block.fast else self._collect_tick(block)
            size = block.size
            address_of = dict(zip(self.ids, block.addresses, strict=True))
        else:
            got = self._collect(block)
            size = block.size
            address_of = dict.fromkeys(self.ids, block.address)
        if self._alert_pending is not None:
            self._raise_alert(self._alert_pending)
        missing = [i for i in self.ids if i not in got]
        if missing:
            self.stats.partial_sync_reads += 1
        for servo_id in missing:
            self.stats.fallback_reads += 1
            with self.lock:
                for attempt in range(self.config.retries + 1):
                    data, result, error = self.ph.readTxRx(self.port, servo_id,
                                                          address_of[servo_id], size)
                    if result == COMM_SUCCESS and not error & 0x7F:
                        got[servo_id] = (error, bytes(data))
                        self._corrupt.discard(servo_id)
                        break
                    if result == COMM_SUCCESS:
                        self.stats.error_replies += 1
                        if error & ALERT_BIT:
                            self._raise_alert(servo_id)
                    if result == COMM_RX_CORRUPT:
                        self.stats.corrupt_packets += 1
                        self._corrupt.add(servo_id)
                    else:
                        self._corrupt.discard(servo_id)
                    if attempt < self.config.retries:
                        self.stats.retries += 1
                        self.settle()
                else:
                    self.stats.failed_reads += 1
        self.corrupt_ids = frozenset(i for i in self._corrupt if i not in got)
        for servo_id, (error, _) in got.items():
            if error & ALERT_BIT:
                self._raise_alert(servo_id)
        return got

    def _raise_alert(self, servo_id: int) -> None:
        try:
            status = self.read_register(servo_id, Reg.HARDWARE_ERROR_STATUS)
        except HardwareError:
            status = 0
        raise ServoAlert(servo_id, status)

    def read_state(self) -> ServoState:
        """One read of current/load, velocity and position (and, once configured with
        ``health_in_tick``, of voltage, temperature and hardware errors, kept for
        :meth:`read_health`); missing servos are read one by one; those still missing are
        marked invalid (values of the last tick)."""
        tick = self._tick
        got = self._read_block(tick if tick is not None else self._state)
        n = len(self.ids)
        prev = self._last_state
        pos = prev.position.copy() if prev else np.zeros(n, np.int64)
        vel = np.zeros(n, np.int64)
        eff = np.zeros(n, np.int64)
        valid = np.zeros(n, np.bool_)
        volt = np.full(n, np.nan)
        temp = np.full(n, np.nan)
        hw = np.zeros(n, np.int64)
        for k, (servo_id, table) in enumerate(zip(self.ids, self.tables, strict=True)):
            if servo_id not in got:
                continue
            data = got[servo_id][1]
            effort_reg = table[Reg.PRESENT_CURRENT if table.has(Reg.PRESENT_CURRENT)
                               else Reg.PRESENT_LOAD]
            eff[k] = effort_reg.from_bytes(data[0:2])
            vel[k] = table[Reg.PRESENT_VELOCITY].from_bytes(data[2:6])
            pos[k] = table[Reg.PRESENT_POSITION].from_bytes(data[6:10])
            valid[k] = True
            if tick is not None:  # the rest of TICK_BLOCK_SOURCES
                volt[k] = (data[10] | data[11] << 8) * VOLTAGE_UNIT_V
                temp[k] = data[12]
                hw[k] = data[13]
        state = ServoState(pos, vel, eff, valid)
        self._last_state = state
        if tick is not None:
            self._last_health = Health(volt, temp, hw)
        return state

    def read_health(self) -> Health:
        """Voltage, temperature and Hardware Error Status of every servo: those of the last
        :meth:`read_state` when the tick read carries them (no bus traffic), else Sync Reads
        of 144..146 and of 70."""
        if self._tick is not None and self._last_health is not None:
            return self._last_health
        n = len(self.ids)
        volt = np.full(n, np.nan)
        temp = np.full(n, np.nan)
        hw = np.zeros(n, np.int64)
        got = self._read_block(self._health)
        for k, servo_id in enumerate(self.ids):
            if servo_id in got:
                data = got[servo_id][1]
                volt[k] = (data[0] | data[1] << 8) * VOLTAGE_UNIT_V
                temp[k] = data[2]
        hw_got = self._read_block(self._hw_error)
        for k, servo_id in enumerate(self.ids):
            if servo_id in hw_got:
                hw[k] = hw_got[servo_id][1][0]
        return Health(volt, temp, hw)

    @property
    def health_in_tick(self) -> bool:
        """Whether :meth:`read_state` also brings voltage, temperature and hardware errors."""
        return self._tick is not None

    @property
    def tick_read(self) -> str:
        """How a tick reads the servos: ``"fast sync read"``, ``"fast bulk read"``, ``"sync
        read"``, ``"bulk read"`` (state and health), or ``"sync read (state only)"``."""
        t = self._tick
        if t is None:
            return "sync read (state only)"
        kind = "sync read" if t.same_address else "bulk read"
        return f"fast {kind}" if t.fast else kind

    def close(self) -> None:
        """Close the port."""
        try:
            self.port.closePort()
        except (OSError, AttributeError, PortDisconnected):
            pass
