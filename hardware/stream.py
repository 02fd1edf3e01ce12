"""The streaming loop: joint targets from any source to the servos at a fixed rate, safely.

Per tick (default 100 Hz): one sync read of the servos' state, the target source called with
the measured joint angles and velocities, the target passed through
:func:`hardware.safety.safe_target` (joint limits, maximum step per tick), one sync write of
goal positions, one log line. Every ``health_every`` ticks voltage, temperature and Hardware
Error Status are read too. A servo that misses a tick (after the bus's fallback reads) is
reported to the source at its last measured angle with zero velocity, and flagged in the log.
When the bus's tick read carries the health registers (see :mod:`hardware.bus`), they are
checked every tick at no cost on the wire.

Ways out, all ending with torque off (retried) and the log closed with a final line naming
the reason: the source returns None (done), ``max_ticks``, SIGINT/SIGTERM, the software
watchdog (a tick that takes longer than ``watchdog_s``, e.g. a hung source: a thread turns
torque off at once), over-temperature or a supply outside the voltage limits (checked with a
margin before the servo's own shutdown), a hardware alert, a servo missing for more than
``max_missed_ticks`` consecutive ticks (a checksum error when its replies arrived but
corrupted), a lost port, or an exception (re-raised after the cleanup). The servos' Bus
Watchdog (configured by :meth:`hardware.bus.Bus.configure`) stops them if the process dies
without any of this.
"""

from __future__ import annotations

import enum
import logging
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import numpy.typing as npt

from hardware.bus import (
    CRC_CHECKLIST,
    Bus,
    ServoAlert,
    ServoChecksumError,
    ServoLimits,
    ServoNotResponding,
)
from hardware.calibration import Calibration
from hardware.log import StreamLogWriter
from hardware.port import PortDisconnected
from hardware.safety import SafetyLimits, safe_target
from robopfnn.errors import ConfigError, HardwareError

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
SignalHandler = Callable[[int, FrameType | None], object] | int | signal.Handlers | None
"""What ``signal.signal`` takes and returns."""
TargetSource = Callable[[FloatArray, FloatArray], "FloatArray | None"]
"""``(q_meas (n,) [rad], dq_meas (n,) [rad/s]) -> q_target (n,) [rad] | None`` (None: stop)."""


class StopReason(enum.Enum):
    """Why a stream ended."""

    DONE = "done"
    MAX_TICKS = "max_ticks"
    SIGNAL = "signal"
    WATCHDOG = "watchdog"
    OVER_TEMPERATURE = "over_temperature"
    VOLTAGE = "voltage"
    HARDWARE_ALERT = "hardware_alert"
    NOT_RESPONDING = "not_responding"
    CHECKSUM = "checksum_error"
    DISCONNECTED = "disconnected"
    ERROR = "error"

    @property
    def ok(self) -> bool:
        """True for the planned ways out (done, max_ticks)."""
        return self in (StopReason.DONE, StopReason.MAX_TICKS)


