"""What a bus of virtual servos answers to one instruction packet (Protocol 2.0).

:func:`answer` takes a parsed instruction and the servos that are online and returns the
status packets they send, in the order they would appear on the wire; timing (return delay,
wire time) is the transport's business (:mod:`hardware.mock_rig.rig`).

- Ping, Read, Write, Reg Write, Action, Reboot, Factory Reset and Clear address one servo or,
  where the protocol allows, all of them (broadcast: no status packet except for Ping);
- Status Return Level 0 silences everything but Ping, 1 everything but reads;
- Sync/Bulk Read: servos answer in list order, each after the one before it; a silent or
  absent servo stalls the rest of the chain (they wait for it, as on a real bus);
- Fast Sync/Bulk Read: the same chain, but each servo appends its slot to one status packet
  (:func:`hardware.protocol.fast_read_status`); a stalled chain leaves the packet cut short;
- Clear with the multi-turn key wraps the position into one turn (Result Fail while moving);
- Factory Reset with option 0xFF to the broadcast ID is ignored (X-series firmware 42+);
- an unknown instruction gets Instruction Error, and so does one a device's firmware lacks
  (another board on the bus, such as the OpenCR, answers Ping, Read, Write and Sync/Bulk
  Read/Write only: :meth:`Device.supports`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

from hardware import protocol as proto
from hardware.control_table import StatusError
from hardware.mock_rig.servo import VirtualServo


class Device(Protocol):
    """What the bus needs of a device on it: a virtual servo
    (:class:`~hardware.mock_rig.servo.VirtualServo`) or another board
    (:class:`~hardware.mock_rig.opencr.VirtualOpenCR`)."""

    silent: bool
    delay_s: float
    offline_until: float
    crc_probability: float

    @property
    def id(self) -> int: ...

    @property
    def baudrate(self) -> int: ...

    @property
    def status_return_level(self) -> int: ...

    @property
    def return_delay_s(self) -> float: ...

    @property
    def fast_read(self) -> bool: ...

    def supports(self, instruction: int) -> bool: ...

    def alert(self) -> int: ...

    def ping_data(self) -> bytes: ...

    def read(self, address: int, length: int) -> tuple[int, bytes]: ...

    def write(self, address: int, data: bytes, now: float) -> int: ...

    def advance(self, now: float, last_bus_activity: float) -> None: ...


class Reply(NamedTuple):
    """A status packet, the servo that sends it (whose Return Delay Time applies) and, for a
    fast-read reply, each servo's slot as (servo, offset one past its CRC)."""

    servo: Device
    data: bytes
    slots: tuple[tuple[Device, int], ...] = ()


def _level_ok(s: Device, is_read: bool) -> bool:
    level = s.status_return_level
    return level == 2 or (level == 1 and is_read)


def _u16(p: bytes, k: int) -> int:
    return p[k] | p[k + 1] << 8


def _never(servo: Device) -> bool:
    return False


def answer(pkt: proto.Packet, servos: list[Device], t: float, reboot_time_s: float,
           corrupts: Callable[[Device], bool] = _never) -> list[Reply]:
    """The status packets ``servos`` (those online) send in reply to ``pkt`` at time ``t`` [s];
    ``corrupts(servo)`` says whether that servo's part of a reply arrives with a bad CRC."""
    out = []
    for r in _answer(pkt, servos, t, reboot_time_s):
        data = r.data
        for s, end in r.slots or ((r.servo, len(data)),):
            if corrupts(s):
                data = data[: end - 1] + bytes([data[end - 1] ^ 0xFF]) + data[end:]
        out.append(r._replace(data=data))
    return out


def _answer(pkt: proto.Packet, servos: list[Device], t: float, reboot_time_s: float
            ) -> list[Reply]:
    """The status packets, before any corruption, that ``servos`` send in reply to ``pkt`` at
    time ``t`` [s] (see :func:`answer`)."""
    req = _Request.start(pkt, servos, t, reboot_time_s)
    handler = _HANDLERS.get(pkt.instruction)
    if handler is None or not handler(req):
        for s in req.targets:
            if not req.broadcast:
                req.reply(s, StatusError.INSTRUCTION | s.alert())
    return req.replies


