"""The head pose as the daemon holds it, modelled for N snakes at once (training with domain randomisation).

The daemon never knows the true head pose: a camera exposes a frame every 1/camera_fps, the frame reaches the
daemon camera_latency_s later, its marker fix is noisy, and between fixes the daemon carries the last fix
forward with the gait it commands (firmware_py.daemon.head_track.HeadEstimator, on the model of
firmware_py.gait_motion). This module reproduces that from the true pose, without rendering:

- exposures fall on control ticks (the harness's camera twin also captures at ticks), at the camera rate with
  a random phase per episode, each holding the true pose of its tick plus Gaussian noise;
- a frame is delivered at the first tick at least camera_latency_s after its exposure, stamped with its
  exposure time; when several have arrived only the newest is used, as the daemon's read_latest() does;
- the fix is anchored at its stamp and carried to now through the gait commands held since, by
  firmware_py.gait_motion's `anchor`, `step` and `head_pose` (imported, not copied; tests/test_sensing.py
  checks the result against the daemon's HeadEstimator fed the same fixes and commands). The environments
  pass each tick's gait command (`GaitTicks`); without one (end-to-end: no gait to model) the fix is held.

Noise: σ = pose_noise_m on x and y, and σ_yaw = pose_noise_m / POSE_NOISE_YAW_LEVER_M (2 m) on yaw: a fix's
position comes from the marker's pose seen from the camera (eq. 5), where a yaw error δθ relative to the board
moves the solved head sideways by about the distance × δθ, so a fix's position and yaw errors are tied by the
distance to the board (~1-3 m in the arenas). Each frame draws its own noise (independent between frames).

Per snake: its own latency, rate and noise (reset(i, ...) draws a new camera phase), its own clock (ticks
since its reset), so one snake can be reset while the others run (autoreset).
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from firmware_py import gait_motion as gm
from sim_harness.perturb import KNOBS, POSE_NOISE_YAW_LEVER_M

_EPS_S = 1e-9


@dataclass(frozen=True)
class GaitTicks:
    """The gait command held over a tick, per snake (arrays [N]): phase ω·t_gait at the tick's start, amplitude
    (start ramp in), frequency, offset φ_o (daemon: firmware_py.daemon.head_track.GaitInput)."""

    phase_rad: np.ndarray
    amp_rad: np.ndarray
    freq_hz: np.ndarray
    offset_rad: np.ndarray


class SensedHeadPose:
    """N head-pose estimates driven by the true poses, one `step` per control tick.

    Use: `reset(i, true_pose, knobs)` at the start of each snake's episode (its clock starts at 0 there and
    its estimate is seeded with one fix of that pose: the daemon starts following only once it has a fix), then
    `step(true_poses, gait)` after every control tick's physics with the poses at the tick's end and the gait
    command held over the tick; it returns the (N, 3) [x, y, yaw] the daemon would hold at that instant, i.e.
    what its next policy step would use.
    """

    def __init__(self, n: int, tick_s: float = 0.02, rng: np.random.Generator | None = None,
                 default_fps: float = 30.0, max_latency_s: float = KNOBS["camera_latency_s"].hi,
                 max_fps: float = KNOBS["camera_fps"].hi, fit: gm.GaitMotionFit = gm.FIT):
        self.n, self.tick_s = int(n), float(tick_s)
        self.rng = rng if rng is not None else np.random.default_rng()
        self.default_fps, self.fit = float(default_fps), fit
        # frames in flight: exposed, not yet arrived (at most latency × rate of them, plus one being exposed)
        self.queue_len = math.ceil(max_latency_s * min(max_fps, 1.0 / self.tick_s)) + 2
        self.max_latency_s, self.max_fps = float(max_latency_s), float(max_fps)
        n, q = self.n, self.queue_len
        self.ticks = np.zeros(n, dtype=np.int64)
        self.latency_s = np.zeros(n)
        self.period_s = np.full(n, 1.0 / self.default_fps)
        self.sigma = np.zeros((n, 3))  # per snake: σ of x, y, yaw
        self.next_exposure_s = np.zeros(n)
        self.flight_t = np.zeros((n, q))
        self.flight_pose = np.zeros((n, q, 3))
        self.flight_valid = np.zeros((n, q), dtype=bool)
        self.write_slot = np.zeros(n, dtype=np.int64)
        # the daemon's state: the last fix (stamped at exposure) and the motion carried from it, with the last
        # `hist` ticks' motion and commands to anchor a late fix at its stamp (ring, indexed by tick % hist)
        self.hist = math.ceil(max_latency_s / self.tick_s) + 2
        self.fix_xy = np.zeros((n, 2))
        self.fix_stamp_s = np.zeros(n)
        self.fix_yaw = np.zeros(n)
        self.fixes = np.zeros(n, dtype=np.int64)  # fixes delivered since reset (the seeding one included)
        self.body = gm.BodyMotion(np.zeros(n), np.zeros((n, 2)), np.zeros(n))
        self.ring_body = gm.BodyMotion(np.zeros((n, self.hist)), np.zeros((n, self.hist, 2)), np.zeros((n, self.hist)))
        self.ring_gait = np.zeros((n, self.hist, 4))  # phase, amp, freq, offset held after that tick
        self.ring_swing = np.zeros((n, self.hist, 4))  # the command held up to the tick: the body's shape at it
        self._rows = np.arange(n)

    @property
    def t_s(self) -> np.ndarray:
        """Each snake's time since its reset."""
        return self.ticks * self.tick_s

    def reset(self, index, true_pose, knobs: Mapping[str, float | Sequence[float]] | None = None) -> None:
        """Start snake(s) `index` (an int or an index array) afresh at `true_pose` ((3,) or (k, 3)), with the
        sensing knobs camera_latency_s, camera_fps, pose_noise_m (scalars or one per snake; nominal when
        absent: no latency, no noise, `default_fps`)."""
        idx = np.atleast_1d(np.asarray(index, dtype=np.int64))
        knobs = knobs or {}
        latency = np.broadcast_to(np.asarray(knobs.get("camera_latency_s", 0.0), dtype=float), idx.shape)
        fps = np.broadcast_to(np.asarray(knobs.get("camera_fps", self.default_fps), dtype=float), idx.shape)
        noise = np.broadcast_to(np.asarray(knobs.get("pose_noise_m", 0.0), dtype=float), idx.shape)
        if np.any(latency > self.max_latency_s + _EPS_S) or np.any(fps > self.max_fps) or np.any(fps <= 0):
            raise ValueError(f"sensing: camera_latency_s ≤ {self.max_latency_s} and 0 < camera_fps ≤ "
                             f"{self.max_fps} expected, got {latency.tolist()}, {fps.tolist()}")
        self.ticks[idx] = 0
        self.latency_s[idx] = latency
        self.period_s[idx] = 1.0 / fps
        self.sigma[idx] = np.stack([noise, noise, noise / POSE_NOISE_YAW_LEVER_M], axis=-1)
        # a camera runs free of the episode: its first exposure comes at a random phase of its period
        self.next_exposure_s[idx] = self.rng.uniform(0.0, 1.0, idx.shape) * self.period_s[idx]
        self.flight_valid[idx] = False
        self.write_slot[idx] = 0
        pose = np.broadcast_to(np.asarray(true_pose, dtype=float), idx.shape + (3,))
        seed_fix = pose + self.rng.standard_normal(pose.shape) * self.sigma[idx]
        self.fix_xy[idx], self.fix_yaw[idx], self.fix_stamp_s[idx] = seed_fix[:, :2], seed_fix[:, 2], 0.0
        zero = np.zeros(len(idx))
        seeded = gm.anchor(self.fit, seed_fix[:, :2], seed_fix[:, 2], zero, zero, zero)  # a still body at t = 0
        self.body.heading_rad[idx], self.body.point_m[idx] = seeded.heading_rad, seeded.point_m
        self.body.offset_taken_rad[idx] = 0.0
        self.ring_gait[idx] = self.ring_swing[idx] = 0.0
        self._store(idx, zero.astype(np.int64))
        self.fixes[idx] = 1

    def step(self, true_pose: np.ndarray, gait: GaitTicks | None = None) -> np.ndarray:
        """Advance every snake one tick. true_pose (N, 3): the true head [x, y, yaw] at the tick's end; gait:
        the command held over the tick (None: no gait, the fix is held). Returns the (N, 3) estimate now."""
        held = np.zeros((self.n, 4)) if gait is None else np.stack(
            [gait.phase_rad, gait.amp_rad, gait.freq_hz, gait.offset_rad], axis=-1).astype(float)
        self.ring_gait[self._rows, self.ticks % self.hist] = held
        self.body = self._carry(self.body, held)
        self.ticks += 1
        self._store(self._rows, self.ticks)
        t = self.ticks * self.tick_s
        now = self._later(held)  # until the next step says what is held after this tick
        self.ring_gait[self._rows, self.ticks % self.hist] = now
        self.ring_swing[self._rows, self.ticks % self.hist] = now
        self._expose(t, true_pose)
        self._deliver(t)
        xy, yaw = gm.head_pose(self.fit, self.body, now[:, 0], now[:, 1])
        return np.column_stack([xy, yaw])

    # ---------------------------------------------------------------------------------------------- inside
    def _later(self, held: np.ndarray) -> np.ndarray:
        """The command one tick on (its phase advanced): what the head's swing is at the tick's end."""
        out = held.copy()
        out[:, 0] += 2.0 * np.pi * held[:, 2] * self.tick_s
        return out

    def _carry(self, body: gm.BodyMotion, held: np.ndarray) -> gm.BodyMotion:
        return gm.step(self.fit, body, self.tick_s, held[:, 1], held[:, 2], held[:, 3])

    def _store(self, rows: np.ndarray, ticks: np.ndarray) -> None:
        slot = ticks % self.hist
        self.ring_body.heading_rad[rows, slot] = self.body.heading_rad[rows]
        self.ring_body.point_m[rows, slot] = self.body.point_m[rows]
        self.ring_body.offset_taken_rad[rows, slot] = self.body.offset_taken_rad[rows]

    def _expose(self, t: np.ndarray, true_pose: np.ndarray) -> None:
        """Frames due now are exposed: the true pose plus this frame's noise goes into flight."""
        due = np.flatnonzero(t + _EPS_S >= self.next_exposure_s)
        if due.size == 0:
            return
        nxt = self.next_exposure_s[due] + self.period_s[due]
        late = nxt <= t[due]  # the camera's rate is kept, never a burst (as the camera twin's schedule)
        nxt[late] = t[due][late] + self.period_s[due][late]
        self.next_exposure_s[due] = nxt
        slot = self.write_slot[due]
        noise = self.rng.standard_normal((due.size, 3)) * self.sigma[due]
        self.flight_pose[due, slot] = np.asarray(true_pose, dtype=float)[due] + noise
        self.flight_t[due, slot] = t[due]
        self.flight_valid[due, slot] = True
        self.write_slot[due] = (slot + 1) % self.queue_len

    def _deliver(self, t: np.ndarray) -> None:
        """The newest frame that has arrived becomes the fix (older arrivals are skipped, as read_latest does):
        anchored at its exposure tick and carried to now through the commands held since."""
        arrived = self.flight_valid & (self.flight_t + self.latency_s[:, None] <= t[:, None] + _EPS_S)
        rows = np.flatnonzero(arrived.any(axis=1))
        if rows.size == 0:
            return
        stamps = np.where(arrived[rows], self.flight_t[rows], -np.inf)
        newest = np.argmax(stamps, axis=1)
        stamp = stamps[np.arange(rows.size), newest]
        pose = self.flight_pose[rows, newest]
        self.flight_valid[rows] &= ~(self.flight_t[rows] <= stamp[:, None] + _EPS_S)
        self.fix_xy[rows], self.fix_yaw[rows], self.fix_stamp_s[rows] = pose[:, :2], pose[:, 2], stamp
        self.fixes[rows] += 1
        self._reanchor(rows, np.rint(stamp / self.tick_s).astype(np.int64), pose)

    def _reanchor(self, rows: np.ndarray, at_tick: np.ndarray, pose: np.ndarray) -> None:
        """The motion at tick `at_tick` made to put the head at `pose`, then carried on tick by tick to now."""
        slot = at_tick % self.hist
        g = self.ring_swing[rows, slot]
        body = gm.anchor(self.fit, pose[:, :2], pose[:, 2], g[:, 0], g[:, 1],
                         self.ring_body.offset_taken_rad[rows, slot])
        lag = self.ticks[rows] - at_tick
        for k in range(int(lag.max(initial=0))):
            moving = k < lag
            held = self.ring_gait[rows, (at_tick + k) % self.hist]
            stepped = self._carry(body, held)
            body = gm.BodyMotion(np.where(moving, stepped.heading_rad, body.heading_rad),
                                 np.where(moving[:, None], stepped.point_m, body.point_m),
                                 np.where(moving, stepped.offset_taken_rad, body.offset_taken_rad))
        self.body.heading_rad[rows], self.body.point_m[rows] = body.heading_rad, body.point_m
        self.body.offset_taken_rad[rows] = body.offset_taken_rad