@dataclass(frozen=True)
class StreamConfig:
    """Streaming setup.

    Attributes:
        rate_hz: Control rate [Hz]; 0 runs as fast as the bus allows.
        max_step_rad: Largest change of a joint command per tick [rad].
        max_ticks: Stop after this many ticks (None: until the source returns None).
        max_missed_ticks: Stop when a servo misses more consecutive ticks than this.
        health_every: Read voltage/temperature/hardware errors every this many ticks.
        temperature_margin_c: Stop this far below a servo's Temperature Limit [degC].
        voltage_margin_v: Stop this far inside a servo's voltage limits [V].
        watchdog_s: Software watchdog: a tick longer than this turns torque off [s].
        torque_off_retries: Extra attempts per servo to turn torque off at the end.
        handle_signals: Catch SIGINT/SIGTERM (main thread only) to stop cleanly.
        predict_delay: Give the source the measured angles predicted forward to when its
            target reaches the servos, ``q + dq * delay``, with ``delay`` the mean time from
            a tick's start to the end of its goal write over the ticks so far: a controller
            made in simulation, where the target applies at the instant of the measurement,
            then sees the state its target acts on (the read, the source's step and the write
            take 2-4 ms on a 25 Hz arm deploy).
    """

    rate_hz: float = 100.0
    max_step_rad: float = 0.05
    max_ticks: int | None = None
    max_missed_ticks: int = 3
    health_every: int = 10
    temperature_margin_c: float = 5.0
    voltage_margin_v: float = 0.3
    watchdog_s: float = 0.5
    torque_off_retries: int = 3
    handle_signals: bool = True
    predict_delay: bool = False

    def __post_init__(self) -> None:
        if self.rate_hz < 0 or not np.isfinite(self.rate_hz):
            raise ConfigError(f"rate_hz must be >= 0, got {self.rate_hz}")
        if not self.max_step_rad > 0:
            raise ConfigError(f"max_step_rad must be > 0, got {self.max_step_rad}")
        if self.health_every < 1 or self.max_missed_ticks < 0:
            raise ConfigError("health_every must be >= 1 and max_missed_ticks >= 0")
        if self.watchdog_s <= 0:
            raise ConfigError("watchdog_s must be > 0")


@dataclass(frozen=True)
class StreamResult:
    """What happened.

    Attributes:
        reason: Why the stream ended.
        message: Details (which servo, which limit).
        ticks: Ticks completed.
        duration_s: Wall time of the loop [s].
        period_mean_s: Mean time between tick starts [s].
        period_std_s: Standard deviation of that time (jitter) [s].
        late_max_ms: Largest delay of a tick start past its schedule [ms].
        overruns: Ticks that took longer than the period.
        missed: Servo readings missing after fallback reads (sum over ticks and servos).
        torque_off_failed: IDs whose torque could not be confirmed off at the end.
        log_path: The log file.
        clamped_to_limits: Joint targets (summed over ticks and joints) the source asked
            beyond the joint limits, clamped to them.
        step_limited: Joint targets that moved more than ``max_step`` from the previous
            command in one tick and were held to it.
    """

    reason: StopReason
    message: str
    ticks: int
    duration_s: float
    period_mean_s: float
    period_std_s: float
    late_max_ms: float
    overruns: int
    missed: int
    torque_off_failed: tuple[int, ...]
    log_path: Path
    clamped_to_limits: int = 0
    step_limited: int = 0

    def summary(self) -> dict[str, Any]:
        """JSON-friendly form."""
        d = asdict(self)
        d["reason"] = self.reason.value
        d["log_path"] = str(self.log_path)
        d["torque_off_failed"] = list(self.torque_off_failed)
        return d


class OverTemperature(HardwareError):
    """A servo is within the margin of its Temperature Limit."""


class SupplyVoltageError(HardwareError):
    """A servo's supply is outside its voltage limits less the margin."""


class _Stop(Exception):
    def __init__(self, reason: StopReason, message: str) -> None:
        super().__init__(message)
        self.reason = reason
        self.message = message


_REASONS: tuple[tuple[type[BaseException], StopReason], ...] = (
    (ServoAlert, StopReason.HARDWARE_ALERT),
    (ServoNotResponding, StopReason.NOT_RESPONDING),
    (ServoChecksumError, StopReason.CHECKSUM),
    (PortDisconnected, StopReason.DISCONNECTED),
    (OverTemperature, StopReason.OVER_TEMPERATURE),
    (SupplyVoltageError, StopReason.VOLTAGE),
)
"""Exception -> stop reason, most specific first; other errors are StopReason.ERROR."""


