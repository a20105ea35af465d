"""The loop's pacing (TickPacer) and the pan angle at a frame's exposure (PanHistory), on injected clocks."""
import time

import numpy as np
import pytest
import structlog

from firmware_py.controllers.gait_only import PlainGait
from firmware_py.daemon.clock import SimClock
from firmware_py.daemon.daemon import Daemon, Devices
from firmware_py.daemon.head_track import PanHistory
from firmware_py.daemon.recorder import MemoryRecorder
from firmware_py.daemon.timing import TickPacer
from tests.daemon_fakes import FakeJoints, FakePan, SceneCamera, scene_config


class ManualClock:
    """Time moves when the tick 'works' (advance) or the pacer sleeps; wakes `wake_late_s` late."""

    def __init__(self, wake_late_s=0.0):
        self.t, self.wake_late_s, self.sleeps = 0.0, wake_late_s, []

    def now(self):
        return self.t

    def sleep_until(self, t_s):
        self.sleeps.append(t_s)
        self.t = max(self.t, t_s + self.wake_late_s)


def test_pacer_keeps_absolute_deadlines_whatever_each_tick_takes():
    clk = ManualClock()
    pacer = TickPacer(0.02, clk.now, clk.sleep_until)
    pacer.start()
    for work_s in (0.001, 0.015, 0.007, 0.0, 0.019):
        clk.t += work_s
        pacer.wait()
    assert clk.sleeps == pytest.approx([0.02, 0.04, 0.06, 0.08, 0.10])  # no drift from the work times
    assert pacer.skipped == 0 and pacer.lateness.n == 5


def test_pacer_skips_an_overrun_slot_instead_of_bursting():
    clk = ManualClock()
    pacer = TickPacer(0.02, clk.now, clk.sleep_until)
    pacer.start()
    clk.t += 0.05  # one tick took 2.5 periods
    pacer.wait()  # no sleep: the next tick starts at once ...
    assert clk.sleeps == [] and pacer.skipped == 1
    clk.t += 0.001
    pacer.wait()  # ... and the schedule continues from there, not from the missed deadlines
    assert clk.sleeps == pytest.approx([0.07])


def test_pacer_reports_lateness_and_spins_the_last_stretch():
    clk = ManualClock(wake_late_s=0.0003)
    pacer = TickPacer(0.02, clk.now, clk.sleep_until)
    pacer.start()
    for _ in range(10):
        pacer.wait()
    assert pacer.lateness.percentile(50) == pytest.approx(0.3, abs=0.011)  # ms

    class Ticking(ManualClock):  # each reading of the clock takes 10 µs
        def now(self):
            self.t += 1e-5
            return self.t

    clk = Ticking(wake_late_s=0.0003)
    spin = TickPacer(0.02, clk.now, clk.sleep_until, spin_s=0.001)
    spin.start()
    start = clk.t
    late_ms = spin.wait()
    assert clk.sleeps == pytest.approx([start + 0.019])  # slept to 1 ms before the deadline, then polled
    assert late_ms < 0.05  # wall-clock ok: a ManualClock; on time to its resolution, though the sleep woke 0.3 ms late


def test_pan_history_interpolates_at_the_exposure_time():
    h = PanHistory(span_s=0.1)
    assert h.at(1.0) is None
    for k in range(10):
        h.add(0.02 * k, 0.1 * k)  # turning at 5 rad/s
    assert h.at(0.17) == pytest.approx(0.85)
    assert h.at(0.5) == pytest.approx(0.9)  # newer than the last reading: the last reading
    assert h.at(0.0) == pytest.approx(0.4)  # older than the span kept: the oldest kept (t = 0.08)


class TurningPan:
    """A pan that turns at 0.5 rad/s on the clock."""

    def __init__(self, clock):
        self.clock = clock

    def centre(self):
        return 0.0

    def sweep(self, elapsed_s, sweep_rad_s):
        return 0.5 * self.clock.now()  # the pan turns at 0.5 rad/s

    def command(self, *a):
        return 0.0

class SpyLocalizer:
    """Records the pan angle each frame is localised with."""

    def __init__(self, clock):
        self.pans = []
        self.pan = TurningPan(clock)

    def start(self):
        pass

    def exchange(self, frame, pan_rad, prior=None):
        if frame is not None:
            self.pans.append((frame.stamp_s, pan_rad))

    def last_detection_ids(self):
        return []

    def close(self):
        pass



def test_daemon_localises_with_the_pan_angle_at_exposure(tmp_path):
    """A frame arriving 40 ms after its exposure while the pan turns: the pose uses where the pan was."""
    cfg = scene_config(tmp_path)
    clock = SimClock()
    pan, joints = FakePan(), FakeJoints()

    class LateCamera(SceneCamera):
        def read_latest(self, timeout_s):
            f = super().read_latest(timeout_s)
            return None if f is None else type(f)(image=f.image, stamp_s=f.stamp_s - 0.04, frame_id=f.frame_id)

    loc = SpyLocalizer(clock)
    d = Daemon(cfg, Devices(LateCamera(cfg, pan, clock.now), pan, joints), PlainGait(0.0), loc, clock,
               MemoryRecorder(), structlog.get_logger("test"))
    d.open()
    for _ in range(200):
        d.tick()
        clock.advance(d.tick_period_s)
    late = [(s, p) for s, p in loc.pans if s > 1.0 and p != 0.0]
    assert late, loc.pans
    for stamp, pan_used in late:  # the pan read at each tick is the goal of the tick before (ideal servo)
        assert pan_used == pytest.approx(0.5 * (stamp - d.tick_period_s), abs=1e-6)
    assert np.all(np.diff([s for s, _ in loc.pans]) > 0)


class WaitingLocalizer(SpyLocalizer):
    """Each frame's exchange waits 20 ms (as on a device or another process) or spins 5 ms of this thread's CPU."""

    def __init__(self, clock, spin: bool):
        super().__init__(clock)
        self.spin = spin

    def exchange(self, frame, pan_rad, prior=None):
        if frame is None:
            return
        if self.spin:
            until = time.thread_time() + 0.005
            while time.thread_time() < until:
                pass
        else:
            time.sleep(0.02)


@pytest.mark.parametrize("spin", [False, True])
def test_tick_cpu_time_leaves_out_waiting(tmp_path, spin):
    """The tick's wall compute (the deadline's) holds a wait; its CPU time (tick_cpu_*: what a loaded machine's
    preemptions do not inflate) holds only what the tick's thread computed."""
    cfg = scene_config(tmp_path)
    clock = SimClock()
    pan, joints = FakePan(), FakeJoints()
    d = Daemon(cfg, Devices(SceneCamera(cfg, pan, clock.now), pan, joints), PlainGait(0.0),
               WaitingLocalizer(clock, spin), clock, MemoryRecorder(), structlog.get_logger("test"))
    d.open()
    for _ in range(30):
        d.tick()
        clock.advance(d.tick_period_s)
    wall, cpu = d.stats.compute, d.stats.compute_cpu
    assert cpu.n == wall.n == 30
    if spin:
        assert cpu.max_ms >= 5.0 and wall.max_ms >= 5.0  # wall-clock ok: lower bounds a busy machine only raises
    else:
        assert wall.max_ms >= 20.0  # wall-clock ok: a 20 ms sleep, a lower bound a busy machine only raises
        assert cpu.max_ms < 10.0  # the 20 ms asleep is not the tick's CPU (its own work: well under a ms)
