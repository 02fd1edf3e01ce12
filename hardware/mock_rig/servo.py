"""The firmware model of one virtual X-series servo: its control table, its motion, and what
each instruction does to it.

Semantics of the real firmware that the bridge depends on:

- EEPROM registers are locked while Torque Enable is 1 (Access Error);
- Goal Position outside Min/Max Position Limit is refused (Data Limit Error);
- the Bus Watchdog stops a servo whose bus went quiet for longer than its setting, sets the
  register to -1 and makes goal registers refuse writes (Data Range Error) until cleared;
- a hardware error whose bit is in Shutdown turns torque off and sets the Alert bit (0x80) of
  every status packet until a Reboot;
- Reboot resets RAM to factory values;
- the servo listens and answers at its own Baud Rate (8): a write of the register or a
  Factory Reset (back to 57600 unless option 0x02) changes it, after the status packet;
- Indirect Data bytes read and write the addresses their Indirect Address entries hold
  (entries settable with torque off, as the SDK's indirect_address example does);
- Clear (multi-turn) wraps Present Position into 0..4095, refused while moving;
- the memory is the model's whole control table (662 bytes on the XL430/XM430).

Motion: in Position Control Mode the present position follows the goal as a first-order lag
with time constant ``time_constant_s``, its speed capped at Profile Velocity (or Velocity Limit
when the profile is 0) and, when Profile Acceleration is set, its change of speed capped at
that acceleration (velocity-based profile). Present Current (Load on the XL430) is an
indicative value proportional to speed, not a motor model. A servo *driven* by a plant
(:mod:`hardware.mock_rig.plant`) does not move on its own: the plant sets its position,
velocity and torque, from which Present Current, Load and PWM follow.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from hardware.control_table import (
    BAUD_CODES,
    BUS_WATCHDOG_UNIT_S,
    FACTORY_BAUD_CODE,
    MAX_TICK,
    RETURN_DELAY_UNIT_S,
    RPM2_PER_ACCELERATION_UNIT,
    RPM_PER_VELOCITY_UNIT,
    SERVO_MODELS,
    TICKS_PER_REV,
    Area,
    ControlTable,
    HardwareErrorBit,
    OperatingMode,
    Reg,
    Register,
    StatusError,
    table_for,
)

log = logging.getLogger(__name__)

_TICKS_PER_S_PER_VEL_UNIT = RPM_PER_VELOCITY_UNIT * TICKS_PER_REV / 60.0
_TICKS_PER_S2_PER_ACCEL_UNIT = RPM2_PER_ACCELERATION_UNIT * TICKS_PER_REV / 3600.0
_MAX_SUBSTEPS = 2000  # beyond 2 s without a look the response has settled: use the exact lag
_GOAL_REGS = (Reg.GOAL_PWM, Reg.GOAL_CURRENT, Reg.GOAL_VELOCITY, Reg.GOAL_POSITION)


@dataclass(frozen=True)
class MockServoSpec:
    """One virtual servo.

    Attributes:
        id: Dynamixel ID.
        model: Model name (a key of the control tables).
        position: Initial present position [ticks].
        firmware: Firmware Version (6) to report.
        fast_read: Answer Fast Sync/Bulk Read; False stands for a firmware without them,
            which ignores those instructions.
    """

    id: int
    model: str
    position: float = 2048.0
    firmware: int = 52
    fast_read: bool = True



class VirtualServo:
    """The control table and motion of one emulated servo (not thread safe; the rig locks)."""

    def __init__(self, spec: MockServoSpec, baud_code: int, time_constant_s: float,
                 now: float) -> None:
        self.spec = spec
        self.table: ControlTable = table_for(spec.model)
        # (address, end, signed) per register: the hot path of every reply
        self._layout = {r.reg: (r.address, r.address + r.size, r.signed)
                        for r in self.table.registers.values()}
        self.mem = bytearray(self.table.size)
        # Every register and indirect entry, and which one covers each byte address.
        self._cells: list[Register] = list(self.table.registers.values())
        for run in self.table.indirect:
            self._cells += run.registers()
        self._cell_at: list[Register | None] = [None] * self.table.size
        for r in self._cells:
            for a in range(r.address, r.address + r.size):
                self._cell_at[a] = r
        self._indirect_addr_of = {
            run.data + k: run.address + 2 * k for run in self.table.indirect
            for k in range(run.count)}
        self.position = float(spec.position)  # [ticks]
        self.velocity = 0.0  # [ticks/s]
        self.tau = time_constant_s
        self.temperature = 30.0  # [degC]
        self.voltage = SERVO_MODELS[spec.model].nominal_voltage_v  # [V]
        self.injected_error = 0
        self.silent = False
        self.crc_probability = 0.0
        self.delay_s = 0.0
        self.offline_until = 0.0
        self.watchdog_fired = False
        self.driven = False  # position, velocity and torque come from a plant
        self.torque_fraction = 0.0  # actuator torque / stall torque, when driven
        self.stall_current_a = 1.0  # current at stall torque [A], when driven
        self.t = now
        self._registered: tuple[int, bytes] | None = None
        self._factory(baud_code, keep_id=False)
        self._set(Reg.ID, spec.id)

    # -- memory ------------------------------------------------------------------------
    def _reg_default(self, r: Register) -> int:
        if r.reg is Reg.MODEL_NUMBER:
            return self.table.model_number
        if r.reg is Reg.FIRMWARE_VERSION:
            return self.spec.firmware
        return r.initial or 0

    def _factory(self, baud_code: int, keep_id: bool) -> None:
        sid = self.get(Reg.ID) if keep_id else 1
        for r in self._cells:
            self._poke(r, self._reg_default(r))
        self._set(Reg.ID, sid)
        self._set(Reg.BAUD_RATE, baud_code)
        self._reset_ram()

    def _reset_ram(self) -> None:
        for r in self._cells:
            if r.area is Area.RAM:
                self._poke(r, self._reg_default(r))
        self._set(Reg.GOAL_POSITION, round(self.position))
        self.watchdog_fired = False
        self._registered = None

    def get(self, reg: Reg) -> int:
        """Value of a register (signed where the register is)."""
        try:
            address, end, signed = self._layout[reg]
        except KeyError:
            self.table[reg]  # raises the ConfigError naming the model
            raise
        return int.from_bytes(self.mem[address:end], "little", signed=signed)

    def _set(self, reg: Reg, value: int) -> None:
        address, end, signed = self._layout[reg]
        self.mem[address:end] = int(value).to_bytes(end - address, "little", signed=signed)

    def _poke(self, r: Register, value: int) -> None:
        """Store ``value`` in the bytes of ``r`` (any cell, indirect entries included)."""
        self.mem[r.address : r.address + r.size] = r.to_bytes(value)

    def _target(self, data_address: int) -> int:
        """The address Indirect Data at ``data_address`` stands for."""
        a = self._indirect_addr_of[data_address]
        return self.mem[a] | self.mem[a + 1] << 8

    @property
    def baudrate(self) -> int:
        """The speed this servo listens and answers at [bit/s] (Baud Rate (8))."""
        return BAUD_CODES[self.get(Reg.BAUD_RATE)]

    @property
    def id(self) -> int:
        """Present ID (7)."""
        return self.get(Reg.ID)

    @property
    def torque(self) -> bool:
        """Torque Enable (64)."""
        return self.get(Reg.TORQUE_ENABLE) == 1

    @property
    def hardware_error(self) -> int:
        """Hardware Error Status (70)."""
        return self.get(Reg.HARDWARE_ERROR_STATUS)

    def alert(self) -> int:
        """0x80 when the servo has a hardware error, else 0 (OR-ed into status errors)."""
        return 0x80 if self.hardware_error else 0

    # -- what the bus asks of any device (hardware.mock_rig.dispatch.Device) ---------------
    def ping_data(self) -> bytes:
        """Ping's status parameters: Model Number (0, 2 bytes) and Firmware Version (6)."""
        return bytes(self.mem[0:2] + self.mem[6:7])

    @property
    def status_return_level(self) -> int:
        """Status Return Level (68)."""
        return self.get(Reg.STATUS_RETURN_LEVEL)

    @property
    def return_delay_s(self) -> float:
        """Return Delay Time (9) [s]."""
        return self.get(Reg.RETURN_DELAY_TIME) * RETURN_DELAY_UNIT_S

    @property
    def fast_read(self) -> bool:
        """Whether the firmware answers Fast Sync/Bulk Read."""
        return self.spec.fast_read

    def supports(self, instruction: int) -> bool:
        """Every Protocol 2.0 instruction is in the X-series firmware."""
        return True

    # -- time evolution -----------------------------------------------------------------
    @property
    def position_mode(self) -> bool:
        """Operating Mode (11) is one that follows Goal Position."""
        return self.get(Reg.OPERATING_MODE) in (
            OperatingMode.POSITION, OperatingMode.EXTENDED_POSITION,
            OperatingMode.CURRENT_BASED_POSITION)

    def max_speed(self) -> float:
        """Speed cap of the position response [ticks/s]: Profile Velocity, or Velocity
        Limit where the profile is 0."""
        prof = self.get(Reg.PROFILE_VELOCITY)
        units = prof if prof > 0 else self.get(Reg.VELOCITY_LIMIT)
        return max(units, 1) * _TICKS_PER_S_PER_VEL_UNIT

    def _move(self, dt: float) -> None:
        """Advance the first-order, speed-capped response by ``dt`` [s] (exact solution)."""
        if dt <= 0 or self.driven:
            return
        if not self.torque or not self.position_mode:
            self.velocity = 0.0
            return
        goal = float(self.get(Reg.GOAL_POSITION))
        vmax = self.max_speed()
        accel = self.get(Reg.PROFILE_ACCELERATION) * _TICKS_PER_S2_PER_ACCEL_UNIT
        if accel > 0 and dt * 1e3 <= _MAX_SUBSTEPS:
            self._move_accel_limited(goal, vmax, accel, dt)
            return
        e = goal - self.position
        band = vmax * self.tau
        if abs(e) > band:
            t_sat = (abs(e) - band) / vmax
            if dt <= t_sat:
                self.position += math.copysign(vmax * dt, e)
                self.velocity = math.copysign(vmax, e)
                return
            self.position = goal - math.copysign(band, e)
            dt -= t_sat
            e = math.copysign(band, e)
        e_new = e * math.exp(-dt / self.tau)
        self.position = goal - e_new
        self.velocity = e_new / self.tau

    def _move_accel_limited(self, goal: float, vmax: float, accel: float, dt: float) -> None:
        """As :meth:`_move`, the velocity also limited to change by at most ``accel``
        [ticks/s^2] (Profile Acceleration) and to what can still brake before the goal,
        integrated in 1 ms steps."""
        steps = max(1, math.ceil(dt * 1e3))
        h = dt / steps
        dv = accel * h
        x, v = self.position, self.velocity
        for _ in range(steps):
            e = goal - x
            # Brake in time (as a trapezoidal profile does): no faster than sqrt(2 a |e|).
            v_des = math.copysign(min(vmax, abs(e) / self.tau, math.sqrt(2 * accel * abs(e))), e)
            v += max(-dv, min(dv, v_des - v))
            x += v * h
        self.position, self.velocity = x, v

    def advance(self, now: float, last_bus_activity: float) -> None:
        """Bring the servo to time ``now`` [s]; fire the Bus Watchdog if the bus was quiet."""
        wd = self.get(Reg.BUS_WATCHDOG)
        if self.torque and wd > 0 and not self.watchdog_fired:
            t_fire = last_bus_activity + wd * BUS_WATCHDOG_UNIT_S
            if t_fire < now:
                self._move(t_fire - self.t)
                self.t = max(self.t, t_fire)
                # Stop at once (the e-manual: profiles are applied as 0) and hold there.
                self._set(Reg.GOAL_POSITION, round(self.position))
                self.position = float(round(self.position))
                self.velocity = 0.0
                self._set(Reg.BUS_WATCHDOG, -1)
                self.watchdog_fired = True
                log.info("mock servo %d: bus watchdog fired", self.id)
        self._move(now - self.t)
        self.t = now
        self._update_errors()

    def _update_errors(self) -> None:
        err = self.hardware_error | self.injected_error
        if self.temperature > self.get(Reg.TEMPERATURE_LIMIT):
            err |= HardwareErrorBit.OVERHEATING
        v10 = round(self.voltage * 10)
        if not self.get(Reg.MIN_VOLTAGE_LIMIT) <= v10 <= self.get(Reg.MAX_VOLTAGE_LIMIT):
            err |= HardwareErrorBit.INPUT_VOLTAGE
        if err != self.hardware_error:
            self._set(Reg.HARDWARE_ERROR_STATUS, err)
        if err & self.get(Reg.SHUTDOWN) and self.torque:
            self._set(Reg.TORQUE_ENABLE, 0)
            self.velocity = 0.0
            log.info("mock servo %d: shutdown, hardware error 0x%02X", self.id, err)

    def _present(self) -> None:
        """Write the live state into the present-value registers."""
        pos = round(self.position)
        vel_units = round(self.velocity / _TICKS_PER_S_PER_VEL_UNIT)
        self._set(Reg.PRESENT_POSITION, pos)
        self._set(Reg.PRESENT_VELOCITY, vel_units)
        self._set(Reg.POSITION_TRAJECTORY, self.get(Reg.GOAL_POSITION))
        self._set(Reg.VELOCITY_TRAJECTORY, vel_units)
        if self.driven:
            frac = abs(self.torque_fraction)
            sign = 1 if self.torque_fraction >= 0 else -1
            amps = self.stall_current_a * frac
            load = min(frac, 1.0)
        else:
            frac = min(abs(self.velocity) / self.max_speed(), 1.0) if self.torque else 0.0
            sign = 1 if self.velocity >= 0 else -1
            amps = (0.05 + 0.45 * frac) if self.torque else 0.0
            load = 0.4 * frac
        if self.table.has(Reg.PRESENT_CURRENT):
            unit = self.table.current_unit_a or 1.0
            self._set(Reg.PRESENT_CURRENT, sign * round(amps / unit))
        else:
            self._set(Reg.PRESENT_LOAD, sign * round(1000 * load))
        frac = min(frac, 1.0)
        self._set(Reg.PRESENT_INPUT_VOLTAGE, round(self.voltage * 10))
        self._set(Reg.PRESENT_TEMPERATURE, round(self.temperature))
        self._set(Reg.MOVING, 1 if abs(vel_units) > self.get(Reg.MOVING_THRESHOLD) else 0)
        self._set(Reg.REALTIME_TICK, int(self.t * 1000) % 32768)
        self._set(Reg.PRESENT_PWM, sign * round(885 * frac))

    # -- instructions ---------------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """Read instruction: (error, data); Indirect Data bytes read what they point at."""
        end = address + length
        if address < 0 or length <= 0 or end > self.table.size:
            return StatusError.ACCESS | self.alert(), b""
        self._present()
        data = bytearray(self.mem[address:end])
        for a in self._indirect_in(address, end):
            data[a - address] = self.mem[self._target(a)]
        return self.alert(), bytes(data)

    def _indirect_in(self, address: int, end: int) -> list[int]:
        """Indirect Data addresses in ``[address, end)``."""
        return [run.data + k for run in self.table.indirect
                if run.data < end and address < run.data + run.count
                for k in range(max(0, address - run.data), min(run.count, end - run.data))]

    def write(self, address: int, data: bytes, now: float) -> int:
        """Write instruction; returns the status error byte.

        Every register touched must be written whole; values are checked before any is
        stored. Bytes written to Indirect Data go to the addresses their Indirect Address
        entries hold (each run of consecutive addresses as one write).
        """
        end = address + len(data)
        if address < 0 or end > self.table.size or not data:
            return StatusError.ACCESS | self.alert()
        touched: list[Register] = []
        for a in range(address, end):
            r = self._cell_at[a]
            if r is not None and (not touched or touched[-1] is not r):
                touched.append(r)
        if not touched:
            return StatusError.ACCESS | self.alert()
        values: list[tuple[Register, int]] = []
        redirected: list[tuple[int, int]] = []  # (target address, byte)
        for r in touched:
            if not r.writable:
                return StatusError.ACCESS | self.alert()
            if r.address < address or r.address + r.size > end:
                return StatusError.DATA_LENGTH | self.alert()
            chunk = data[r.address - address : r.address - address + r.size]
            if r.reg is Reg.INDIRECT_DATA:
                redirected.append((self._target(r.address), chunk[0]))
                continue
            v = r.from_bytes(chunk)
            locked = r.area is Area.EEPROM or r.reg is Reg.INDIRECT_ADDRESS
            if locked and self.torque:
                return StatusError.ACCESS | self.alert()  # ROM lock while torque is on
            err = self._check_value(r, v)
            if err:
                return err | self.alert()
            values.append((r, v))
        for r, v in values:
            self._apply(r, v, now)
        error = 0
        for start, chunk in _runs(redirected):
            error = error or (self.write(start, chunk, now) & 0x7F)
        return error | self.alert()

    def _check_value(self, r: Register, v: int) -> int:
        reg = r.reg
        if reg is Reg.INDIRECT_ADDRESS:
            # Anything from Torque Enable up, but not Indirect Data itself (no chains).
            ok = 64 <= v < self.table.size and v not in self._indirect_addr_of
            return 0 if ok else StatusError.DATA_RANGE
        if reg in _GOAL_REGS and self.watchdog_fired:
            return StatusError.DATA_RANGE
        if reg is Reg.GOAL_POSITION and self.get(Reg.OPERATING_MODE) == OperatingMode.POSITION:
            if not self.get(Reg.MIN_POSITION_LIMIT) <= v <= self.get(Reg.MAX_POSITION_LIMIT):
                return StatusError.DATA_LIMIT
        ranges: dict[Reg, tuple[int, int]] = {
            Reg.TORQUE_ENABLE: (0, 1), Reg.LED: (0, 1), Reg.STATUS_RETURN_LEVEL: (0, 2),
            Reg.RETURN_DELAY_TIME: (0, 254), Reg.ID: (0, 252), Reg.BUS_WATCHDOG: (0, 127),
            Reg.MAX_POSITION_LIMIT: (0, MAX_TICK), Reg.MIN_POSITION_LIMIT: (0, MAX_TICK),
            Reg.PROFILE_VELOCITY: (0, 32767), Reg.PROFILE_ACCELERATION: (0, 32767),
            Reg.TEMPERATURE_LIMIT: (0, 100),
        }
        if reg in ranges and not ranges[reg][0] <= v <= ranges[reg][1]:
            return StatusError.DATA_RANGE
        if reg is Reg.OPERATING_MODE and v not in {int(m) for m in self.table.operating_modes}:
            return StatusError.DATA_RANGE
        if reg is Reg.BAUD_RATE and v not in self.table.baud_codes:
            return StatusError.DATA_RANGE
        return 0

    def _apply(self, r: Register, v: int, now: float) -> None:
        if r.reg is Reg.TORQUE_ENABLE:
            if v == 1 and self.hardware_error & self.get(Reg.SHUTDOWN):
                return  # only a reboot re-enables torque after a shutdown
            if v == 1 and not self.torque:
                self._set(Reg.GOAL_POSITION, round(self.position))  # hold where it is
        if r.reg is Reg.BUS_WATCHDOG and v == 0:
            self.watchdog_fired = False
        self._poke(r, v)

    def reg_write(self, address: int, data: bytes) -> int:
        """Reg Write: store a write for the next Action."""
        self._registered = (address, data)
        self._set(Reg.REGISTERED_INSTRUCTION, 1)
        return self.alert()

    def action(self, now: float) -> None:
        """Action: execute the registered write, if any."""
        if self._registered is not None:
            address, data = self._registered
            self._registered = None
            self._set(Reg.REGISTERED_INSTRUCTION, 0)
            self.write(address, data, now)

    def reboot(self, now: float, reboot_time_s: float) -> None:
        """Reboot: RAM to factory values, hardware errors cleared, silent for a while."""
        self.injected_error = 0
        self._set(Reg.HARDWARE_ERROR_STATUS, 0)
        self._reset_ram()
        self.velocity = 0.0
        self.offline_until = now + reboot_time_s

    def factory_reset(self, option: int) -> None:
        """Factory Reset (0xFF all, 0x01 all but ID, 0x02 all but ID and baud): the baud rate
        returns to 57600 unless kept, so the servo answers at that speed from then on."""
        baud = self.get(Reg.BAUD_RATE) if option == 0x02 else FACTORY_BAUD_CODE
        self._factory(baud, keep_id=option in (0x01, 0x02))

    def clear_multi_turn(self) -> int:
        """Clear (0x10, option 0x01): Present Position back into one turn, 0..4095, keeping
        the angle within the turn; Goal Position moves by the same whole turns, so the servo
        stays where it is. Result Fail while the servo moves (e-manual, Protocol 2.0: Clear),
        judged by the live Moving flag (Present Velocity against Moving Threshold now, not
        as it was at the last read)."""
        self._present()
        if self.get(Reg.MOVING) or abs(self.velocity) > 0.5 * _TICKS_PER_S_PER_VEL_UNIT:
            return StatusError.RESULT_FAIL | self.alert()
        turns = math.floor(round(self.position) / TICKS_PER_REV)
        shift = turns * TICKS_PER_REV
        self.position -= shift
        self._set(Reg.GOAL_POSITION, self.get(Reg.GOAL_POSITION) - shift)
        self._present()
        return self.alert()


def _runs(pairs: list[tuple[int, int]]) -> list[tuple[int, bytes]]:
    """(address, byte) pairs -> (start, bytes) runs of consecutive addresses, in order."""
    out: list[tuple[int, bytearray]] = []
    for a, b in pairs:
        if out and out[-1][0] + len(out[-1][1]) == a:
            out[-1][1].append(b)
        else:
            out.append((a, bytearray([b])))
    return [(a, bytes(b)) for a, b in out]