class _Watchdog:
    """Turns torque off from a thread if the loop stops beating for ``timeout_s``."""

    def __init__(self, bus: Bus, timeout_s: float) -> None:
        self.bus = bus
        self.timeout_s = timeout_s
        self.beat = time.monotonic()
        self.fired = False
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="stream-watchdog", daemon=True)

    def start(self) -> None:
        self.beat = time.monotonic()
        self._thread.start()

    def stop(self) -> None:
        self._done.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def _run(self) -> None:
        while not self._done.wait(self.timeout_s / 5):
            if time.monotonic() - self.beat > self.timeout_s:
                self.fired = True
                log.error("software watchdog: no tick for %.3f s, torque off", self.timeout_s)
                try:
                    self.bus.set_torque(False)
                except HardwareError as exc:
                    log.error("software watchdog: torque off failed: %s", exc)
                return


@dataclass
class _Loop:
    """Mutable bookkeeping of one run."""

    n: int
    ticks: int = 0
    t0: float = 0.0
    next_t: float = 0.0
    late_max: float = 0.0
    overruns: int = 0
    missed: int = 0
    clamped: int = 0
    stepped: int = 0
    starts: list[float] = field(default_factory=list)
    delay_s: float = 0.0  # mean tick start -> goal write end [s]
    q_prev: FloatArray = field(default_factory=lambda: np.zeros(0))
    miss_run: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))

    def __post_init__(self) -> None:
        self.miss_run = np.zeros(self.n, np.int64)


