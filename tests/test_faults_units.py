"""Fault injection below the harness: the spec parser, the CLI's exit code, the Maestro's CRC mode in driver
and twin, replugging a twin, byte corruption, the AX twin's packet timeout, the camera twin's hooks, and the
daemon's frozen-camera rule with in-process fakes."""
import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import serial

from firmware_py.devices.base import DeviceConfigError, DeviceDisconnected, DeviceNotFound
from firmware_py.devices.maestro import JointCalibration, MaestroJointBus
from firmware_py.devices.maestro import protocol as mp
from sim_harness.faults import KINDS, FaultSpecError, parse_faults
from sim_harness.twins import Ax12aTwin, MaestroTwin
from sim_harness.twins.ax12a_wire import INST_PING, instruction_packet
from sim_harness.twins.maestro_twin import ROBOT_BOARD

REPO = Path(__file__).resolve().parents[1]
CALS = [JointCalibration(ch, min_us=600, max_us=2400) for ch in range(8)]


# ---------------------------------------------------------------------------------------------- the spec
def test_design_example_parses():
    faults = parse_faults("camera_drop:rate=0.3;marker_occlusion:t=10-13;joint_bus_timeout:t=20-20.5;policy_nan:t=30")
    assert [f.kind for f in faults] == ["camera_drop", "marker_occlusion", "joint_bus_timeout", "policy_nan"]
    drop, occ, bus, nan = faults
    assert (bus.t0_s, bus.t1_s, bus.point) == (20.0, 20.5, False)
    assert drop.rate == 0.3 and drop.active(0.0) and drop.active(1e5)
    assert (occ.t0_s, occ.t1_s) == (10.0, 13.0) and occ.active(12.99) and not occ.active(13.0)
    assert nan.point and nan.t0_s == 30.0
    assert parse_faults("") == [] and parse_faults(" ; ") == []


def test_every_kind_parses():
    spec = ("camera_drop:rate=0.1,t=1-2;camera_freeze:t=1-2;marker_occlusion:t=1-2,id=3;pan_timeout:t=1-2;"
            "pan_corrupt:rate=0.01;pan_error:bit=overload,t=4;joint_bus_timeout:t=1-2;joint_bus_corrupt:rate=0.02;"
            "joint_bus_unplug:t=1-2;pan_unplug:t=1-2;policy_nan:t=3;overrun:t=1-2,ms=30;bug:stage=gait,t=3")
    assert {f.kind for f in parse_faults(spec)} == set(KINDS)


@pytest.mark.parametrize("spec, says", [
    ("camera_dorp:rate=0.3", "unknown fault kind 'camera_dorp' (accepted: camera_drop, camera_freeze"),
    ("camera_drop:rat=0.3", "unknown key 'rat' for camera_drop (accepted: rate, t)"),
    ("camera_drop", "camera_drop needs rate="),
    ("camera_drop:rate=1.5", "rate='1.5': expected a number in [0.0, 1.0]"),
    ("camera_drop:rate", "'rate': expected key=value"),
    ("marker_occlusion:t=13-10", "END must be after START"),
    ("marker_occlusion:t=10", "marker_occlusion needs an interval t=START-END"),
    ("pan_error:bit=smoke,t=3", "bit='smoke': expected one of overload, overheat, voltage"),
    ("bug:stage=brain,t=3", "stage='brain': expected one of frame_read, localisation, controller, gait"),
    ("overrun:t=1-2", "overrun needs ms="),
    ("policy_nan:t=soon", "t='soon': expected a number"),
])
def test_bad_spec_is_one_line_naming_the_part_and_what_is_accepted(spec, says):
    with pytest.raises(FaultSpecError) as err:
        parse_faults(f"camera_freeze:t=1-2;{spec}")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"--faults: {spec!r}: ") and says in msg


def test_cli_bad_fault_spec_exits_2_with_one_line():
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL="egl")
    p = subprocess.run([sys.executable, "-m", "sim_harness", "run", "--faults", "joint_bus_timeout:t=5",
                        "--duration", "1", "--json"], capture_output=True, text=True, env=env, cwd=REPO, timeout=120,
                       check=False)
    assert p.returncode == 2 and p.stdout == ""
    lines = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert lines == ["error: --faults: 'joint_bus_timeout:t=5': joint_bus_timeout needs an interval t=START-END"]