@dataclass
class _Request:
    """One instruction packet being answered: its parameters, whom it addresses (those that
    support it), the time [s] and the replies so far."""

    params: bytes
    broadcast: bool
    by_id: dict[int, Device]
    targets: list[Device]
    t: float
    reboot_time_s: float
    replies: list[Reply] = field(default_factory=list)

    @classmethod
    def start(cls, pkt: proto.Packet, servos: list[Device], t: float, reboot_time_s: float
              ) -> _Request:
        """The request of ``pkt`` to ``servos``; an addressed device whose firmware lacks the
        instruction answers Instruction Error here and drops out of ``targets``."""
        by_id = {s.id: s for s in servos}
        broadcast = pkt.id == proto.BROADCAST_ID
        targets = servos if broadcast else ([by_id[pkt.id]] if pkt.id in by_id else [])
        req = cls(pkt.params, broadcast, by_id, targets, t, reboot_time_s)
        for s in [s for s in targets if not s.supports(pkt.instruction)]:
            if not broadcast:
                req.reply(s, StatusError.INSTRUCTION | s.alert())
        req.targets = [s for s in targets if s.supports(pkt.instruction)]
        return req

    @property
    def servos_only(self) -> list[VirtualServo]:
        """The targets that are servos: the rest answer Ping, Read, Write and Sync/Bulk
        Read/Write only (``supports()`` says so)."""
        return [s for s in self.targets if isinstance(s, VirtualServo)]

    def reply(self, s: Device, error: int, data: bytes = b"") -> None:
        """Queue ``s``'s status packet with ``error`` and ``data``, unless ``s`` is silent."""
        if not s.silent:
            self.replies.append(Reply(s, proto.status_packet(s.id, error, data)))


# Each handler answers one instruction and returns False where its parameters or addressing
# do not fit it (the caller then answers Instruction Error).


def _ping(r: _Request) -> bool:
    for s in sorted(r.targets, key=lambda s: s.id):
        r.reply(s, s.alert(), s.ping_data())
    return True


def _read(r: _Request) -> bool:
    p = r.params
    if len(p) != 4 or r.broadcast:
        return False
    for s in r.targets:
        err, data = s.read(_u16(p, 0), _u16(p, 2))
        if _level_ok(s, True):
            r.reply(s, err, data)
    return True


def _write(r: _Request) -> bool:
    p = r.params
    if len(p) <= 2:
        return False
    for s in r.targets:
        err = s.write(_u16(p, 0), bytes(p[2:]), r.t)
        if not r.broadcast and _level_ok(s, False):
            r.reply(s, err)
    return True


def _reg_write(r: _Request) -> bool:
    p = r.params
    if len(p) <= 2:
        return False
    for v in r.servos_only:
        err = v.reg_write(_u16(p, 0), bytes(p[2:]))
        if not r.broadcast and _level_ok(v, False):
            r.reply(v, err)
    return True


def _action(r: _Request) -> bool:
    for s in r.servos_only:
        s.action(r.t)
        if not r.broadcast and _level_ok(s, False):
            r.reply(s, s.alert())
    return True


def _reboot(r: _Request) -> bool:
    for s in r.servos_only:
        if not r.broadcast:
            r.reply(s, 0)
        s.reboot(r.t, r.reboot_time_s)
    return True


def _factory_reset(r: _Request) -> bool:
    p = r.params
    if len(p) != 1:
        return False
    if r.broadcast and p[0] == 0xFF:
        return True  # ignored (X-series firmware 42+)
    for s in r.servos_only:
        if not r.broadcast:
            r.reply(s, s.alert())
        s.factory_reset(p[0])
    return True


def _clear(r: _Request) -> bool:
    for s in r.servos_only:
        if bytes(r.params) == proto.CLEAR_MULTI_TURN:
            err = s.clear_multi_turn()
        else:
            err = StatusError.DATA_RANGE | s.alert()
        if not r.broadcast:
            r.reply(s, err)
    return True


def _sync_write(r: _Request) -> bool:
    p = r.params
    if not r.broadcast or len(p) < 4:
        return False
    address, length = _u16(p, 0), _u16(p, 2)
    for k in range(4, len(p) - length, length + 1):
        dst = r.by_id.get(p[k])
        if dst is not None:
            dst.write(address, bytes(p[k + 1 : k + 1 + length]), r.t)
    return True


