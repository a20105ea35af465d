"""Localisation beside the control loop: detection and the marker pose on a worker thread, never in the tick.

The loop hands each new frame over with the pan angle at its exposure and the board the pan follows
(`exchange`), and takes the newest finished result back on the same call; it never waits. One frame at a
time: a frame handed over while the worker is busy waits in a single slot, and a newer one replaces it
(the stale one is dropped, counted in `dropped_stale`): the worker always starts on the newest frame.

Why a thread and not a process: pupil-apriltags calls its C library through ctypes.CDLL and OpenCV's calls
release the GIL too, so the detection's C (two thirds of its time) runs beside the tick; the pose solve is
numpy-heavy Python that holds the GIL, in slices of the interpreter's switch interval (the daemon sets it:
`rates.gil_switch_ms`). docs/performance.md has the measurement.

Threads: `locate` (the detector and estimator) runs only on the worker's thread; `Localizer.take` (the pan's
owner, the last detections) only on the loop's, inside `exchange`. A result carries the exception the
worker met; `exchange` raises it on the loop's thread, where the daemon's last line of defence turns it
into a fault of the `localisation` stage. A worker that stopped is an error there too; one that hangs (in
C) leaves the fix to age, and the loss-of-fix rules stop the robot.

Placement: the thread pins itself to `cpus` (the config's localization.worker_cpus; the detector's own
threads, started by its first detection, inherit them) and runs at the normal policy even when the loop
runs SCHED_FIFO (systemd/snake-controller.service.d/realtime.conf.example).
"""
from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from firmware_py.compute_scale import ComputeStretch

from .estimator import GateStats, PosePrior
from .localizer import Frame, Localizer, Located

START_TIMEOUT_S = 30.0  # the warm-up (a synthetic full scan and solve) takes well under a second
STOP_TIMEOUT_S = 2.0


class WorkerStopped(RuntimeError):
    """The worker thread is gone (it cannot be, short of a bug in it): the loop has no localisation."""


@dataclass(frozen=True)
class Job:
    frame: object  # firmware_py.devices.base.Frame
    pan_rad: float  # the pan at the frame's exposure (the loop's pan history)
    followed_id: int | None  # the board the pan followed when the frame was handed over
    handed_over_s: float  # on the injected clock
    prior: PosePrior | None = None  # the loop's prediction of the head at the exposure (the fix gate)


def place_thread(cpus: Sequence[int]) -> str:
    """Pin the calling thread to `cpus` (none: leave it where it may run) at the normal scheduling policy; a
    line saying where it runs, or why it could not be placed (the robot carries on unpinned)."""
    notes = []
    try:
        if os.sched_getscheduler(0) != os.SCHED_OTHER:  # 0: this thread (Linux)
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except (OSError, AttributeError) as exc:
        notes.append(f"scheduling policy kept ({exc})")
    if cpus:
        try:
            os.sched_setaffinity(0, set(cpus))
        except (OSError, ValueError) as exc:
            notes.append(f"not pinned to cpus {sorted(cpus)} ({exc})")
    where = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    return "; ".join([f"cpus {where}", *notes])


class LocalizerFront:
    """What a worker (this thread, or the harness's lock-step one) passes through from the localiser it runs:
    the pan's owner and what the loop reads back; written once for both."""

    def __init__(self, localizer: Localizer):
        self.localizer, self.pan = localizer, localizer.pan
        self.handed_over = self.dropped_stale = 0
        self.last_job: Job | None = None  # the job of the last result the loop took

    @property
    def last_detections(self) -> list:
        return self.localizer.last_detections

    def last_detection_ids(self) -> list[int]:
        return self.localizer.last_detection_ids()

    @property
    def gate(self) -> GateStats:
        """The fix gate's counts (the localiser's estimator, on the worker's side: read them as a summary)."""
        return self.localizer.gate


class LocalizationWorker(LocalizerFront):
    """The daemon's Localizer seam (firmware_py/daemon/seams.py) with the work on a thread; see the module."""

    def __init__(self, localizer: Localizer, clock_now: Callable[[], float], compute_scale: float = 1.0,
                 cpus: Sequence[int] = ()):
        super().__init__(localizer)
        self.clock_now = clock_now
        self.stretch = ComputeStretch(compute_scale)  # K× the worker's stages (compute_scale.py)
        self.cpus = tuple(cpus)
        self._cond = threading.Condition()
        self._job: Job | None = None
        self._done: list[tuple[Job, Located | Exception]] = []
        self._stop = False
        self._thread: threading.Thread | None = None
        self._start_error: BaseException | None = None
        self.placement = ""  # where the thread runs (place_thread)

    # ------------------------------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        """Start the thread; returns once it is placed and warmed up (raises what the warm-up raised)."""
        if self._thread is not None:
            return
        ready = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(ready,), name="localisation-worker", daemon=True)
        self._thread.start()
        if not ready.wait(START_TIMEOUT_S):
            raise WorkerStopped(f"localisation worker not ready within {START_TIMEOUT_S:.0f} s")
        if self._start_error is not None:
            raise self._start_error

    def close(self) -> None:
        """Stop the thread; the detector is freed only once it has stopped (never under a running detection)."""
        with self._cond:
            self._stop = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(STOP_TIMEOUT_S)
            if self._thread.is_alive():
                return  # stuck in C: leave the detector to the process's exit
        self.localizer.close()

    # --------------------------------------------------------------------------------------- the loop's side
    def exchange(self, frame: Frame | None, pan_angle_at_capture_rad: float | None,
                 prior: PosePrior | None = None) -> Located | None:
        """Hand this frame over (None: no new frame) and take the newest result finished since the last call
        (None: none). Never waits for the worker; raises the error a result carries."""
        if self._thread is None:
            raise WorkerStopped("localisation worker not started")
        with self._cond:
            if frame is not None:
                self.handed_over += 1
                self.dropped_stale += self._job is not None
                self._job = Job(frame, float(pan_angle_at_capture_rad), self.pan.followed_id, self.clock_now(), prior)
                self._cond.notify()
            done, self._done = self._done, []
        if not done:
            if not self._thread.is_alive():
                raise WorkerStopped("localisation worker thread stopped")
            return None
        for _, result in done:
            if isinstance(result, Exception):
                raise result
        self.last_job = done[-1][0]
        return self.localizer.take(done[-1][1])  # the newest; an older one finished in the same tick is superseded

    # -------------------------------------------------------------------------------------- the worker's side
    def _run(self, ready: threading.Event) -> None:
        try:
            self.placement = place_thread(self.cpus)
            self.localizer.warm_up()  # here: the detector's thread pool is created on (and inherits) this thread
        except Exception as exc:  # noqa: BLE001 - reported by start(), on the loop's thread
            self._start_error = exc
        ready.set()
        if self._start_error is not None:
            return
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._job is not None or self._stop)
                if self._stop:
                    return
                job, self._job = self._job, None
            try:
                result: Located | Exception = self.localizer.locate(job.frame, job.pan_rad, job.followed_id,
                                                                    stretch=self.stretch, prior=job.prior)
            except Exception as exc:  # noqa: BLE001 - the loop raises it as a fault of the localisation stage
                result = exc
            with self._cond:
                self._done.append((job, result))