class Streamer:
    """Streams targets into one bus.

    Args:
        bus: A configured bus (see :meth:`hardware.bus.Bus.configure`).
        config: Loop settings.
        log_path: Where the per-tick log goes.
        limits: The servos' temperature/voltage limits (from ``Bus.configure``); None
            skips the temperature and voltage checks (hardware errors are still checked).
        meta: Extra metadata for the log header.
    """

    def __init__(self, bus: Bus, config: StreamConfig, log_path: str | Path,
                 limits: ServoLimits | None = None, meta: dict[str, Any] | None = None) -> None:
        self.bus = bus
        self.config = config
        self.log_path = Path(log_path)
        self.limits = limits
        self.meta = meta or {}
        self.cal = Calibration(bus.servo_map)
        n = len(bus.ids)
        self.safety = SafetyLimits(self.cal.lower, self.cal.upper,
                                   np.full(n, config.max_step_rad))
        self._signal: int | None = None

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self._signal = signum

    def run(self, source: TargetSource) -> StreamResult:
        """Stream until a way out; returns what happened (exceptions of the source are
        re-raised after torque off)."""
        cfg = self.config
        old_handlers: dict[signal.Signals, SignalHandler] = {}
        if cfg.handle_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                old_handlers[sig] = signal.signal(sig, self._on_signal)
        writer = StreamLogWriter(self.log_path, list(self.bus.servo_map.joint_names), {
            "robot": self.bus.servo_map.robot, "ids": list(self.bus.ids),
            "port": self.bus.port.getPortName(), "baudrate": self.bus.port.getBaudRate(),
            "stream_config": asdict(cfg), **self.meta,
        })
        watchdog = _Watchdog(self.bus, cfg.watchdog_s)
        loop = _Loop(n=len(self.bus.ids))
        reason, message = StopReason.ERROR, ""
        error: BaseException | None = None
        try:
            self._start(loop)
            watchdog.start()
            loop.t0 = loop.next_t = time.monotonic()
            while True:
                self._tick(source, loop, writer, watchdog)
        except _Stop as stop:
            reason, message = stop.reason, stop.message
        except BaseException as exc:
            reason = next((r for kind, r in _REASONS if isinstance(exc, kind)), StopReason.ERROR)
            message = str(exc)
            if not isinstance(exc, HardwareError):
                error, message = exc, f"{type(exc).__name__}: {exc}"
        finally:
            watchdog.stop()
            result = self._finish(loop, reason, message, writer, old_handlers)
        if error is not None:
            raise error
        return result

    def _start(self, loop: _Loop) -> None:
        """Read where the servos are, hold there, torque on."""
        state = self.bus.read_state()
        if not state.valid.all():
            bad = [i for i, v in zip(self.bus.ids, state.valid, strict=True) if not v]
            raise ServoNotResponding(bad, f"servo(s) {bad} did not answer before the start")
        loop.q_prev = self.cal.to_rad(state.position)
        self.bus.write_goals(state.position)
        failed = self.bus.set_torque(True)
        if failed:
            raise ServoNotResponding(failed, f"servo(s) {failed} did not accept torque on")

    def _tick(self, source: TargetSource, loop: _Loop, writer: StreamLogWriter,
              watchdog: _Watchdog) -> None:
        """One control tick: wait for its slot, read, ask the source, clamp, write, log."""
        cfg = self.config
        if self._signal is not None:
            raise _Stop(StopReason.SIGNAL, f"signal {signal.Signals(self._signal).name}")
        if cfg.max_ticks is not None and loop.ticks >= cfg.max_ticks:
            raise _Stop(StopReason.MAX_TICKS, f"{loop.ticks} ticks")
        period = 1.0 / cfg.rate_hz if cfg.rate_hz > 0 else 0.0
        now = time.monotonic()
        if period and now < loop.next_t:
            time.sleep(loop.next_t - now)
        t_start = time.monotonic()
        late = max(0.0, t_start - loop.next_t) if period else 0.0
        loop.late_max = max(loop.late_max, late)
        loop.starts.append(t_start)

        state = self.bus.read_state()
        if loop.ticks % cfg.health_every == 0 or self.bus.health_in_tick:
            self._check_health()
        t_read = time.monotonic()
        loop.miss_run = np.where(state.valid, 0, loop.miss_run + 1)
        loop.missed += int((~state.valid).sum())
        if (loop.miss_run > cfg.max_missed_ticks).any():
            bad = [i for i, m in zip(self.bus.ids, loop.miss_run, strict=True)
                   if m > cfg.max_missed_ticks]
            if set(bad) <= self.bus.corrupt_ids:  # they answer, but corrupted
                raise ServoChecksumError(
                    bad, f"servo(s) {bad} answered with corrupted packets (checksum/CRC "
                         f"mismatch) for more than {cfg.max_missed_ticks} ticks in a row: "
                         f"{CRC_CHECKLIST}")
            raise ServoNotResponding(
                bad, f"servo(s) {bad} missed more than {cfg.max_missed_ticks} ticks in a row "
                     "(check power, cable, ID)")
        q_meas = self.cal.to_rad(state.position)
        dq_meas = np.where(state.valid, self.cal.velocity_to_rad_s(state.velocity), 0.0)
        q_seen = q_meas + dq_meas * loop.delay_s if cfg.predict_delay else q_meas
        target = source(q_seen, dq_meas)
        if watchdog.fired:
            raise _Stop(StopReason.WATCHDOG,
                        f"a tick took longer than {cfg.watchdog_s} s; torque was turned off")
        if target is None:
            raise _Stop(StopReason.DONE, "the target source finished")
        target = np.asarray(target, dtype=np.float64)
        if target.shape != loop.q_prev.shape:
            raise ConfigError(f"target source returned shape {target.shape}, expected "
                              f"{loop.q_prev.shape}")
        q_cmd = safe_target(target, loop.q_prev, self.safety)
        beyond = (target < self.safety.lower) | (target > self.safety.upper)
        loop.clamped += int(beyond.sum())
        loop.stepped += int((~beyond & (np.abs(q_cmd - target) > 1e-12)).sum())
        t_w0 = time.monotonic()
        self.bus.write_goals(self.cal.to_ticks(q_cmd))
        t_w1 = time.monotonic()
        loop.delay_s += (t_w1 - t_start - loop.delay_s) / (loop.ticks + 1)  # running mean
        loop.q_prev = q_cmd
        current, load = self.cal.effort(state.effort)
        compute = (time.monotonic() - t_start) - (t_read - t_start) - (t_w1 - t_w0)
        writer.write(loop.ticks, t_start - loop.t0, target, q_cmd, q_meas, dq_meas, current,
                     load, state.valid, (t_read - t_start) * 1e3, (t_w1 - t_w0) * 1e3,
                     compute * 1e3, late * 1e3)
        watchdog.beat = time.monotonic()
        loop.ticks += 1
        if period:
            loop.next_t += period
            if time.monotonic() > loop.next_t:  # overran: restart the schedule from now
                loop.overruns += 1
                loop.next_t = time.monotonic()

    def _finish(self, loop: _Loop, reason: StopReason, message: str, writer: StreamLogWriter,
                old_handlers: dict[signal.Signals, SignalHandler]) -> StreamResult:
        """Torque off (retried), restore signal handlers, close the log with the result."""
        duration = time.monotonic() - loop.t0 if loop.t0 else 0.0
        failed_off = self.bus.set_torque(False, retries=self.config.torque_off_retries)
        for sig, handler in old_handlers.items():
            signal.signal(sig, handler)
        periods = np.diff(np.asarray(loop.starts)) if len(loop.starts) > 1 else np.zeros(1)
        result = StreamResult(
            reason=reason, message=message, ticks=loop.ticks, duration_s=duration,
            period_mean_s=float(periods.mean()), period_std_s=float(periods.std()),
            late_max_ms=loop.late_max * 1e3, overruns=loop.overruns, missed=loop.missed,
            torque_off_failed=tuple(failed_off), log_path=self.log_path,
            clamped_to_limits=loop.clamped, step_limited=loop.stepped,
        )
        end = result.summary()
        end["bus_stats"] = asdict(self.bus.stats)
        writer.write_end(end)
        writer.close()
        log_fn = log.info if reason.ok else log.error
        log_fn("stream stopped after %d ticks: %s (%s)", loop.ticks, reason.value, message)
        if loop.clamped:
            log.warning("%d joint target(s) beyond the joint limits were clamped to them",
                        loop.clamped)
        if failed_off:
            log.error("torque could not be confirmed off for servo(s) %s", failed_off)
        return result

    def _check_health(self) -> None:
        h = self.bus.read_health()
        for k in np.flatnonzero(h.hardware_error):
            raise ServoAlert(self.bus.ids[k], int(h.hardware_error[k]))
        if self.limits is None:
            return
        cfg = self.config
        ids = self.bus.ids
        hot = h.temperature_c >= self.limits.temperature_limit_c - cfg.temperature_margin_c
        for k in np.flatnonzero(hot):
            raise OverTemperature(
                f"servo {ids[k]} temperature {h.temperature_c[k]:.0f} degC is within "
                f"{cfg.temperature_margin_c:g} degC of its limit "
                f"{self.limits.temperature_limit_c[k]:.0f} degC: let it cool down")
        low = h.voltage_v < self.limits.min_voltage_v + cfg.voltage_margin_v
        high = h.voltage_v > self.limits.max_voltage_v - cfg.voltage_margin_v
        for k in np.flatnonzero(low | high):
            raise SupplyVoltageError(
                f"servo {ids[k]} supply voltage {h.voltage_v[k]:.1f} V is outside "
                f"[{self.limits.min_voltage_v[k]:.1f}, {self.limits.max_voltage_v[k]:.1f}] V "
                f"less a {cfg.voltage_margin_v:g} V margin: check the power supply/battery")


def stream(bus: Bus, source: TargetSource, config: StreamConfig, log_path: str | Path,
           limits: ServoLimits | None = None, meta: dict[str, Any] | None = None
           ) -> StreamResult:
    """Convenience wrapper: ``Streamer(bus, config, log_path, limits, meta).run(source)``."""
    return Streamer(bus, config, log_path, limits, meta).run(source)
