"""Our AX-12A pan driver against the wire-level twin."""
import math

import pytest

from firmware_py.devices import (
    DeviceDisconnected,
    DeviceNotFound,
    DeviceNotOpen,
    DeviceTimeout,
    LimitError,
    ModelMismatch,
    ServoStatusError,
)
from firmware_py.devices.dynamixel import Ax12aPanAxis, PanCalibration
from sim_harness.twins import Ax12aTwin

TICKS_PER_RAD = 1023 / math.radians(300)


@pytest.fixture(params=[PanCalibration(), PanCalibration(zero_ticks=530, direction=-1)],
                ids=["centre+1", "530-1"])
def calibration(request):
    return request.param


@pytest.fixture
def twin(calibration):
    with Ax12aTwin(servo_id=3, calibration=calibration) as t:
        yield t


@pytest.fixture
def pan(twin, calibration):
    axis = Ax12aPanAxis(twin.port_path, servo_id=3, calibration=calibration, reply_timeout_s=0.2)
    axis.open()
    yield axis
    axis.close()


def test_open_configures_the_servo(pan, twin):
    assert twin.register("return_delay_time") == 0
    assert twin.register("status_return_level") == 2
    lo, hi = twin.angle_limits_rad
    assert lo == pytest.approx(-math.radians(140), abs=1 / TICKS_PER_RAD)
    assert hi == pytest.approx(math.radians(140), abs=1 / TICKS_PER_RAD)
    assert pan.low_latency is False  # a pty has no serial_struct; ignored


def test_open_writes_eeprom_only_when_it_differs(pan, twin, calibration):
    pan.close()
    before = twin.instructions_received
    Ax12aPanAxis(twin.port_path, servo_id=3, calibration=calibration, reply_timeout_s=0.2).open()
    # ping, status return level, model number, three configuration reads, max torque: reads only, no writes
    assert twin.instructions_received - before == 7


@pytest.mark.parametrize("angle", [0.0, 0.3, -1.2, math.radians(140), -math.radians(140)])
def test_set_goal_reaches_twin_through_calibration(pan, twin, calibration, angle):
    pan.set_goal(angle)
    twin.sync()  # the goal write does not wait for the servo's status packet: let the twin take it
    expected_ticks = round(calibration.zero_ticks + calibration.direction * angle * TICKS_PER_RAD)
    assert twin.register("goal_position") == expected_ticks
    assert twin.goal_angle_rad == pytest.approx(angle, abs=0.5 / TICKS_PER_RAD)
    assert twin.moving_speed_rad_s is None  # speed None → register 0 → servo maximum


def test_set_goal_with_speed(pan, twin):
    pan.set_goal(0.2, speed_rad_s=1.5)
    twin.sync()
    assert twin.moving_speed_rad_s == pytest.approx(1.5, rel=0.01)
    pan.set_goal(0.2, speed_rad_s=1e-4)  # must not round to 0, which would mean full speed
    twin.sync()
    assert twin.register("moving_speed") == 1
    pan.set_goal(0.2, speed_rad_s=100.0)
    twin.sync()
    assert twin.register("moving_speed") == 1023


@pytest.mark.parametrize("angle", [math.radians(141), -2.5, float("nan")])
def test_goal_outside_pan_limits_is_refused(pan, twin, angle):
    with pytest.raises(LimitError):
        pan.set_goal(angle)
    assert twin.register("goal_position") == 512  # nothing sent


def test_read_angle_and_status(pan, twin):
    twin.set_present(-0.7, load=0.25, voltage_v=11.6, temperature_c=38)
    assert pan.read_angle() == pytest.approx(-0.7, abs=0.5 / TICKS_PER_RAD)
    status = pan.read_status()
    assert status.angle_rad == pytest.approx(-0.7, abs=0.5 / TICKS_PER_RAD)
    assert status.load == pytest.approx(0.25, abs=1e-3)
    assert status.voltage_v == pytest.approx(11.6)
    assert status.temperature_c == 38


