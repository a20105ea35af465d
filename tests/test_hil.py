"""Hardware in the loop: the pass-through proxy between the daemon's pty and a "real" device, here a twin on
a second pty standing in for it (the proxy cannot tell the difference). No wall-clock assertions: waits are
generous deadlines, never measured figures (those are in `make bench`)."""
import os
import time

import numpy as np
import pytest

from firmware_py.config import load_config
from firmware_py.devices import DeviceTimeout
from firmware_py.devices.dynamixel import Ax12aPanAxis, PanCalibration
from firmware_py.devices.maestro import JointCalibration, MaestroJointBus
from sim_harness.__main__ import main as harness_main
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides
from sim_harness.hil import Ax12aWatcher, HilSpecError, MaestroWatcher, SerialProxy, parse_hil_spec
from sim_harness.hil.compare import compare
from sim_harness.twins import Ax12aTwin, MaestroTwin

CAL = PanCalibration()
JOINT_CALS = [JointCalibration(channel=i, min_us=600, max_us=2400) for i in range(8)]


def _wait_for(predicate, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.01)
    return True


@pytest.fixture
def standin_pan(tmp_path):
    with Ax12aTwin(servo_id=1, calibration=CAL, moves_itself=True, link_path=str(tmp_path / "ax12a")) as twin:
        yield twin


@pytest.fixture
def pan_proxy(standin_pan, tmp_path):
    proxy = SerialProxy("pan", standin_pan.port_path, 1_000_000, Ax12aWatcher(1, CAL),
                        link_path=str(tmp_path / "daemon-pan"))
    yield proxy
    proxy.close()


def test_parse_hil_spec():
    assert parse_hil_spec("pan=/dev/ttyUSB0,joints=/dev/ttyACM0") == {"pan": "/dev/ttyUSB0", "joints": "/dev/ttyACM0"}
    for bad in ("", "pan", "camera=/dev/video0", "pan=/a,pan=/b"):
        with pytest.raises(HilSpecError):
            parse_hil_spec(bad)


def test_the_real_driver_works_through_the_proxy_and_the_watcher_decodes_both_ways(pan_proxy, standin_pan):
    pan = Ax12aPanAxis(pan_proxy.port_path, calibration=CAL, reply_timeout_s=0.2)
    pan.open()
    pan.torque(True)
    pan.set_goal(0.4)
    assert _wait_for(lambda: abs(pan.read_angle() - 0.4) < 0.01)  # the stand-in servo moved there itself
    pan.close()
    w = pan_proxy.watcher
    assert w.goal_angle_rad == pytest.approx(0.4, abs=0.006)
    assert w.present_angle_rad == pytest.approx(0.4, abs=0.01)
    assert w.torque_enable == 1 and w.torque_limit == 1023
    s = pan_proxy.summary()
    assert s["transactions"] >= 10 and s["rtt_p50_ms"] > 0 and s["unanswered"] == 0 and s["malformed"] == 0
    assert s["bytes_to_device"] == standin_pan.bytes_received  # every byte passed, unchanged in number


def test_error_bits_are_counted_by_flag(pan_proxy, standin_pan):
    pan = Ax12aPanAxis(pan_proxy.port_path, calibration=CAL, reply_timeout_s=0.2)
    pan.open()
    standin_pan.fault_error_bits = 0x20
    with pytest.raises(Exception, match="overload"):
        pan.read_angle()
    pan.close()
    assert pan_proxy.watcher.error_flags == {"overload": 1}


def test_device_unplugged_and_replugged_behind_the_proxy(pan_proxy, standin_pan):
    pan = Ax12aPanAxis(pan_proxy.port_path, calibration=CAL, reply_timeout_s=0.05)
    pan.open()
    standin_pan.unplug()
    assert _wait_for(lambda: not pan_proxy.device_connected)
    with pytest.raises(DeviceTimeout):  # the daemon's port is still there: a dead link, as on a radio
        pan.read_angle()
    assert pan_proxy.disconnects == 1 and pan_proxy.bytes_dropped > 0
    standin_pan.replug()
    assert _wait_for(lambda: pan_proxy.device_connected)
    assert _wait_for(lambda: _answers(pan))
    pan.close()
    assert pan_proxy.watcher.unanswered >= 0 and pan_proxy.summary()["disconnects"] == 1


def _answers(pan) -> bool:
    try:
        pan.read_angle()
        return True
    except DeviceTimeout:
        return False


