"""Our Maestro joint-bus driver against the wire-level twin, and its byte encoding."""
import math

import numpy as np
import pytest
import serial
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.devices import DeviceDisconnected, DeviceNotFound, DeviceNotOpen, DeviceTimeout, LimitError
from firmware_py.devices.maestro import HS5585MH_US_PER_RAD, JointCalibration, MaestroJointBus
from firmware_py.devices.maestro import protocol as mp
from sim_harness.twins import MaestroTwin
from sim_harness.twins.maestro_twin import ROBOT_BOARD

# Joints 1..8 on channels 7..0 (reversed wiring), mixed directions and neutrals, as a real harness might be.
CALIBRATIONS = [JointCalibration(channel=7 - i, neutral_us=1500 + 10 * i, direction=1 if i % 2 else -1)
                for i in range(8)]


class CountingSerial(serial.Serial):
    writes: list[bytes]

    def write(self, data):
        self.writes.append(bytes(data))
        return super().write(data)


@pytest.fixture
def twin():
    with MaestroTwin(**ROBOT_BOARD) as t:
        yield t


@pytest.fixture
def bus(twin):
    ports = []

    def factory(*args, **kwargs):
        port = CountingSerial(*args, **kwargs)
        port.writes = []
        ports.append(port)
        return port

    b = MaestroJointBus(twin.port_path, CALIBRATIONS, reply_timeout_s=0.2, serial_factory=factory)
    b.open()
    b.wire = ports[0]
    yield b
    b.close()


def test_hs5585mh_scale():
    assert pytest.approx(725.3, abs=0.1) == HS5585MH_US_PER_RAD


def test_send_angles_is_one_write_of_one_command(bus, twin):
    bus.wire.writes.clear()
    bus.send_angles(np.zeros(8))
    assert len(bus.wire.writes) == 1
    assert len(bus.wire.writes[0]) == 3 + 2 * 8
    twin.sync()
    assert twin.command_counts[0x9F] == 1 and twin.command_counts[0x84] == 0


def test_calibrated_targets(bus, twin):
    angles = np.linspace(-0.5, 0.5, 8)
    bus.send_angles(angles)
    twin.sync()
    pulses = twin.targets_pulse_us()
    for i, cal in enumerate(CALIBRATIONS):
        expected_us = cal.neutral_us + cal.direction * HS5585MH_US_PER_RAD * angles[i]
        assert pulses[cal.channel] == pytest.approx(expected_us, abs=0.125)  # quarter-µs rounding
    np.testing.assert_allclose(twin.angles_rad(CALIBRATIONS), angles, atol=0.25 / 4 / HS5585MH_US_PER_RAD * 4)
    assert np.all(pulses[8:] == 0)  # channels no joint owns are never written


def test_lock_step_sequence_is_deterministic(bus, twin):
    for k in range(200):
        angles = 0.6 * np.sin(0.1 * k + np.arange(8))
        bus.send_angles(angles)
        twin.sync()  # the harness's step: tick, sync, read
        np.testing.assert_allclose(twin.angles_rad(CALIBRATIONS), angles, atol=1e-3)


@pytest.mark.parametrize("bad", [1.2, -1.2, float("nan"), float("inf")])
def test_out_of_limit_target_is_refused_and_nothing_sent(bus, twin, bad):
    bus.send_angles(np.zeros(8))
    twin.sync()
    before = twin.targets_quarter_us.copy()
    bus.wire.writes.clear()
    angles = np.zeros(8)
    angles[3] = bad  # 1.2 rad ≈ 870 µs from neutral, past max_us 2200 / min_us 800
    with pytest.raises(LimitError, match="joint 4 \\(channel 4\\)"):
        bus.send_angles(angles)
    assert bus.wire.writes == []
    twin.sync()
    assert twin.targets_quarter_us == before


def test_wrong_number_of_angles(bus):
    with pytest.raises(ValueError, match="expected 8"):
        bus.send_angles(np.zeros(7))


def test_get_errors_round_trip(bus, twin):
    assert bus.get_errors() == 0
    twin.raise_error((1 << 8) | (1 << 1))
    assert bus.get_errors() == 0x102
    assert bus.get_errors() == 0  # reading clears
    assert mp.decode_errors(0x102) == ("serial_overrun", "script_program_counter")


