"""An absolute pose of a legged robot's base from outside (motion capture, a camera on AprilTags,
a lidar localiser), received as small UDP datagrams.

The datagram (:data:`DATAGRAM_SIZE` = 48 bytes, little-endian)::

    offset  type     field
    0       4 bytes  magic b"RPP1" (robopfnn pose, version 1)
    4       uint32   flags: bit 0 set when z is given
    8       float64  t    capture time [s] on the sender's clock (Unix time: the sender and the
                          robot's computer keep their clocks in step, e.g. by NTP/PTP)
    16      float64  x    [m], in the world frame the scene's start pose is given in
    24      float64  y    [m]
    32      float64  yaw  [rad]
    40      float64  z    [m] (ignored unless flags bit 0)

:class:`UdpPoseListener` is an open port on the robot's computer, so it is careful: it binds to
loopback unless given an address, checks every datagram (its size and magic, finite values,
time moving forward, a plausible speed since the last accepted pose) and drops and counts the
bad ones, and it serves the newest good pose without blocking: a flood is drained by its own
thread, silence just leaves the last pose (with its time, so the caller sees its age).
"""

from __future__ import annotations

import logging
import math
import socket
import struct
import threading
from collections import Counter
from dataclasses import dataclass
from urllib.parse import urlsplit

from robopfnn.errors import ConfigError

log = logging.getLogger(__name__)

MAGIC = b"RPP1"
_FORMAT = "<4sI5d"
DATAGRAM_SIZE = struct.calcsize(_FORMAT)
"""Bytes of one pose datagram (48)."""
HAS_Z = 0x1


@dataclass(frozen=True)
class PoseSample:
    """One absolute pose of the base.

    Attributes:
        t: Capture time [s] (the sender's clock).
        x: Position [m].
        y: Position [m].
        yaw: Heading [rad].
        z: Height [m], or None where not measured.
    """

    t: float
    x: float
    y: float
    yaw: float
    z: float | None = None


def encode_pose(sample: PoseSample) -> bytes:
    """The datagram of ``sample``."""
    flags = HAS_Z if sample.z is not None else 0
    z = 0.0 if sample.z is None else sample.z
    return struct.pack(_FORMAT, MAGIC, flags, sample.t, sample.x, sample.y, sample.yaw, z)


def decode_pose(data: bytes) -> PoseSample:
    """The pose in a datagram.

    Raises:
        ValueError: wrong size or magic, or a value that is not finite (its message names
            which, one word first: ``size``, ``magic``, ``non_finite``).
    """
    if len(data) != DATAGRAM_SIZE:
        raise ValueError(f"size: {len(data)} bytes, a pose datagram has {DATAGRAM_SIZE}")
    magic, flags, t, x, y, yaw, z = struct.unpack(_FORMAT, data)
    if magic != MAGIC:
        raise ValueError(f"magic: {magic!r}, not {MAGIC!r}")
    has_z = bool(flags & HAS_Z)
    values = (t, x, y, yaw, z) if has_z else (t, x, y, yaw)
    if not all(math.isfinite(v) for v in values):
        raise ValueError("non_finite: a value is not finite")
    return PoseSample(t, x, y, yaw, z if has_z else None)


def parse_pose_source(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> ``(host, port)``; ``udp://:PORT`` binds to loopback.

    Raises:
        ConfigError: another scheme, no port, or a port out of range.
    """
    parts = urlsplit(url)
    if parts.scheme != "udp":
        raise ConfigError(f"pose source {url!r}: give udp://HOST:PORT")
    try:
        port = parts.port
    except ValueError:
        port = None
    if port is None or not 0 < port < 65536:
        raise ConfigError(f"pose source {url!r}: no port in 1..65535")
    return parts.hostname or "127.0.0.1", port


class UdpPoseListener:
    """Receives pose datagrams in a thread of its own; :meth:`latest` serves the newest good
    one at once.

    Args:
        host: Address to bind (loopback by default: a robot's computer listens to the world
            only when told to).
        port: UDP port (0: any free one, see :attr:`port`).
        max_speed_m_s: Fastest plausible motion between two accepted poses [m/s]; a datagram
            implying more is dropped as a ``jump``.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, max_speed_m_s: float = 5.0
                 ) -> None:  # fmt: skip
        self.max_speed_m_s = max_speed_m_s
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            raise ConfigError(f"pose source: cannot listen on {host}:{port} ({exc})") from None
        self._sock.settimeout(0.1)
        self.port: int = self._sock.getsockname()[1]
        self._lock = threading.Lock()
        self._latest: PoseSample | None = None
        self.accepted = 0
        self.dropped: Counter[str] = Counter()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="pose-source", daemon=True)
        self._thread.start()

    def latest(self) -> PoseSample | None:
        """The newest accepted pose, or None before the first; never waits for the network."""
        with self._lock:
            return self._latest

    def offer(self, data: bytes) -> bool:
        """Check one datagram and keep its pose if good; True if accepted (the receiving
        thread calls this for every datagram)."""
        try:
            sample = decode_pose(data)
        except ValueError as exc:
            self.dropped[str(exc).split(":", 1)[0]] += 1
            return False
        with self._lock:
            last = self._latest
            if last is not None:
                dt = sample.t - last.t
                if dt <= 0:
                    self.dropped["time"] += 1
                    return False
                if math.hypot(sample.x - last.x, sample.y - last.y) > self.max_speed_m_s * dt:
                    self.dropped["jump"] += 1
                    return False
            self._latest = sample
            self.accepted += 1
        return True

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._sock.recv(DATAGRAM_SIZE + 1)  # one more: an oversized one shows
            except TimeoutError:
                continue
            except OSError:
                return
            self.offer(data)

    def close(self) -> None:
        """Stop receiving and release the port."""
        self._stop.set()
        self._thread.join(timeout=1.0)
        self._sock.close()
        if self.dropped:
            log.info("pose source: %d accepted, dropped %s", self.accepted, dict(self.dropped))

    def __enter__(self) -> UdpPoseListener:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def send_pose(sock: socket.socket, address: tuple[str, int], sample: PoseSample) -> None:
    """Send one pose datagram (what a motion-capture bridge or the physics rig does)."""
    sock.sendto(encode_pose(sample), address)