def test_torque(pan, twin):
    pan.torque(True)
    assert twin.torque_enabled
    pan.torque(False)
    assert not twin.torque_enabled


def test_goal_then_ideal_servo_round_trip(pan, twin):
    pan.torque(True)
    pan.set_goal(0.9)
    twin.sync()
    twin.snap_to_goal()
    assert pan.read_angle() == pytest.approx(0.9, abs=0.5 / TICKS_PER_RAD)


def test_error_bit_is_a_typed_error(pan, twin):
    twin.fault_error_bits = 0x20 | 0x04
    with pytest.raises(ServoStatusError) as info:
        pan.read_status()
    assert info.value.error_bits == 0x24
    assert set(info.value.flags) == {"overload", "overheating"}
    twin.fault_error_bits = 0
    pan.read_status()  # recovers once the condition clears


def test_timeout_when_twin_stops_answering(twin, calibration):
    pan = Ax12aPanAxis(twin.port_path, servo_id=3, calibration=calibration, reply_timeout_s=0.03)
    pan.open()
    twin.drop_replies = True
    with pytest.raises(DeviceTimeout):
        pan.read_angle()
    pan.set_goal(0.1)  # the goal write waits for no status packet: nothing to time out on ...
    with pytest.raises(DeviceTimeout):
        pan.read_angle()  # ... the next read does (the loop reads the angle every tick)
    twin.drop_replies = False
    pan.read_angle()
    pan.close()


def test_goal_write_status_is_drained_before_the_next_read(pan, twin):
    """The unread status packet of a goal write must not be taken for the next read's reply."""
    twin.set_present(-0.4)
    for angle in (0.1, 0.2, 0.3):
        pan.set_goal(angle)
        assert pan.read_angle() == pytest.approx(-0.4, abs=0.5 / TICKS_PER_RAD)  # at once, no sync
    twin.sync()
    assert twin.goal_angle_rad == pytest.approx(0.3, abs=0.5 / TICKS_PER_RAD)


def test_unplug_is_disconnected(pan, twin):
    twin.unplug()
    with pytest.raises(DeviceDisconnected):
        pan.read_angle()
    with pytest.raises(DeviceDisconnected):  # and not "port busy": the SDK's busy flag was reset
        pan.set_goal(0.0)


def test_model_mismatch(calibration):
    with Ax12aTwin(servo_id=3, calibration=calibration) as twin:
        twin.set_register("model_number", 18)  # an AX-18A
        with pytest.raises(ModelMismatch, match="model number 18"):
            Ax12aPanAxis(twin.port_path, servo_id=3, reply_timeout_s=0.2).open()


def test_nothing_answers():
    with Ax12aTwin(servo_id=1) as twin, pytest.raises(DeviceNotFound, match="no answer to PING"):
        Ax12aPanAxis(twin.port_path, servo_id=3, reply_timeout_s=0.03).open()
    with pytest.raises(DeviceNotFound, match="cannot open port"):
        Ax12aPanAxis("/dev/does-not-exist").open()


def test_not_open():
    with pytest.raises(DeviceNotOpen):
        Ax12aPanAxis("/dev/null").read_angle()


def test_limits_outside_servo_range_rejected_at_construction():
    with pytest.raises(ValueError, match=r"outside 0\.\.1023"):
        Ax12aPanAxis("/dev/null", max_angle_rad=math.radians(160))
    with pytest.raises(ValueError, match="direction"):
        PanCalibration(direction=0)


def test_stalled_link_times_out_then_recovers(twin, calibration):
    pan = Ax12aPanAxis(twin.port_path, servo_id=3, calibration=calibration, reply_timeout_s=0.03)
    pan.open()
    twin.stall = True
    with pytest.raises(DeviceTimeout):
        pan.read_status()
    twin.stall = False
    pan.read_status()  # the stale instruction is processed late; the SDK clears its input before each packet
    pan.close()
