"""Detection beside the tick: the worker thread (firmware_py/localization/worker.py) and its lock-step twin
(sim_harness/lockstep_worker.py), on real frames through the real detector and estimator.

No timing is asserted: where the thread's progress matters the test holds the worker at a gate it opens itself.
"""
import threading

import pytest
import structlog

from firmware_py.controllers.gait_only import PlainGait
from firmware_py.daemon.clock import SimClock
from firmware_py.daemon.daemon import Daemon, Devices
from firmware_py.daemon.factory import build_localizer
from firmware_py.daemon.recorder import MemoryRecorder
from firmware_py.daemon.states import State
from firmware_py.localization.worker import LocalizationWorker, WorkerStopped
from sim_harness.compute_costs import CostModel
from sim_harness.lockstep_worker import LockstepWorker
from tests.daemon_fakes import FakeJoints, FakePan, SceneCamera, scene_config

WAIT_S = 60.0  # only ever reached when the worker is broken


def frames(cfg, n):
    """n frames of the still robot at the origin, one camera period apart."""
    clock = SimClock()
    cam = SceneCamera(cfg, FakePan(), clock.now)
    out = []
    for _ in range(n):
        out.append(cam.read_latest(0.0))
        clock.advance(cam.period)
    return out


class Gated:
    """A localiser whose locate waits at a gate the test opens (and records what it was asked)."""

    def __init__(self, inner, fail_on: int | None = None):
        self.inner, self.fail_on = inner, fail_on
        self.pan, self.asked = inner.pan, []
        self.gate, self.entered = threading.Semaphore(0), threading.Semaphore(0)

    def locate(self, frame, pan, followed_id, head_yaw_prior=None, stretch=None, prior=None):
        self.asked.append((frame.frame_id, pan, followed_id))
        self.entered.release()
        assert self.gate.acquire(timeout=WAIT_S)
        if frame.frame_id == self.fail_on:
            raise ZeroDivisionError("a bug in the pose solve")
        return self.inner.locate(frame, pan, followed_id, head_yaw_prior, stretch, prior)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def taken(worker, tries=int(WAIT_S / 0.01)):
    """exchange(None) until a result comes back (the worker finishes when the test let it)."""
    for _ in range(tries):
        got = worker.exchange(None, None)
        if got is not None:
            return got
        threading.Event().wait(0.01)
    raise AssertionError("no result from the worker")


def test_the_worker_locates_the_frames_the_inline_localiser_does(tmp_path):
    cfg = scene_config(tmp_path)
    fs = frames(cfg, 4)
    inline = build_localizer(cfg)
    worker = LocalizationWorker(build_localizer(cfg), SimClock().now)
    worker.start()
    try:
        for f in fs:
            expected = inline.exchange(f, 0.0)
            assert worker.exchange(f, 0.0) is None  # handed over: never a result for a frame on its own call
            got = taken(worker)
            assert got.frame is f and [d.id for d in got.detections] == [d.id for d in expected.detections] == [3]
            assert (got.fix.x_m, got.fix.y_m, got.fix.yaw_rad) == (expected.fix.x_m, expected.fix.y_m,
                                                                   expected.fix.yaw_rad)
        assert worker.last_detection_ids() == [3] and worker.pan.followed_id == inline.pan.followed_id == 3
        assert worker.handed_over == 4 and worker.dropped_stale == 0
    finally:
        worker.close()
        inline.close()


