"""The link supervisors (firmware_py.devices.supervision) against the real drivers on the byte-level twins,
and the camera side's frozen-frame screen. Times passed to the supervisors are a test clock of our own."""
import time
from collections import Counter

import numpy as np
import pytest

from firmware_py.devices.base import Frame, ServoStatusError
from firmware_py.devices.dynamixel import Ax12aPanAxis
from firmware_py.devices.dynamixel import ax12a_table as ax
from firmware_py.devices.frame_screen import FrameScreen
from firmware_py.devices.maestro import JointCalibration, MaestroJointBus
from firmware_py.devices.maestro import protocol as mp
from firmware_py.devices.supervision import HEARTBEAT_MISSES, DeviceHealth, JointBusSupervisor, PanSupervisor
from sim_harness.twins import Ax12aTwin, MaestroTwin
from sim_harness.twins.maestro_twin import ROBOT_BOARD
from tests.daemon_fakes import FakeJoints

CALS = [JointCalibration(ch, min_us=600, max_us=2400) for ch in range(8)]
BACKOFF_MIN_S, BACKOFF_MAX_S, FAULT_AFTER_S = 0.05, 0.4, 1.0
HEARTBEAT_S, REPLY_TIMEOUT_S = 0.1, 0.05


class RecordingSink:
    def __init__(self):
        self.counts, self.events = Counter(), []

    def count(self, kind):
        self.counts[kind] += 1

    def note(self, t_s, kind, reason, **detail):
        self.counts[kind] += 1
        self.events.append(("fault_seen", reason, dict(detail, kind=kind)))

    def event(self, t_s, event, reason, level="warning", **detail):
        self.events.append((event, reason, detail))

    def named(self, event):
        return [(reason, detail) for e, reason, detail in self.events if e == event]


def health(name):
    return DeviceHealth(name, BACKOFF_MIN_S, BACKOFF_MAX_S, FAULT_AFTER_S)


def wait_for_reply(twin):
    twin.sync()
    time.sleep(0.02)  # the twin's reply crosses the pty


# ------------------------------------------------------------------------------------------- joint bus
@pytest.fixture
def bus_link(tmp_path):
    link = str(tmp_path / "maestro")
    with MaestroTwin(link_path=link, **ROBOT_BOARD) as twin:
        bus = MaestroJointBus(link, CALS, reply_timeout_s=REPLY_TIMEOUT_S)
        bus.open()
        sink = RecordingSink()
        yield JointBusSupervisor(bus, health("joints"), sink, HEARTBEAT_S, REPLY_TIMEOUT_S), twin, sink
        bus.close()


def test_heartbeat_collects_the_error_register_on_a_later_tick_and_reports_its_flags(bus_link):
    sup, twin, sink = bus_link
    assert sup.send(0.0, np.zeros(8))  # sends the targets and the query, without waiting
    wait_for_reply(twin)
    assert sup.send(0.02, np.zeros(8)) and not sink.events  # reply collected: register clear
    twin.raise_error(mp.ERR_SERIAL_CRC)
    assert sup.send(0.06, np.zeros(8))  # the next query is not due before heartbeat_s
    wait_for_reply(twin)
    assert sup.send(HEARTBEAT_S, np.full(8, 0.1))
    wait_for_reply(twin)
    assert sup.send(HEARTBEAT_S + 0.02, np.full(8, 0.1))
    assert sink.counts["joint_bus_serial_crc"] == 1
    (reason, detail), = sink.named("fault_seen")
    assert "serial_crc" in reason and detail["error_bits"] == mp.ERR_SERIAL_CRC and sup.health.ok


def test_unanswered_queries_lose_the_link_only_after_heartbeat_misses_in_a_row(bus_link):
    sup, twin, sink = bus_link
    twin.drop_replies = True
    t, step = 0.0, REPLY_TIMEOUT_S + 0.01
    results = []
    for _ in range(HEARTBEAT_MISSES + 1):
        results.append(sup.send(t, np.zeros(8)))
        t += step
    assert results == [True] * HEARTBEAT_MISSES + [False]
    assert sink.counts["joint_bus_heartbeat_missed"] == HEARTBEAT_MISSES and sink.counts["joint_bus_timeout"] == 1
    (reason, detail), = sink.named("device_fault")
    assert "Get Errors in a row unanswered" in reason and detail["device"] == "joints"
    lost_at = t - step
    twin.drop_replies = False
    assert sup.reconnect(lost_at + BACKOFF_MIN_S / 2, np.zeros(8)) is None  # backoff: no retry yet
    assert sup.health.retries == 0
    outage = sup.reconnect(lost_at + BACKOFF_MIN_S, np.zeros(8))
    assert outage == pytest.approx(BACKOFF_MIN_S) and sup.health.ok and sup.health.recoveries == 1
    assert sink.named("device_recovered")[0][1]["retries"] == 1


def test_an_unplugged_bus_is_reopened_once_it_is_back_and_given_up_on_after_its_limit(bus_link):
    sup, twin, sink = bus_link
    twin.unplug()
    assert not sup.send(0.0, np.zeros(8))
    assert sink.counts["joint_bus_disconnected"] == 1 and sup.health.needs_reopen
    assert sup.reconnect(BACKOFF_MIN_S, np.zeros(8)) is None  # still unplugged: the retry fails, backoff doubles
    assert sup.health.backoff_s == pytest.approx(2 * BACKOFF_MIN_S) and sup.give_up_reason(0.5) is None
    reason = sup.give_up_reason(FAULT_AFTER_S)
    assert reason.startswith("joint bus lost for 1.00 s (limit recovery.joint_bus_fault_after_s = 1.0 s)")
    twin.replug()
    assert sup.reconnect(FAULT_AFTER_S, np.full(8, 0.1)) == pytest.approx(FAULT_AFTER_S)
    twin.sync()
    assert np.allclose(twin.angles_rad(CALS), 0.1, atol=1e-3) and not sup.health.needs_reopen


