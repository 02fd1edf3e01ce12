"""The bus over the real dynamixel-sdk against the mock rig: setup, per-tick I/O, failures."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from hardware.bus import Bus, ServoAlert, ServoNotResponding
from hardware.control_table import Reg
from hardware.mock_rig import Fault, FaultKind, MockRig, MockRigConfig, MockServoSpec
from hardware.port import BridgePort, PortDisconnected, open_port
from hardware.servo_map import ServoMap, parse_servo_map, servo_map_document
from robopfnn.errors import ConfigError, HardwareError

RigFactory = Callable[..., MockRig]
BusFactory = Callable[..., Bus]


def test_configure_writes_the_setup(small_map: Callable[..., ServoMap], make_rig: RigFactory,
                                    make_bus: BusFactory) -> None:
    m = small_map()
    rig = make_rig(m)
    bus = make_bus(rig, m, profile_velocity=200, bus_watchdog_s=0.1)
    bus.verify()
    rig.inject(Fault(FaultKind.TEMPERATURE, 1, value=40.0))
    # Torque on before configure: EEPROM is locked, so configure must turn it off first.
    bus.write_register(2, Reg.TORQUE_ENABLE, 1)
    limits = bus.configure()
    for servo_id, (lo, hi) in zip(m.ids, bus.position_limits_ticks(), strict=True):
        assert rig.register(servo_id, Reg.RETURN_DELAY_TIME) == 0
        assert rig.register(servo_id, Reg.OPERATING_MODE) == 3
        assert (rig.register(servo_id, Reg.MIN_POSITION_LIMIT),
                rig.register(servo_id, Reg.MAX_POSITION_LIMIT)) == (lo, hi)
        assert rig.register(servo_id, Reg.BUS_WATCHDOG) == 5  # 100 ms / 20 ms
        assert rig.register(servo_id, Reg.PROFILE_VELOCITY) == 200
        assert rig.register(servo_id, Reg.TORQUE_ENABLE) == 0
    assert bus.position_limits_ticks()[0] == (2048 - 978, 2048 + 978)  # +-1.5 rad
    np.testing.assert_array_equal(limits.temperature_limit_c, [80, 72, 70])
    np.testing.assert_allclose(limits.min_voltage_v, [9.5, 6.0, 3.5])
    assert bus.read_health().temperature_c[0] == 40.0


def test_goals_round_trip(small_map: Callable[..., ServoMap], make_rig: RigFactory,
                          make_bus: BusFactory) -> None:
    m = small_map()
    rig = make_rig(m, time_constant_s=0.005)
    bus = make_bus(rig, m)
    bus.configure()
    assert bus.set_torque(True) == []
    goals = np.array([2300, 1800, 2100])
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        bus.write_goals(goals)
        state = bus.read_state()
        if np.all(np.abs(state.position - goals) <= 1):
            break
        time.sleep(0.01)
    assert state.valid.all()
    np.testing.assert_allclose(state.position, goals, atol=1)


def test_verify_names_missing_and_wrong_servos(small_map: Callable[..., ServoMap],
                                               make_rig: RigFactory, make_bus: BusFactory
                                               ) -> None:
    m = small_map()
    rig = make_rig(m)
    doc = servo_map_document(m)
    doc["servo"][2]["id"] = 9
    with pytest.raises(ServoNotResponding, match=r"no answer from servo ID\(s\) 9 .*baud"):
        make_bus(rig, parse_servo_map(doc), latency_ms=2).verify()
    doc = servo_map_document(m)
    doc["servo"][0]["model"] = "XL430-W250"
    with pytest.raises(HardwareError, match=r"ID 1 .* is XM430-W350 .* servos.toml says XL430"):
        make_bus(rig, parse_servo_map(doc)).verify()


def test_silent_servo_only_blanks_itself(small_map: Callable[..., ServoMap],
                                         make_rig: RigFactory, make_bus: BusFactory) -> None:
    m = small_map()
    rig = make_rig(m)
    bus = make_bus(rig, m, latency_ms=3, retries=1)
    bus.configure()
    rig.inject(Fault(FaultKind.SILENT, 1))  # the first in the chain: the SDK would get nothing
    state = bus.read_state()
    assert state.valid.tolist() == [False, True, True]
    assert bus.stats.partial_sync_reads == 1 and bus.stats.fallback_reads == 3
    assert bus.stats.failed_reads == 1


def test_corrupt_replies_are_counted_and_recovered(small_map: Callable[..., ServoMap],
                                                   make_rig: RigFactory, make_bus: BusFactory
                                                   ) -> None:
    m = small_map()
    rig = make_rig(m, seed=3)
    bus = make_bus(rig, m, latency_ms=3, retries=4)
    bus.configure()
    rig.inject(Fault(FaultKind.CRC, 2, value=0.5))
    valid = [bus.read_state().valid.all() for _ in range(20)]
    assert bus.stats.corrupt_packets > 0
    assert sum(valid) >= 18  # with 4 retries a tick fails with p = 0.5**5 per servo


def test_alert_bit_raises_decoded_status(small_map: Callable[..., ServoMap],
                                         make_rig: RigFactory, make_bus: BusFactory) -> None:
    m = small_map()
    rig = make_rig(m)
    bus = make_bus(rig, m)
    bus.configure()
    bus.read_state()
    rig.inject(Fault(FaultKind.ALERT, 3, value=0x04))
    with pytest.raises(ServoAlert, match=r"servo 3 .*0x04.*Overheating") as info:
        bus.read_state()
    assert info.value.servo_id == 3 and info.value.status == 0x04
    with pytest.raises(ServoAlert, match="servo 3"):
        bus.configure()  # refuses to set up a servo in alarm
    bus.reboot(3)
    time.sleep(0.1)
    bus.configure()


def test_disconnect_raises_port_disconnected(small_map: Callable[..., ServoMap],
                                             make_rig: RigFactory, make_bus: BusFactory) -> None:
    m = small_map()
    rig = make_rig(m)
    bus = make_bus(rig, m)
    bus.read_state()
    rig.inject(Fault(FaultKind.DISCONNECT))
    with pytest.raises(PortDisconnected, match="port lost"):
        for _ in range(3):
            bus.write_goals([2048, 2048, 2048])
            bus.read_state()
    assert not bus.port.is_using  # the SDK's busy flag is released for the cleanup


def test_port_errors_say_what_to_check(tmp_path: Path) -> None:
    with pytest.raises(HardwareError, match="does not exist: is the U2D2"):
        open_port(str(tmp_path / "ttyUSB9"), 1_000_000)
    with pytest.raises(ConfigError, match="baud rate 123 not supported"):
        open_port("/dev/null", 123)


def test_pyserial_url_port(small_map: Callable[..., ServoMap], tmp_path: Path) -> None:
    m = small_map(("XL330-M288",))
    with MockRig([MockServoSpec(1, "XL330-M288")], MockRigConfig()) as rig:
        spy = tmp_path / "spy.txt"
        port = BridgePort(f"spy://{rig.port_path}?file={spy}", latency_ms=10)
        assert port.openPort() and port.setBaudRate(1_000_000)
        Bus(port, m).verify()
        port.closePort()
    text = spy.read_text().lower()
    assert "tx   0000  ff ff fd 00 01 03 00 01" in text and "rx   0000" in text


def test_reply_later_than_the_timeout_counts_as_missing(
        small_map: Callable[..., ServoMap], make_rig: RigFactory, make_bus: BusFactory) -> None:
    m = small_map()
    rig = make_rig(m)
    bus = make_bus(rig, m, latency_ms=2, retries=1)  # packet timeout about 6 ms
    bus.configure()
    rig.inject(Fault(FaultKind.DELAY, 1, value=40.0))
    state = bus.read_state()
    assert not state.valid[0]
    assert bus.stats.failed_reads >= 1
    rig.inject(Fault(FaultKind.DELAY, 1, value=0.0))
    time.sleep(0.1)  # let the late replies drain; the next transaction flushes them
    assert bus.read_state().valid.all()


def test_latency_timer_from_sysfs(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    from hardware.port import latency_timer_ms

    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB3").mkdir(parents=True)
    (sysfs / "ttyUSB3" / "latency_timer").write_text("16\n")
    dev = tmp_path / "dev"
    dev.mkdir()
    (dev / "ttyUSB3").touch()
    (dev / "by-id-u2d2").symlink_to(dev / "ttyUSB3")
    assert latency_timer_ms(str(dev / "by-id-u2d2"), sysfs) == 16.0
    assert latency_timer_ms("/dev/pts/3", sysfs) is None
    with caplog.at_level("WARNING"):
        port = BridgePort(str(dev / "by-id-u2d2"), sysfs=sysfs)
    assert port.latency_ms == 16.0
    assert "latency timer is 16 ms" in caplog.text and "echo 1 | sudo tee" in caplog.text
    port.tx_time_per_byte = 0.01  # [ms], as the SDK sets it at 1 Mbps
    port.setPacketTimeout(100)
    assert port.packet_timeout == pytest.approx(100 * 0.01 + 2 * 16 + 2)  # SDK formula
    assert BridgePort("/dev/pts/9").latency_ms == 4.0


def test_open_errors_name_the_fix() -> None:
    import errno

    from hardware.port import port_error

    assert "dialout" in str(port_error("/dev/ttyUSB0", PermissionError(errno.EACCES, "x")))
    busy = port_error("/dev/ttyUSB0", OSError(errno.EBUSY, "Device or resource busy"))
    assert "another program" in str(busy)
    assert "server running" in str(port_error("socket://h:1", OSError("refused")))