# ------------------------------------------------------------------------------------------ Maestro CRC
def test_crc7_matches_the_guide():
    assert mp.crc7(bytes([0x83, 0x01])) == 0x17  # Maestro guide, 5.d
    assert mp.crc7(bytes([0xAA, 0x01, 0x10, 0x00])) == 0x6B  # Pololu forum: CRC over the whole packet
    assert mp.with_crc(bytes([0x83, 0x01])) == bytes([0x83, 0x01, 0x17])


@pytest.fixture
def crc_bus():
    with MaestroTwin(crc_enabled=True, **ROBOT_BOARD) as twin:
        bus = MaestroJointBus(twin.port_path, CALS, crc=True)
        bus.open()
        yield bus, twin
        bus.close()


def test_crc_mode_driver_and_twin_agree(crc_bus):
    bus, twin = crc_bus
    bus.send_angles(np.full(8, 0.2))
    twin.sync()
    assert np.allclose(twin.angles_rad(CALS), 0.2, atol=1e-3)
    assert bus.get_errors() == 0 and twin.crc_errors == 0


def test_crc_mode_rejects_a_corrupted_frame_and_flags_it(crc_bus):
    bus, twin = crc_bus
    bus.send_angles(np.zeros(8))
    twin.sync()
    before = list(twin.targets_quarter_us)
    frame = bytearray(mp.with_crc(mp.set_multiple_targets(0, [7000] * 8)))
    frame[5] ^= 0x04  # one bit flipped in a target byte: still a valid-looking data byte
    with serial.Serial(twin.port_path, 115200, timeout=0.2) as raw:
        raw.write(bytes(frame))
    twin.sync()
    assert twin.targets_quarter_us == before  # nothing moved
    assert bus.get_errors() & mp.ERR_SERIAL_CRC and twin.crc_errors == 1


def test_crc_setting_that_does_not_match_the_board_fails_open_with_a_hint():
    with (MaestroTwin(crc_enabled=False, **ROBOT_BOARD) as twin,
          pytest.raises(DeviceConfigError, match="is 'Enable CRC' set on the board")):
        MaestroJointBus(twin.port_path, CALS, crc=True).open()
    with (MaestroTwin(crc_enabled=True, **ROBOT_BOARD) as twin,
          pytest.raises(DeviceNotFound, match=r"set devices\.joints\.crc: true")):
        MaestroJointBus(twin.port_path, CALS, crc=False, reply_timeout_s=0.05).open()


@pytest.mark.parametrize("crc", [True, False])
def test_corrupted_bytes_never_move_a_servo_with_crc_and_do_without(crc):
    rng = np.random.default_rng(1)
    with MaestroTwin(crc_enabled=crc, **ROBOT_BOARD) as twin:
        bus = MaestroJointBus(twin.port_path, CALS, crc=crc)
        bus.open()
        twin.corrupt_rx_rate = 0.03
        sent, wrong = set(), 0
        for _ in range(300):
            q = rng.uniform(-0.8, 0.8, 8)
            bus.send_angles(q)
            twin.sync()
            sent.add(tuple(round(c.pulse_us(a) * 4) for c, a in zip(CALS, q)))
            applied = tuple(twin.targets_quarter_us[:8])
            wrong += applied not in sent and 0 not in applied
        bus.close()
    assert twin.bytes_corrupted > 50
    if crc:
        assert wrong == 0 and twin.crc_errors > 10
    else:
        assert wrong > 5  # why CRC mode is on: without it, a flipped bit is a wrong joint angle


def test_corruption_is_seeded_and_reproducible():
    out = []
    for _ in range(2):
        with MaestroTwin(**ROBOT_BOARD) as twin:
            twin.rng.seed(42)
            twin.corrupt_rx_rate = 0.2
            with serial.Serial(twin.port_path, 115200, timeout=0.2) as raw:
                for _ in range(20):
                    raw.write(mp.set_multiple_targets(0, [6000] * 8))
                    twin.sync()
            out.append((twin.bytes_corrupted, list(twin.targets_quarter_us), twin.error_bits))
    assert out[0] == out[1] and out[0][0] > 0