def test_a_bus_without_split_queries_answers_the_poll_from_one_blocking_read():
    class Latched(FakeJoints):
        def get_errors(self):
            return 0x8

    bus = Latched()
    assert bus.poll_errors() is None
    bus.request_errors()
    assert bus.poll_errors() == 0x8 and bus.poll_errors() is None
    sink = RecordingSink()
    sup = JointBusSupervisor(bus, health("joints"), sink, HEARTBEAT_S, REPLY_TIMEOUT_S)
    assert sup.send(0.0, np.zeros(8)) and sup.send(0.02, np.zeros(8))
    assert sink.counts["joint_bus_bit3"] == 1  # decoded by the bus itself


# -------------------------------------------------------------------------------------------- pan axis
@pytest.fixture
def pan_link():
    with Ax12aTwin(servo_id=3) as twin:
        pan = Ax12aPanAxis(twin.port_path, servo_id=3, reply_timeout_s=0.05)
        pan.open()
        pan.torque(True)
        sink = RecordingSink()
        yield PanSupervisor(pan, health("pan"), sink), twin, sink
        pan.close()


def test_overload_is_retried_with_torque_switched_on_again(pan_link):
    sup, twin, sink = pan_link
    twin.fault_error_bits = ax.ERR_OVERLOAD
    assert sup.read_angle(0.0) is None
    assert not twin.torque_active  # the servo's alarm shutdown
    assert sink.counts["pan_overload"] == 1 and "overload" in sink.named("device_fault")[0][0]
    twin.fault_error_bits = 0
    assert sup.read_angle(BACKOFF_MIN_S / 2) is None and sup.health.retries == 0  # not due yet
    assert sup.read_angle(BACKOFF_MIN_S) == pytest.approx(0.0, abs=0.01)
    assert twin.torque_active and sup.health.ok and sink.named("device_recovered")


@pytest.mark.parametrize("bit, flag", [(ax.ERR_OVERHEATING, "overheating"), (ax.ERR_INPUT_VOLTAGE, "input_voltage")])
def test_the_axis_fatal_flags_propagate_at_once(pan_link, bit, flag):
    sup, twin, sink = pan_link
    assert flag in sup.pan.fatal_flags
    twin.fault_error_bits = bit
    with pytest.raises(ServoStatusError) as err:
        sup.read_angle(0.0)
    assert flag in err.value.flags and sink.counts[f"pan_{flag}"] == 1 and sup.health.ok


def test_a_silent_axis_is_retried_with_backoff_and_given_up_on_after_its_limit(pan_link):
    sup, twin, sink = pan_link
    twin.drop_replies = True
    assert sup.read_angle(0.0) is None and sink.counts["pan_timeout"] == 1
    before = twin.instructions_received
    sup.set_goal(0.01, 0.2, 1.0)
    assert twin.instructions_received == before  # no retry before the backoff
    assert sup.give_up_reason(FAULT_AFTER_S - 0.01) is None
    assert sup.give_up_reason(FAULT_AFTER_S).startswith("pan axis failing for 1.00 s (limit recovery.pan_fault_after_s")


# ---------------------------------------------------------------------------------------- frame screen
def frame(image, frame_id, t_s):
    return Frame(image=image, stamp_s=t_s, frame_id=frame_id)


def test_a_repeated_frame_is_dropped_until_the_camera_delivers_new_images():
    sink = RecordingSink()
    screen = FrameScreen(10.0, True, sink)
    rng = np.random.default_rng(0)
    a, b = (rng.integers(0, 255, (48, 64, 3), dtype=np.uint8) for _ in range(2))
    assert screen.screen(0.0, frame(a, 1, 0.0)) is not None
    assert screen.screen(0.1, frame(a.copy(), 2, 0.1)) is None and screen.screen(0.2, frame(a, 3, 0.2)) is None
    assert screen.frozen_frames == 2 and sink.counts["camera_frozen"] == 2
    assert screen.screen(0.3, frame(b, 4, 0.3)).frame_id == 4
    (reason, detail), = sink.named("fault_cleared")
    assert detail["kind"] == "camera_frozen" and "0.20 s frozen" in reason


def test_frozen_detection_off_passes_repeats_and_late_gaps_count_once():
    sink = RecordingSink()
    screen = FrameScreen(10.0, False, sink)
    image = np.zeros((8, 8, 3), dtype=np.uint8)
    assert screen.screen(0.0, frame(image, 1, 0.0)) is not None and screen.screen(0.1, frame(image, 2, 0.1))
    assert screen.screen(0.2, None) is None and sink.counts["camera_frame_late"] == 0  # 1 period: on time
    screen.screen(0.26, None)
    screen.screen(0.4, None)
    assert sink.counts["camera_frame_late"] == 1  # one gap, counted once
    screen.screen(0.5, frame(image, 3, 0.5))
    screen.screen(0.7, None)
    assert sink.counts["camera_frame_late"] == 2 and screen.frozen_frames == 0