def test_the_worker_takes_the_newest_frame_and_drops_the_stale_ones(tmp_path):
    cfg = scene_config(tmp_path)
    f1, f2, f3 = frames(cfg, 3)
    gated = Gated(build_localizer(cfg))
    worker = LocalizationWorker(gated, SimClock().now)
    worker.start()
    try:
        worker.exchange(f1, 0.1)
        assert gated.entered.acquire(timeout=WAIT_S)  # busy with f1
        worker.exchange(f2, 0.2)
        worker.exchange(f3, 0.3)  # f2 never started: replaced by the newer f3
        gated.gate.release()
        assert taken(worker).frame is f1
        assert gated.entered.acquire(timeout=WAIT_S)
        gated.gate.release()
        assert taken(worker).frame is f3
        assert [a[:2] for a in gated.asked] == [(f1.frame_id, 0.1), (f3.frame_id, 0.3)]  # with its own pan angle
        assert worker.dropped_stale == 1 and worker.handed_over == 3
    finally:
        gated.gate.release(5)
        worker.close()


def test_an_error_on_the_worker_is_raised_on_the_loops_thread(tmp_path):
    cfg = scene_config(tmp_path)
    (f1,) = frames(cfg, 1)
    gated = Gated(build_localizer(cfg), fail_on=f1.frame_id)
    worker = LocalizationWorker(gated, SimClock().now)
    worker.start()
    try:
        worker.exchange(f1, 0.0)
        gated.gate.release()
        with pytest.raises(ZeroDivisionError, match="pose solve"):
            taken(worker)
    finally:
        worker.close()
    with pytest.raises(WorkerStopped):  # closed: the loop is told, not left without localisation silently
        worker.exchange(None, None)


def test_the_daemon_turns_a_worker_error_into_a_localisation_fault(tmp_path):
    cfg = scene_config(tmp_path)
    clock, pan, joints = SimClock(), FakePan(), FakeJoints()
    gated = Gated(build_localizer(cfg), fail_on=1)  # the first frame the camera delivers
    gated.gate.release(100)
    worker = LocalizationWorker(gated, clock.now)
    rec = MemoryRecorder()
    d = Daemon(cfg, Devices(SceneCamera(cfg, pan, clock.now), pan, joints), PlainGait(0.0), worker, clock, rec,
               structlog.get_logger("test"))
    d.open()
    try:
        for _ in range(round(WAIT_S / d.tick_period_s)):
            d.tick()
            if d.finished:
                break
            threading.Event().wait(0.005)  # the worker thread's turn (it has all the time it needs)
            clock.advance(d.tick_period_s)
    finally:
        worker.close()
    assert d.sm.state is State.SAFE and d.stats.faults == {"internal": 1} and d.exit_code == 1
    # the worker's traceback travels with the error: the fault names the stage and where it was raised
    assert d.sm.history[-2].reason.startswith("internal: localisation: ZeroDivisionError: a bug in the pose solve")


def test_the_lockstep_worker_delivers_after_k_times_the_modelled_cost(tmp_path):
    cfg = scene_config(tmp_path)
    fs = frames(cfg, 3)  # (their stamps do not matter here: the worker's clock does)
    clock = SimClock()
    costs = CostModel(10.0, 0.0, 0.0, 0.0, 5.0, 0.0, 0.0)  # 15 ms whenever a tag is found
    worker = LockstepWorker(build_localizer(cfg), clock.now, compute_scale=3.0, costs=costs)
    worker.start()
    try:
        assert worker.exchange(fs[0], 0.0) is None  # starts at t = 0, ready at 3 × 15 ms
        clock.advance(0.02)
        assert worker.exchange(fs[1], 0.0) is None  # waits: the worker is busy until 45 ms
        clock.advance(0.02)
        assert worker.exchange(fs[2], 0.0) is None  # replaces fs[1], still waiting at 40 ms
        clock.advance(0.02)
        got = worker.exchange(None, None)  # at 60 ms: fs[0] (45 ms) is ready; fs[2] started at 45, ready at 90
        assert got.frame is fs[0] and got.fix is not None
        clock.advance(0.02)
        assert worker.exchange(None, None) is None  # 80 ms
        clock.advance(0.02)
        assert worker.exchange(None, None).frame is fs[2]  # 100 ms
        assert worker.dropped_stale == 1 and worker.handed_over == 3
    finally:
        worker.close()