# ----------------------------------------------------------------------------------------------- replug
def test_unplug_then_replug_behind_the_same_link(tmp_path):
    link = str(tmp_path / "maestro")
    with MaestroTwin(link_path=link, **ROBOT_BOARD) as twin:
        bus = MaestroJointBus(link, CALS)
        bus.open()
        twin.unplug()
        assert not os.path.lexists(link)
        with pytest.raises(DeviceDisconnected):
            bus.send_angles(np.zeros(8))
        bus.close()
        with pytest.raises(DeviceNotFound):
            bus.open()
        twin.replug()
        assert os.path.realpath(link) == twin.tty_path  # a new pty (its number may be reused) behind the link
        bus.open()
        bus.send_angles(np.full(8, 0.1))
        twin.sync()
        assert np.allclose(twin.angles_rad(CALS), 0.1, atol=1e-3)
        bus.close()


def test_ax12a_twin_gives_up_an_incomplete_packet():
    with Ax12aTwin(check_baud=False) as twin, serial.Serial(twin.port_path, 1_000_000, timeout=0.2) as port:
        port.write(b"\xff\xff\x01\xf0\x03\x1e")  # a header whose length byte was corrupted to 240
        twin.sync()
        time.sleep(0.08)
        port.write(instruction_packet(1, INST_PING))
        reply = port.read(6)
        assert reply[:2] == b"\xff\xff" and reply[2] == 1  # the PING is answered, not swallowed


# ------------------------------------------------------------------------------------------------ camera
@pytest.fixture(scope="module")
def camera():
    import mujoco
    import yaml

    from sim_harness import model as sim
    from sim_harness.twins.camera import RenderedCamera

    with open(REPO / "firmware_py/configs/markers_arena.yaml") as fh:
        m = sim.build_model(yaml.safe_load(fh))
    d = mujoco.MjData(m)
    idx = sim.SnakeIndex.of(m)
    sim.reset(m, d, idx, 0.0, 0.0, 0.0)
    t = [0.0]
    cam = RenderedCamera(m, d, idx.camera, 320, 240, 10, lambda: t[0])
    cam.open()

    def grab():
        cam.capture()
        t[0] += 0.1
        return cam.read_latest(0.0)

    yield cam, grab
    cam.close()


def test_camera_noise_freeze_and_occlusion(camera):
    cam, grab = camera
    a, b = grab(), grab()
    assert a.frame_id + 1 == b.frame_id and not np.array_equal(a.image, b.image)  # a still scene, new noise
    assert np.max(np.abs(a.image.astype(int) - b.image)) <= 1  # ... in the least significant bit only
    cam.frozen = True
    c, d = grab(), grab()
    assert np.array_equal(c.image, d.image) and d.frame_id == c.frame_id + 1  # frozen: bit for bit
    cam.frozen = False
    seen = grab().image.astype(int)
    cam.occlude()
    hidden = grab().image.astype(int)
    cam.unocclude()
    back = grab().image.astype(int)
    assert np.count_nonzero(np.abs(seen - hidden) > 40) > 100  # the tags' black squares are gone
    assert np.max(np.abs(seen - back)) <= 1  # and back: only the noise differs
    cam.drop_frames = True
    assert grab() is None
    cam.drop_frames = False


# ------------------------------------------------------------------------------------- daemon with fakes
def test_daemon_treats_identical_frames_as_no_frame(tmp_path):
    from firmware_py.daemon.states import State
    from tests.test_daemon import make, run_for

    d, clock, cam, _pan, joints, rec = make(tmp_path)
    # The scene is a still robot while the daemon predicts the gait's motion: after the freeze the search
    # starts where the prediction puts the board, off the still scene's, and comes round to it (a full sweep
    # at 1 rad/s): time for that, not the fake's 1 s
    d.cfg = d.cfg.replace(startup=dataclasses.replace(d.cfg.startup, acquire_timeout_s=8.0))
    run_for(d, clock, 2.0)
    assert d.sm.state == State.FOLLOW
    cam.frozen = True
    run_for(d, clock, d.cfg.localization.fix_stop_after_s + 0.2)
    assert d.sm.state == State.ACQUIRE and np.all(joints.sent[-1] == 0)
    assert d.summary()["frozen_frames"] >= 15 and d.summary()["faults_seen"]["camera_frozen"] >= 15
    assert rec.faults[0]["event"] == "fault_seen" and rec.faults[0]["kind"] == "camera_frozen"
    cam.frozen = False
    for _ in range(8 * round(d.cfg.rates.tick_hz)):
        if d.sm.state == State.FOLLOW:
            break
        run_for(d, clock, 1.0 / d.cfg.rates.tick_hz)
    assert d.sm.state == State.FOLLOW and any(f["event"] == "fault_cleared" for f in rec.faults)
