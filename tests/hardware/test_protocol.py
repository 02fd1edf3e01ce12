"""Protocol 2.0 packets against the ROBOTIS e-manual's published examples and the SDK."""

from __future__ import annotations

import numpy as np
import pytest
from dynamixel_sdk import Protocol2PacketHandler
from hypothesis import given, settings
from hypothesis import strategies as st

from hardware import protocol as p


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# Every example below is copied from https://emanual.robotis.com/docs/en/dxl/protocol2/.
EMANUAL_EXAMPLES = [
    (p.ping_packet(1), "FF FF FD 00 01 03 00 01 19 4E"),
    (p.build_packet(p.BROADCAST_ID, p.Instruction.PING), "FF FF FD 00 FE 03 00 01 31 42"),
    (p.status_packet(1, 0, h("06 04 26")), "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D"),
    (p.status_packet(2, 0, h("06 04 26")), "FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D"),
    (p.read_packet(1, 132, 4), "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15"),
    (p.status_packet(1, 0, h("A6 00 00 00")), "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0"),
    (p.write_packet(1, 116, h("00 02 00 00")), "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89"),
    (p.status_packet(1, 0), "FF FF FD 00 01 04 00 55 00 A1 0C"),
    (p.build_packet(1, p.Instruction.REG_WRITE, h("68 00 C8 00 00 00")),
     "FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E"),
    (p.build_packet(1, p.Instruction.ACTION), "FF FF FD 00 01 03 00 05 02 CE"),
    (p.build_packet(1, p.Instruction.FACTORY_RESET, h("01")), "FF FF FD 00 01 04 00 06 01 A1 E6"),
    (p.reboot_packet(1), "FF FF FD 00 01 03 00 08 2F 4E"),
    (p.build_packet(1, p.Instruction.CLEAR, h("01 44 58 4C 22")),
     "FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC"),
    (p.sync_read_packet(132, 4, [1, 2]), "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA"),
    (p.status_packet(2, 0, h("1F 08 00 00")), "FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE"),
    (p.sync_write_packet(116, 4, {1: (150).to_bytes(4, "little"), 2: (170).to_bytes(4, "little")}),
     "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87"),
    (p.bulk_read_packet([(1, 144, 2), (2, 146, 1)]),
     "FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05"),
    (p.status_packet(1, 0, h("77 00")), "FF FF FD 00 01 06 00 55 00 77 00 C3 69"),
    (p.status_packet(2, 0, h("24")), "FF FF FD 00 02 05 00 55 00 24 8B A9"),
]


@pytest.mark.parametrize(("packet", "expected"), EMANUAL_EXAMPLES)
def test_packets_match_emanual_examples(packet: bytes, expected: str) -> None:
    assert packet == h(expected)


@pytest.mark.parametrize(("packet", "expected"), EMANUAL_EXAMPLES)
def test_parser_reads_emanual_examples(packet: bytes, expected: str) -> None:
    (pkt,) = p.PacketParser().feed(h(expected))
    assert isinstance(pkt, p.Packet)
    assert p.build_packet(pkt.id, pkt.instruction, pkt.params) == h(expected)


def test_crc_equals_sdk_table_on_random_data() -> None:
    sdk = Protocol2PacketHandler()
    rng = np.random.default_rng(0)
    for n in (1, 7, 64, 300):
        for _ in range(50):
            data = rng.integers(0, 256, n).astype(np.uint8).tobytes()
            assert p.crc16(data) == sdk.updateCRC(0, list(data), n)


def test_stuffing_known_case() -> None:
    # Writing FF FF FD to address 116: the pattern is in the parameters, so an FD is inserted
    # and Length grows by one (e-manual "Processing Order of Transmission").
    pkt = p.write_packet(1, 116, h("FF FF FD 00"))
    assert pkt[:7] == h("FF FF FD 00 01 0A 00")
    assert pkt[7:-2] == h("03 74 00 FF FF FD FD 00")
    assert p.stuff(h("FF FF FD FD")) == h("FF FF FD FD FD")
    assert p.unstuff(h("FF FF FD FD FD")) == h("FF FF FD FD")


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from([0x00, 0x01, 0xFD, 0xFF]), max_size=40))
def test_stuffing_round_trip_and_sdk_agreement(body: list[int]) -> None:
    data = bytes([p.Instruction.WRITE, *body])
    stuffed = p.stuff(data)
    assert p.unstuff(stuffed) == data
    sdk = Protocol2PacketHandler()
    pkt = [0xFF, 0xFF, 0xFD, 0x00, 1, (len(data) + 2) & 0xFF, (len(data) + 2) >> 8,
           *data, 0, 0] + [0] * 64
    out = sdk.addStuffing(pkt)
    length = out[5] | out[6] << 8
    assert bytes(out[7 : 7 + length - 2]) == stuffed


def test_sdk_builds_the_same_bytes() -> None:
    """The SDK's own sync write, captured from a fake port, equals ours.

    (Payloads without FF FF FD only: dynamixel-sdk 4.1's ``txPacket`` discards the list that
    ``addStuffing`` returns, so it never stuffs; goal positions 0..4095 cannot form the
    pattern, which is why the bridge is unaffected.)
    """
    from dynamixel_sdk import GroupSyncWrite

    class Capture:
        is_using = False
        written: tuple[int, ...] = ()

        def clearPort(self) -> None:
            pass

        def writePort(self, packet: list[int]) -> int:
            self.written = tuple(packet)
            return len(packet)

    port = Capture()
    gsw = GroupSyncWrite(port, Protocol2PacketHandler(), 116, 4)
    gsw.addParam(1, [0xFF, 0x0F, 0x00, 0x00])
    gsw.addParam(2, [170, 0, 0, 0])
    gsw.txPacket()
    ours = p.sync_write_packet(116, 4, {1: h("FF 0F 00 00"), 2: (170).to_bytes(4, "little")})
    assert bytes(port.written) == ours


def test_parser_resyncs_on_garbage_split_input_and_flags_bad_crc() -> None:
    good = p.status_packet(3, 0, h("01 02"))
    bad = bytearray(p.status_packet(4, 0, h("05")))
    bad[-1] ^= 0xFF
    stream = b"\x00\xff\x13" + good + bytes(bad) + b"\xff\xff" + p.ping_packet(7)
    parser = p.PacketParser()
    out = []
    for k in range(len(stream)):  # one byte at a time
        out.extend(parser.feed(stream[k : k + 1]))
    assert [type(x).__name__ for x in out] == ["Packet", "CorruptPacket", "Packet"]
    assert isinstance(out[0], p.Packet) and out[0].id == 3 and out[0].data == h("01 02")
    assert out[1].id == 4
    assert isinstance(out[2], p.Packet) and out[2].instruction == p.Instruction.PING
