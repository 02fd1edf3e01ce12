"""The mock rig's transport: virtual servos behind a pseudo-terminal, with bus timing.

:class:`MockRig` opens a pty pair (``os.openpty``, raw mode) and answers Protocol 2.0
instruction packets on the master side; any client, the stock ``dynamixel_sdk.PortHandler``
included, opens the slave by its path (:attr:`MockRig.port_path`) like a USB adapter.

Timing: each servo's Return Delay Time delays its status packet (factory 500 us); optional
wire-time emulation delays each reply by the time its bytes and the instruction's take on a
bus of the chosen baud rate (10 bits per byte); the servos answer only when the port's baud
rate equals their own (as on a real bus). Faults (:mod:`hardware.mock_rig.faults`) activate
after a number of received packets or on :meth:`MockRig.inject`.

With a plant (:mod:`hardware.mock_rig.plant`, e.g. ``sim.physics_rig.PhysicsPlant``) the
servos' present values come from it, advanced on the rig's clock (real time) before each
packet is answered and every 5 ms on a quiet bus. Other devices can share the bus
(``devices``: e.g. a :class:`~hardware.mock_rig.opencr.VirtualOpenCR`, the IMU board of a
legged robot, whose readings the plant may supply).
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import termios
import threading
import time
import tty
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from hardware import protocol as proto
from hardware.control_table import (
    BAUD_CODE_OF,
    BAUD_CODES,
    Reg,
    StatusError,
)
from hardware.mock_rig.dispatch import Device, Reply, answer
from hardware.mock_rig.faults import Fault, FaultKind, apply_to_servo
from hardware.mock_rig.plant import DriveConfig, Plant, PlantDrive
from hardware.mock_rig.servo import MockServoSpec, VirtualServo
from hardware.servo_map import ServoMap
from robopfnn.errors import ConfigError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MockRigConfig:
    """Behaviour of the rig.

    Attributes:
        baudrate: Baud rate the servos are set to [bit/s].
        wire_time: Emulate transmission time at ``baudrate`` (10 bits per byte).
        check_baud: Answer only when the port is opened at ``baudrate``.
        time_constant_s: First-order lag of the position response [s].
        reboot_time_s: How long a servo stays silent after a Reboot [s].
        seed: Seed of the rig's random generator (probabilistic CRC faults).
        faults: Faults to inject.
    """

    baudrate: int = 1_000_000
    wire_time: bool = False
    check_baud: bool = True
    time_constant_s: float = 0.03
    reboot_time_s: float = 0.05
    seed: int = 0
    faults: tuple[Fault, ...] = ()



@dataclass(order=True)
class _Outgoing:
    t: float
    data: bytes = field(compare=False)



class MockRig:
    """Virtual servos on a pseudo-terminal; serve in a thread (:meth:`start`) or in the
    foreground (:meth:`serve`).

    Example::

        with MockRig([MockServoSpec(1, "XM430-W350")]) as rig:
            port = PortHandler(rig.port_path)
    """

    def __init__(self, servos: Sequence[MockServoSpec], config: MockRigConfig | None = None,
                 plant: tuple[Plant, ServoMap] | None = None,
                 drive: DriveConfig | None = None, devices: Sequence[Device] = ()) -> None:
        self.config = config or MockRigConfig()
        if self.config.baudrate not in BAUD_CODE_OF:
            raise ConfigError(f"mock rig baud rate {self.config.baudrate} is not a Dynamixel rate")
        ids = [s.id for s in servos]
        if len(set(ids + [d.id for d in devices])) != len(ids) + len(devices):
            raise ConfigError(f"mock rig device ids repeat: {ids + [d.id for d in devices]}")
        for fault in self.config.faults:
            if fault.servo_id is not None and fault.servo_id not in ids:
                raise ConfigError(
                    f"fault {fault.kind.value} names servo {fault.servo_id}, which the rig does "
                    f"not have (its servos: {', '.join(map(str, sorted(ids)))})"
                )
        now = time.monotonic()
        code = BAUD_CODE_OF[self.config.baudrate]
        self._servos = [VirtualServo(s, code, self.config.time_constant_s, now) for s in servos]
        self._devices: list[Device] = [*self._servos, *devices]  # everything on the bus
        self._drive: PlantDrive | None = None
        if plant is not None:
            body, servo_map = plant
            by_id = {e.id: e for e in servo_map.servos}
            if sorted(by_id) != sorted(ids):
                raise ConfigError(f"mock rig servo ids {ids} are not those of the servo map "
                                  f"{list(by_id)}")
            self._drive = PlantDrive(body, self._servos, [by_id[i] for i in ids], now, drive)
        self._rng = np.random.default_rng(self.config.seed)
        self._pending = sorted(self.config.faults, key=lambda f: f.after)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._parser = proto.PacketParser()
        self._out: list[_Outgoing] = []
        self._bus_free = 0.0
        self._bps = self.config.baudrate  # the port's speed at the last packet [bit/s]
        self._last_activity = now
        self.packets_received = 0
        self.corrupt_received = 0
        self.disconnected = False
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port_path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._speed_to_bps = {getattr(termios, f"B{b}"): b for b in BAUD_CODES.values()
                              if hasattr(termios, f"B{b}")}

    @staticmethod
    def from_servo_map(servo_map: ServoMap, config: MockRigConfig | None = None,
                       q0: Sequence[float] | None = None, plant: Plant | None = None,
                       drive: DriveConfig | None = None, devices: Sequence[Device] = ()
                       ) -> MockRig:
        """A rig with one virtual servo per entry, at joint angles ``q0`` [rad] (default 0,
        or the nearest limit when 0 is outside the range); with a ``plant`` the servos move
        it and sit where its joints are (``q0`` is then the plant's business)."""
        if plant is not None:
            q0 = None
        specs = []
        for i, s in enumerate(servo_map.servos):
            q = float(np.clip(q0[i] if q0 is not None else 0.0, s.min_rad, s.max_rad))
            specs.append(MockServoSpec(s.id, s.model, float(s.to_ticks(q))))
        cfg = config or MockRigConfig(baudrate=servo_map.baudrate)
        return MockRig(specs, cfg, None if plant is None else (plant, servo_map), drive, devices)

    # -- lifecycle ----------------------------------------------------------------------
    def __enter__(self) -> MockRig:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Serve in a daemon thread."""
        if self._thread is None:
            self._thread = threading.Thread(target=self.serve, name="mock-rig", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Ask :meth:`serve` to return."""
        self._stop.set()
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass

    def close(self) -> None:
        """Stop serving and close the pty."""
        self.stop()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        for fd in (self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._close_master()

    def _close_master(self) -> None:
        if self._master >= 0:
            try:
                os.close(self._master)
            except OSError:
                pass
            self._master = -1

    # -- inspection and fault control (thread safe) ---------------------------------------
    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the rig still: inside, its servos and plant do not advance (to read a plant
        consistently from another thread)."""
        with self._lock:
            yield

    def register(self, servo_id: int, reg: Reg) -> int:
        """Present value of a register of a servo (for tests and tools)."""
        with self._lock:
            s = self._servo(servo_id)
            self._advance(time.monotonic(), [s])
            s._present()
            return s.get(reg)

    def position(self, servo_id: int) -> float:
        """Exact (unrounded) present position of a servo [ticks]."""
        with self._lock:
            s = self._servo(servo_id)
            self._advance(time.monotonic(), [s])
            return s.position

    def inject(self, fault: Fault) -> None:
        """Activate a fault now (ignores ``fault.after``)."""
        with self._lock:
            self._activate(fault)

    def _advance(self, now: float, servos: Sequence[Device] | None = None) -> None:
        """Bring ``servos`` (default all; with a plant always all, they move together) to
        ``now`` [s]."""
        if self._drive is not None:
            self._drive.advance(now, self._last_activity)
            return
        for s in self._devices if servos is None else servos:
            s.advance(now, self._last_activity)

    def _servo(self, servo_id: int) -> VirtualServo:
        for s in self._servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"mock rig has no servo {servo_id}")

    def _targets(self, fault: Fault) -> list[VirtualServo]:
        return list(self._servos) if fault.servo_id is None else [self._servo(fault.servo_id)]

    def _activate(self, fault: Fault) -> None:
        log.info("mock rig: fault %s on %s", fault.kind.value, fault.servo_id)
        if fault.kind is FaultKind.DISCONNECT:
            self.disconnected = True
            self._close_master()
            return
        for s in self._targets(fault):
            apply_to_servo(fault, s)

    def feed(self, data: bytes) -> list[bytes]:
        """Process instruction bytes synchronously and return the replies, in order, that the
        rig would send (no pty, no timing); for tools and benchmarks, not while serving."""
        self._receive(data, time.monotonic())
        with self._lock:
            out = [o.data for o in self._out]
            self._out.clear()
        return out

    # -- serving ----------------------------------------------------------------------------
    def serve(self) -> None:
        """Answer packets until :meth:`stop`."""
        idle_advance = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            wait = 0.01
            if self._out:
                wait = min(wait, self._out[0].t - now)
            fds = [self._wake_r] + ([self._master] if self._master >= 0 else [])
            # select sleeps ~50-100 us past its timeout; spin the last stretch for timing.
            ready = select.select(fds, [], [], max(wait - 2e-4, 0.0))[0]
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
            if self._master in ready:
                try:
                    data = os.read(self._master, 4096)
                except OSError:
                    data = b""
                if data:
                    self._receive(data, time.monotonic())
            self._flush_due()
            t = time.monotonic()
            if t - idle_advance > 0.005:  # keep time (Bus Watchdog) moving on a quiet bus
                idle_advance = t
                with self._lock:
                    self._advance(t)

    def _flush_due(self) -> None:
        while self._out:
            now = time.monotonic()
            head = self._out[0]
            if head.t > now:
                if head.t - now > 3e-4:
                    return
                while time.monotonic() < head.t:
                    pass
            self._out.pop(0)
            if self._master >= 0:
                try:
                    os.write(self._master, head.data)
                except OSError:
                    pass  # nobody reading: the bytes are lost, as on a real bus

    def _port_bps(self) -> int | None:
        try:
            speed = termios.tcgetattr(self._slave)[5]
        except (termios.error, OSError):
            return None
        return self._speed_to_bps.get(speed)

    def _receive(self, data: bytes, t: float) -> None:
        with self._lock:
            bps = self._port_bps() if self.config.check_baud else None
            # At another baud rate than its own a servo sees only noise; each servo has its
            # own (Baud Rate (8), which a write or a factory reset changes).
            listening = [s for s in self._devices if bps is None or s.baudrate == bps]
            if not listening:
                self._parser.clear()
                return
            self._bps = bps or self.config.baudrate
            for pkt in self._parser.feed(data):
                self.packets_received += 1
                while self._pending and self._pending[0].after <= self.packets_received:
                    self._activate(self._pending.pop(0))
                self._advance(t)
                self._last_activity = t
                if isinstance(pkt, proto.CorruptPacket):
                    self.corrupt_received += 1
                    s_ = next((s for s in listening if s.id == pkt.id), None)
                    if s_ is not None and not s_.silent:
                        self._schedule(t, len(pkt.raw), [Reply(s_, proto.status_packet(
                            s_.id, StatusError.CRC | s_.alert()))])
                    continue
                self._handle(pkt, t, listening)

    def _schedule(self, t: float, instr_len: int,
                  replies: Iterable[Reply]) -> None:
        byte_s = 10.0 / self._bps if self.config.wire_time else 0.0
        clock = max(t, self._bus_free) + instr_len * byte_s
        for servo, data, _ in replies:
            clock += servo.return_delay_s + servo.delay_s
            clock += len(data) * byte_s
            self._out.append(_Outgoing(clock, data))
        self._bus_free = clock
        self._out.sort()

    def _corrupts(self, servo: Device) -> bool:
        """Whether ``servo``'s next reply arrives with a bad CRC (its CRC fault)."""
        return servo.crc_probability > 0 and bool(self._rng.random() < servo.crc_probability)

    def _handle(self, pkt: proto.Packet, t: float, listening: list[Device]) -> None:
        size = len(proto.build_packet(pkt.id, pkt.instruction, pkt.params))
        online = [s for s in listening if t >= s.offline_until]
        replies = answer(pkt, online, t, self.config.reboot_time_s, self._corrupts)
        self._schedule(t, size, replies)


def with_faults(config: MockRigConfig, faults: Iterable[Fault]) -> MockRigConfig:
    """``config`` with ``faults`` added."""
    return replace(config, faults=config.faults + tuple(faults))
