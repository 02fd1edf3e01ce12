"""The absolute pose datagrams and their listener: the codec, every refusal, a flood and
silence (loopback only, bounded loops)."""

from __future__ import annotations

import math
import socket
import struct
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hardware.pose_source import (
    DATAGRAM_SIZE,
    MAGIC,
    PoseSample,
    UdpPoseListener,
    decode_pose,
    encode_pose,
    parse_pose_source,
    send_pose,
)
from robopfnn.errors import ConfigError


def _wait(cond, bound_s: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    """Wait for ``cond`` (a hang guard, not a speed target)."""
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < bound_s, f"not within the {bound_s} s hang guard"
        time.sleep(0.005)


def test_the_datagram_layout_is_the_documented_one() -> None:
    data = encode_pose(PoseSample(12.5, 1.0, -2.0, 0.25, 0.3))
    assert DATAGRAM_SIZE == len(data) == 48
    assert data[:4] == MAGIC and struct.unpack_from("<I", data, 4)[0] == 1
    assert struct.unpack_from("<5d", data, 8) == (12.5, 1.0, -2.0, 0.25, 0.3)
    assert decode_pose(data) == PoseSample(12.5, 1.0, -2.0, 0.25, 0.3)
    no_z = encode_pose(PoseSample(1.0, 2.0, 3.0, 0.5))
    assert struct.unpack_from("<I", no_z, 4)[0] == 0 and decode_pose(no_z).z is None


@pytest.mark.parametrize(
    ("data", "word"),
    [
        (b"\x00" * 47, "size"),
        (b"\x00" * 49, "size"),
        (b"XXXX" + encode_pose(PoseSample(1, 0, 0, 0))[4:], "magic"),
        (encode_pose(PoseSample(math.nan, 0, 0, 0)), "non_finite"),
        (encode_pose(PoseSample(1, math.inf, 0, 0)), "non_finite"),
        (encode_pose(PoseSample(1, 0, 0, 0, math.nan)), "non_finite"),
    ],
)
def test_bad_datagrams_are_refused_by_kind(data: bytes, word: str) -> None:
    with pytest.raises(ValueError, match=f"^{word}: "):
        decode_pose(data)


def test_a_nan_z_without_its_flag_is_no_error() -> None:
    raw = bytearray(encode_pose(PoseSample(1.0, 0.0, 0.0, 0.0)))
    raw[40:48] = struct.pack("<d", math.nan)
    assert decode_pose(bytes(raw)).z is None


def test_urls() -> None:
    assert parse_pose_source("udp://127.0.0.1:9870") == ("127.0.0.1", 9870)
    assert parse_pose_source("udp://:9870") == ("127.0.0.1", 9870)
    for bad in ("tcp://127.0.0.1:9870", "udp://127.0.0.1", "udp://h:70000", "9870"):
        with pytest.raises(ConfigError, match="pose source"):
            parse_pose_source(bad)


def test_the_listener_keeps_good_poses_and_counts_the_bad_ones() -> None:
    with UdpPoseListener() as rx, socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        addr = ("127.0.0.1", rx.port)
        assert rx.latest() is None  # silence: nothing yet, and no wait
        send_pose(tx, addr, PoseSample(100.0, 1.0, 2.0, 0.1))
        _wait(lambda: rx.accepted == 1)
        tx.sendto(b"garbage", addr)
        send_pose(tx, addr, PoseSample(99.0, 1.0, 2.0, 0.1))  # time backwards
        send_pose(tx, addr, PoseSample(100.1, 9.0, 2.0, 0.1))  # 8 m in 0.1 s
        send_pose(tx, addr, PoseSample(100.2, 1.1, 2.0, 0.2, 0.15))  # fine
        _wait(lambda: rx.accepted == 2 and sum(rx.dropped.values()) == 3)
        assert rx.dropped == {"size": 1, "time": 1, "jump": 1}
        assert rx.latest() == PoseSample(100.2, 1.1, 2.0, 0.2, 0.15)


def test_it_binds_to_loopback_unless_told() -> None:
    with UdpPoseListener() as rx:
        assert rx._sock.getsockname()[0] == "127.0.0.1"
    with pytest.raises(ConfigError, match=r"cannot listen on 192\.0\.2\.1"):
        UdpPoseListener("192.0.2.1", 0)  # an address this machine does not have


@pytest.mark.timeout(60)
def test_a_flood_neither_stalls_latest_nor_keeps_a_pose_from_coming_through() -> None:
    """5,000 datagrams (good and bad) from another thread while a 'control loop' asks for the
    latest pose at 2 kHz: every answer comes back (the test's timeout is the hang guard), and
    a pose sent after the flood is the one served."""
    with UdpPoseListener() as rx:
        addr = ("127.0.0.1", rx.port)
        done = threading.Event()

        def flood() -> None:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                for k in range(5_000):
                    if k % 3 == 0:
                        tx.sendto(b"\xff" * (k % 64), addr)
                    else:
                        send_pose(tx, addr, PoseSample(1000.0 + k * 1e-3, 0.0, 0.0, 0.0))
            done.set()

        t = threading.Thread(target=flood)
        t.start()
        answers = 0
        while not done.is_set() and answers < 100_000:
            rx.latest()
            answers += 1
            time.sleep(0.0005)  # a tick's worth of other work
        t.join()
        assert done.is_set()
        # after it, poses come through again: sent at a source's pace (the kernel may still
        # drop one while the flood drains: UDP), the newest is served
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            sent = iter(range(10**6))

            def served() -> bool:
                send_pose(tx, addr, PoseSample(2000.0 + 0.1 * next(sent), 0.5, 0.0, 0.0))
                time.sleep(0.02)
                p = rx.latest()
                return p is not None and p.t >= 2000.0 and p.x == 0.5

            _wait(served)
        assert answers > 0 and rx.accepted > 1 and rx.dropped["size"] > 0


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=96))
def test_any_bytes_are_kept_or_counted_never_raised(data: bytes) -> None:
    rx = UdpPoseListener.__new__(UdpPoseListener)  # the checks alone, no socket
    rx.max_speed_m_s, rx._latest, rx.accepted = 5.0, None, 0
    rx._lock = threading.Lock()
    from collections import Counter

    rx.dropped = Counter()
    kept = rx.offer(data)
    assert kept == (rx.accepted == 1) and kept != bool(sum(rx.dropped.values()))