def test_read_pulse_us(bus):
    bus.send_angles(np.full(8, 0.2))
    assert bus.read_pulse_us(0) == pytest.approx(CALIBRATIONS[0].pulse_us(0.2), abs=0.125)


def test_timeout_on_no_reply(twin):
    bus = MaestroJointBus(twin.port_path, CALIBRATIONS, reply_timeout_s=0.03)
    bus.open()
    twin.drop_replies = True
    with pytest.raises(DeviceTimeout, match="no reply to 0xA1"):
        bus.get_errors()
    twin.drop_replies = False
    assert bus.get_errors() == 0
    bus.close()


def test_open_fails_when_nothing_answers(twin):
    twin.drop_replies = True
    with pytest.raises(DeviceNotFound, match="no reply to Get Errors"):
        MaestroJointBus(twin.port_path, CALIBRATIONS, reply_timeout_s=0.03).open()
    with pytest.raises(DeviceNotFound, match="cannot open port"):
        MaestroJointBus("/dev/does-not-exist", CALIBRATIONS).open()


def test_unplug_is_disconnected(bus, twin):
    twin.unplug()
    with pytest.raises(DeviceDisconnected):
        bus.send_angles(np.zeros(8))
    with pytest.raises(DeviceDisconnected):
        bus.get_errors()


def test_stalled_link_blocks_writes_then_times_out(bus, twin):
    """Nobody reads the port (radio link stalled): once the pty buffer is full, writes block → DeviceTimeout."""
    twin.stall = True
    with pytest.raises(DeviceTimeout, match="blocked"):
        for _ in range(10_000):
            bus.send_angles(np.zeros(8))
    twin.stall = False
    twin.sync()
    assert twin.command_counts[0x9F] > 10


def test_not_open():
    with pytest.raises(DeviceNotOpen):
        MaestroJointBus("/dev/null", CALIBRATIONS).send_angles(np.zeros(8))


def test_channels_must_be_contiguous():
    with pytest.raises(ValueError, match="contiguous"):
        MaestroJointBus("/dev/null", [JointCalibration(channel=c) for c in (0, 1, 3)])
    with pytest.raises(ValueError, match="contiguous"):
        MaestroJointBus("/dev/null", [JointCalibration(channel=c) for c in (2, 2, 3)])
    MaestroJointBus("/dev/null", [JointCalibration(channel=c) for c in (5, 3, 4)])


def test_calibration_validation():
    with pytest.raises(ValueError, match="min_us <= neutral_us"):
        JointCalibration(channel=0, min_us=1600)
    with pytest.raises(ValueError, match="direction"):
        JointCalibration(channel=0, direction=2)


def test_guide_examples_encoded():
    assert mp.set_target(0, 6000) == bytes([0x84, 0x00, 0x70, 0x2E])
    assert mp.set_multiple_targets(3, [0, 6000]) == bytes([0x9F, 0x02, 0x03, 0x00, 0x00, 0x70, 0x2E])
    assert mp.get_position(2) == bytes([0x90, 0x02])
    assert mp.get_errors() == bytes([0xA1])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.integers(0, (1 << 14) - 1), min_size=1, max_size=12), st.integers(0, 11))
def test_set_multiple_targets_round_trip(targets, first):
    frame = mp.set_multiple_targets(first, targets)
    assert frame[0] & 0x80 and all(b < 0x80 for b in frame[1:])  # only the command byte has the MSB set
    decoded = [mp.decode_7bit_pair(frame[3 + 2 * i], frame[4 + 2 * i]) for i in range(len(targets))]
    assert decoded == targets


def test_angle_pulse_inverse():
    cal = JointCalibration(channel=0, neutral_us=1480, direction=-1, us_per_rad=700)
    for angle in (-0.9, 0.0, 0.4):
        assert cal.angle_rad(cal.pulse_us(angle)) == pytest.approx(angle)
    assert math.isclose(cal.pulse_us(0.1), 1410)


def test_dead_radio_link(bus, twin):
    twin.ignore_commands = True
    bus.send_angles(np.full(8, 0.3))  # the write itself succeeds: the bytes go out and are lost
    twin.sync()
    assert np.all(twin.targets_quarter_us == np.zeros(12))
    bus.reply_timeout_s = 0.03
    bus.wire.timeout = 0.03
    with pytest.raises(DeviceTimeout):
        bus.get_errors()
