"""The compute scale (firmware_py/compute_scale.py): each stage stretched to K× its own time, the CPU held the way
the stage holds it. Asserted on injected clocks and on what other threads could do meanwhile, never on how long
anything took."""
import sys
import threading

import pytest
import structlog

from firmware_py.compute_scale import ComputeStretch, spin_holding_gil, spin_releasing_gil
from firmware_py.controllers.gait_only import PlainGait
from firmware_py.daemon.clock import SimClock
from firmware_py.daemon.daemon import Daemon, Devices
from firmware_py.daemon.factory import build_localizer
from firmware_py.daemon.recorder import MemoryRecorder
from tests.daemon_fakes import FakeJoints, FakePan, SceneCamera, scene_config


class FakePerf:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_each_stage_is_stretched_to_k_times_its_own_time():
    perf, spun = FakePerf(), []

    def spin(s):
        spun.append(round(s, 9))
        perf.t += s

    stretch = ComputeStretch(4.0, perf, spin)
    stretch.mark()  # outside start…stop: nothing
    stretch.start()
    perf.t += 0.002
    stretch.mark()  # a 2 ms stage: 6 ms more
    perf.t += 0.001
    stretch.stop()  # the last one, 1 ms: 3 ms more; the spin before it is not counted as its time
    stretch.mark()
    assert spun == [0.006, 0.003] and stretch.spun_s == pytest.approx(0.009)


def test_k_1_stretches_nothing_and_k_below_1_is_refused():
    perf = FakePerf()
    stretch = ComputeStretch(1.0, perf, lambda s: pytest.fail("spun at K = 1"))
    stretch.start()
    perf.t += 0.5
    stretch.stop()
    stretch.stretch(0.5)
    assert stretch.spun_s == 0.0
    for bad in (0.5, float("nan")):
        with pytest.raises(ValueError, match="compute scale"):
            ComputeStretch(bad)


SPIN_SWITCH_INTERVAL_S = 3.0


@pytest.mark.parametrize(("spin", "others_run"), [(spin_releasing_gil, True), (spin_holding_gil, False)])
def test_a_c_stage_spins_without_the_gil_and_a_python_stage_with_it(spin, others_run):
    """Another thread runs Python during a spin that releases the GIL (as beside pupil-apriltags' C), and does
    not during one that holds it (as beside the pose solve), the interpreter's forced switches put off."""
    counted, started, stop = [0], threading.Event(), threading.Event()

    def count():
        started.set()
        while not stop.is_set():
            counted[0] += 1

    old = sys.getswitchinterval()
    # A spin holding the GIL: no forced hand-over during it (0.1 s of CPU, well under the interval of wall time
    # even on a loaded machine); set before the other thread starts, so its wait for the GIL already counts the
    # long interval (set after, a wait begun at the default 5 ms would still force a switch). A spin releasing
    # it keeps the default: each of its C calls takes the GIL back, which a long interval would delay.
    if not others_run:
        sys.setswitchinterval(SPIN_SWITCH_INTERVAL_S)
    other = threading.Thread(target=count)
    try:
        other.start()
        started.wait()
        before = counted[0]
        spin(0.1)
        during = counted[0] - before
    finally:
        sys.setswitchinterval(old)
        stop.set()
        other.join()
    assert (during > 0) is others_run


def test_the_daemon_stretches_its_tick(tmp_path):
    """Over a run at K = 3 the tick's compute holds at least the spin and the stages it stretched (1.5× the
    spin); at K = 1 nothing is spun."""
    cfg = scene_config(tmp_path)
    spun = {}
    for k in (1.0, 3.0):
        clock, pan, joints = SimClock(), FakePan(), FakeJoints()
        d = Daemon(cfg, Devices(SceneCamera(cfg, pan, clock.now), pan, joints), PlainGait(0.0), build_localizer(cfg),
                   clock, MemoryRecorder(), structlog.get_logger("test"), compute_scale=k)
        d.open()
        for _ in range(40):
            d.tick()
            clock.advance(d.tick_period_s)
        compute_s = sum(r["timing"]["compute_ms"] for r in d.rec.ticks) * 1e-3
        spun[k] = (d.stretch.spun_s, compute_s)
        d.loc.close()
    assert spun[1.0][0] == 0.0
    spun_s, compute_s = spun[3.0]
    assert spun_s > 0.0 and compute_s >= 1.5 * spun_s
