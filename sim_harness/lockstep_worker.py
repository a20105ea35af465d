"""The localisation worker in lock-step: the same hand-over as the robot's worker thread, on the simulated clock,
with each result appearing after a modelled compute time, so that runs stay reproducible.

On the robot (and under `--realtime`) the worker is a thread (firmware_py/localization/worker.py): a frame
handed over while it is busy waits in one slot, a newer one replaces it, and a result is taken by the first
tick after it is finished. Here the same happens on the simulated clock: a job starts when the worker is free
(at its hand-over, or when the job before finishes), and its result is ready K × the modelled cost later
(`--compute-scale K`; the cost model is sim_harness/compute_costs.py, a fit measured by the bench, fixed in
sim_harness/configs/compute_costs.json, so the timing does not vary from run to run). The work itself runs
in the harness between ticks (`advance`), never inside the daemon's tick, as the thread runs beside it.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from firmware_py.localization.estimator import PosePrior
from firmware_py.localization.localizer import Localizer, Located
from firmware_py.localization.worker import Job, LocalizerFront
from sim_harness.compute_costs import CostModel


@dataclass
class _Run:
    job: Job
    start_s: float
    result: Located | Exception | None = None
    ready_s: float = 0.0


class LockstepWorker(LocalizerFront):
    """The daemon's Localizer seam, as the worker thread behaves, on the simulated clock; see the module."""

    def __init__(self, localizer: Localizer, clock_now: Callable[[], float], compute_scale: float,
                 costs: CostModel):
        super().__init__(localizer)
        self.clock_now = clock_now
        self.scale, self.costs = float(compute_scale), costs
        self._running: _Run | None = None
        self._pending: Job | None = None
        self._ready: list[_Run] = []
        self.placement = "lock-step (modelled)"

    def start(self) -> None:
        self.localizer.warm_up()

    def close(self) -> None:
        self.localizer.close()

    def exchange(self, frame, pan_angle_at_capture_rad: float | None,
                 prior: PosePrior | None = None) -> Located | None:
        """As LocalizationWorker.exchange: hand the frame over, take the newest result ready by now."""
        now = self.clock_now()
        self.advance(now)  # the harness has done it before the tick; tests without a harness rely on this
        if frame is not None:
            self.handed_over += 1
            job = Job(frame, float(pan_angle_at_capture_rad), self.pan.followed_id, now, prior)
            if self._running is None:
                self._running = _Run(job, now)
            else:
                self.dropped_stale += self._pending is not None
                self._pending = job
        done, self._ready = self._ready, []
        if not done:
            return None
        for run in done:
            if isinstance(run.result, Exception):
                raise run.result
        self.last_job = done[-1].job
        return self.localizer.take(done[-1].result)

    def advance(self, now_s: float) -> None:
        """Do the work the worker would have done by now_s: compute the running job (here, between ticks), and
        while it is ready by now_s, publish it and start the pending one when it finished."""
        while self._running is not None:
            run = self._running
            if run.result is None:
                self._compute(run)
            if run.ready_s > now_s + 1e-9:
                return
            self._ready.append(run)
            pending, self._pending = self._pending, None
            self._running = None if pending is None else _Run(pending, run.ready_s)

    def _compute(self, run: _Run) -> None:
        job = run.job
        try:
            located = self.localizer.locate(job.frame, job.pan_rad, job.followed_id, prior=job.prior)
        except Exception as exc:  # noqa: BLE001 - the tick that takes it raises it, as the thread's would be
            run.result, run.ready_s = exc, run.start_s
            return
        run.result = located
        run.ready_s = run.start_s + self.scale * self.costs.seconds(located)