def _bulk_write(r: _Request) -> bool:
    p = r.params
    if not r.broadcast:
        return False
    k = 0
    while k + 5 <= len(p):
        address, length = _u16(p, k + 1), _u16(p, k + 3)
        dst = r.by_id.get(p[k])
        if dst is not None:
            dst.write(address, bytes(p[k + 5 : k + 5 + length]), r.t)
        k += 5 + length
    return True


def _sync_reads(p: bytes) -> list[tuple[int, int, int]]:
    """(id, address, length) of each servo in Sync Read parameters."""
    address, length = _u16(p, 0), _u16(p, 2)
    return [(i, address, length) for i in p[4:]]


def _sync_read(r: _Request) -> bool:
    if not r.broadcast or len(r.params) < 4:
        return False
    _chain(_sync_reads(r.params), r.by_id, r.replies)
    return True


def _bulk_read(r: _Request) -> bool:
    if not r.broadcast:
        return False
    _chain(_bulk_reads(r.params), r.by_id, r.replies)
    return True


def _fast_sync_read(r: _Request) -> bool:
    if not r.broadcast or len(r.params) < 4:
        return False
    _fast_chain(_sync_reads(r.params), r.by_id, r.replies)
    return True


def _fast_bulk_read(r: _Request) -> bool:
    if not r.broadcast:
        return False
    _fast_chain(_bulk_reads(r.params), r.by_id, r.replies)
    return True


_HANDLERS: dict[int, Callable[[_Request], bool]] = {
    proto.Instruction.PING: _ping,
    proto.Instruction.READ: _read,
    proto.Instruction.WRITE: _write,
    proto.Instruction.REG_WRITE: _reg_write,
    proto.Instruction.ACTION: _action,
    proto.Instruction.REBOOT: _reboot,
    proto.Instruction.FACTORY_RESET: _factory_reset,
    proto.Instruction.CLEAR: _clear,
    proto.Instruction.SYNC_WRITE: _sync_write,
    proto.Instruction.BULK_WRITE: _bulk_write,
    proto.Instruction.SYNC_READ: _sync_read,
    proto.Instruction.BULK_READ: _bulk_read,
    proto.Instruction.FAST_SYNC_READ: _fast_sync_read,
    proto.Instruction.FAST_BULK_READ: _fast_bulk_read,
}
"""The handler of each instruction the bus knows (any other gets Instruction Error)."""


def _chain(reads: list[tuple[int, int, int]], by_id: dict[int, Device],
           replies: list[Reply]) -> None:
    """Sync/Bulk Read: servos answer in list order, each after the one before it; a silent or
    absent servo stalls the rest of the chain."""
    for dxl_id, address, length in reads:
        s = by_id.get(dxl_id)
        if s is None or s.silent:
            return
        err, data = s.read(address, length)
        replies.append(Reply(s, proto.status_packet(s.id, err, data)))


def _bulk_reads(p: bytes) -> list[tuple[int, int, int]]:
    """(id, address, length) of each servo in Bulk Read parameters."""
    return [(p[k], _u16(p, k + 1), _u16(p, k + 3)) for k in range(0, len(p) - 4, 5)]


def _fast_chain(reads: list[tuple[int, int, int]], by_id: dict[int, Device],
                replies: list[Reply]) -> None:
    """Fast Sync/Bulk Read: one status packet, sent by the first servo (its Return Delay
    Time applies), the others appending their slots; a silent or absent servo ends the packet
    where its slot would start."""
    first = by_id.get(reads[0][0]) if reads else None
    if first is None or first.silent or not first.fast_read:
        return
    slots: list[tuple[int, int, bytes]] = []
    for dxl_id, address, length in reads:
        s = by_id.get(dxl_id)
        if s is None or s.silent or not s.fast_read:
            break
        err, data = s.read(address, length)
        slots.append((err, s.id, data.ljust(length, b"\0")))
    total = 1 + sum(length + 4 for _, _, length in reads)
    ends, end = [], 8
    for _, _, data in slots:
        end += len(data) + 4
        ends.append(end)
    senders = [by_id[i] for i, _, _ in reads[: len(slots)]]
    replies.append(Reply(first, proto.fast_read_status(slots, total),
                         tuple(zip(senders, ends, strict=True))))