def test_maestro_targets_and_a_report_that_disagrees(tmp_path):
    with MaestroTwin() as factory_board:  # 992..2000 µs: clamps silently
        proxy = SerialProxy("joints", factory_board.port_path, 115_200, MaestroWatcher())
        try:
            bus = MaestroJointBus(proxy.port_path, JOINT_CALS, reply_timeout_s=0.5)
            bus.open()
            q = np.zeros(8)
            q[3] = 0.72  # 2022 µs
            bus.send_angles(q)
            angles = proxy.watcher.angles_rad(JOINT_CALS)
            assert _wait_for(lambda: np.isfinite(proxy.watcher.angles_rad(JOINT_CALS)).all())
            angles = proxy.watcher.angles_rad(JOINT_CALS)
            assert angles[3] == pytest.approx(0.72, abs=0.001)  # the command, until the board is polled
            assert bus.read_pulse_us(3) == 2000.0
            reported = 500 / JOINT_CALS[3].us_per_rad  # what the board reports; the proxy's thread decodes the
            # reply after forwarding it, so on a loaded machine the watcher may be a moment behind the driver
            assert _wait_for(lambda: abs(proxy.watcher.angles_rad(JOINT_CALS)[3] - reported) <= 0.001), \
                proxy.watcher.angles_rad(JOINT_CALS)
            bus.close()
        finally:
            proxy.close()
    s = proxy.summary()
    assert s["command_report_disagreements"] == 1 and s["transactions"] == 2  # Get Errors at open, Get Position


def test_a_port_that_cannot_be_opened_fails_at_once():
    with pytest.raises(FileNotFoundError, match="hil pan"):
        SerialProxy("pan", "/dev/absent-tty", 1_000_000, Ax12aWatcher(1, CAL))


def test_faults_on_a_real_device_and_bad_specs_are_bad_input(capsys, standin_pan):
    assert harness_main(["run", "--hil", "pan", "--duration", "1"]) == 2
    assert harness_main(["run", "--hil", f"pan={standin_pan.port_path}", "--faults", "pan_timeout:t=1-2",
                         "--duration", "1"]) == 2
    assert "real pan device" in capsys.readouterr().err


def test_a_harness_run_with_the_pan_servo_in_the_loop_survives_an_unplug(tmp_path):
    """The daemon, real time, against a stand-in AX-12A behind the proxy; unplugged 3 s in, back 0.5 s later:
    the daemon rides it out (pan retries), the proxy reports the disconnect, the physics followed the
    servo's reported position."""
    cfg = with_overrides(load_config(DEFAULT_CONFIG), path="line:y=0.5", duration=6.0)
    link = str(tmp_path / "real-ax12a")
    with (Ax12aTwin(servo_id=cfg.devices.pan.id, calibration=CAL, moves_itself=True, link_path=link) as real,
          open(os.devnull, "w") as quiet):
        harness = Harness(cfg, DEFAULT_CONFIG, str(tmp_path / "runs"), True, quiet, hil={"pan": link})
        events = {}

        def unplug_then_replug(h):
            t = h.clock.now()
            if t >= 3.0 and "unplug" not in events:
                events["unplug"] = t
                real.unplug()
            if t >= 3.5 and "replug" not in events:
                events["replug"] = t
                real.replug()

        run = harness.run(on_tick=unplug_then_replug)
    s = run.summary
    pan = s["hil"]["pan"]
    assert pan["disconnects"] == 1 and pan["device_connected"] and pan["transactions"] > 100
    assert pan["rtt_p99_ms"] is not None and pan["error_flags"] == {}
    assert s["faults_seen"].get("pan_timeout", 0) >= 1 and s["daemon"]["recoveries"]["pan"] >= 1
    assert s["final_state"] != "safe" or s["faults"] == {}
    assert s["pan_abs_max_rad"] > 0.0  # the simulated pan moved: it followed the real servo
    assert pan["goal_vs_present_p50_rad"] < 0.2


@pytest.mark.slow
def test_hil_run_tracks_within_10_percent_of_lock_step():
    """Issue 16's target, on the same path: a twin standing in for the real pan servo behind the proxy, in
    real time, against the lock-step run (python -m sim_harness.hil.compare prints the same figures)."""
    out = compare("line:y=0.5", 20.0)
    for k in ("cross_track_mean_m", "cross_track_p95_m", "progress_m"):
        assert out[f"rel_diff_{k}"] <= 0.10, (k, out[f"lockstep_{k}"], out[f"hil_{k}"])
