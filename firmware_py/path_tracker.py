"""Following a path towards a target: where the robot is along its path, what is still to follow, arrival.

The goal rule (TrackerBatch, one for the daemon, the environments and the evaluation): the target is a
given length of path *followed*, counted from where the robot joins the path (|d_p| within the config's
`task.join_band_m`), and d_e is what of it is still to follow. Progress accrues only while the head stays
within the band, so a closed path is followed, never cut across, and a start where the closest point is
ambiguous (a circle's centre) counts from the join. The paper uses a target with x* ∈ [4, 5] m and "the
distance to the endpoint"; a circle's x never reaches 4 m and a Euclidean distance would reward cutting
across curves, so we measure along the path (identical to the paper's x* for a line followed from x = 0).

The geometry it projects with (closest point, d_p, s, tangent) is firmware_py/paths.py.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from firmware_py.paths import Path, PathBatch, as_points


@dataclass(frozen=True)
class PathState:
    """Everything the observation, the reward, the LOS law and the metrics need about one position."""

    d_p_m: float
    d_e_m: float  # path still to follow to the target: target distance − progress (negative once past it)
    s_m: float
    progress_m: float  # arc length followed within the join band since the join (0 before it)
    closest_xy: np.ndarray
    tangent_yaw_rad: float


@dataclass
class TrackState:
    """PathState for N robots: arrays [N] (closest_xy [N, 2])."""

    d_p_m: np.ndarray
    d_e_m: np.ndarray
    s_m: np.ndarray
    progress_m: np.ndarray
    closest_xy: np.ndarray
    tangent_yaw_rad: np.ndarray

    def of(self, i: int) -> PathState:
        return PathState(float(self.d_p_m[i]), float(self.d_e_m[i]), float(self.s_m[i]),
                         float(self.progress_m[i]), self.closest_xy[i].copy(), float(self.tangent_yaw_rad[i]))


DEFAULT_JOIN_BAND_M = 0.2  # the config's task.join_band_m when a caller gives none (docs/conventions.md)


class TrackerBatch:
    """Follows N robots along their own paths: keeps s continuous (circles) and applies THE goal rule (the
    daemon, the environments and the evaluation all use this class):

    - a robot *joins* its path at the first sample with |d_p| ≤ `join_band_m`; s_join is s there;
    - progress accrues only from the increments of s between two consecutive samples that are both within
      the band (signed: backwards along the path counts against it), so driving across a circle, cutting a
      chord or a bend, or approaching from afar adds nothing;
    - d_e = target distance − progress: the along-path distance still to be followed (the whole target
      distance before the join);
    - the end point is the path point at s_end = s_join + target distance + whatever stretch of s went by
      outside the band after the join (what was cut must still be followed), i.e. s_end − s = d_e;
    - reached: joined, d_e ≤ the goal tolerance, and the head within join_band + tolerance of the end point.

    For a start on the path (within the band) this is the old rule: s_join is the start's s."""

    def __init__(self, n: int, join_band_m: float = DEFAULT_JOIN_BAND_M):
        self.paths = PathBatch(n)
        self.join_band_m = float(join_band_m)
        self.s_start_m, self.target_distance_m = np.zeros(n), np.zeros(n)
        self.joined = np.zeros(n, dtype=bool)
        self.s_join_m = np.full(n, np.nan)
        self.progress_m = np.zeros(n)
        self._s_prev = np.full(n, np.nan)
        self._in_band_prev = np.zeros(n, dtype=bool)

    @property
    def s_target_m(self) -> np.ndarray:
        """s of the end point: s_join + target distance + the stretch passed outside the band (before the
        join: measured from the start's closest point, provisional)."""
        return self._s_end_m()

    def _s_end_m(self, s_m: np.ndarray | None = None) -> np.ndarray:
        s = self._s_prev if s_m is None else s_m
        s = np.where(np.isnan(s), self.s_start_m, s)
        return np.where(self.joined, s + self.target_distance_m - self.progress_m, self.s_start_m + self.target_distance_m)

    @property
    def target_xy(self) -> np.ndarray:
        """The end point of every robot [N, 2] (provisional before the join)."""
        return self.paths.points_at(self._s_end_m())[0]

    def reset(self, i: int, path: Path, start_xy: ArrayLike, target_distance_m: float) -> None:
        """Slot i starts on `path` at start_xy, its target `target_distance_m` of followed path ahead of where
        it joins the path."""
        self.paths.set(i, path)
        rows = np.array([i])
        self.s_start_m[i] = self.paths.project(np.asarray(start_xy, dtype=float)[None, :], None, rows)[2][0]
        self.target_distance_m[i] = float(target_distance_m)
        self.joined[i], self.s_join_m[i], self.progress_m[i] = False, np.nan, 0.0
        self._s_prev[i], self._in_band_prev[i] = np.nan, False

    def update(self, xy: np.ndarray) -> TrackState:
        closest, yaw, s, d_p = self.paths.project(xy, self._s_prev)
        in_band = np.abs(d_p) <= self.join_band_m
        followed = in_band & self._in_band_prev & ~np.isnan(self._s_prev)
        self.progress_m = self.progress_m + np.where(followed, s - np.nan_to_num(self._s_prev), 0.0)
        joins = in_band & ~self.joined
        self.s_join_m = np.where(joins, s, self.s_join_m)
        self.joined = self.joined | in_band
        self._s_prev, self._in_band_prev = s, in_band
        return TrackState(d_p, self.target_distance_m - self.progress_m, s, self.progress_m.copy(), closest, yaw)

    def reached(self, xy: np.ndarray, d_e_m: np.ndarray, tolerance_m: float) -> np.ndarray:
        """At the target: joined, no further along the path than `tolerance_m` from the end point, and near it
        (the second test guards against any jump of s passing for arrival)."""
        end_xy = self.target_xy
        near = np.hypot(*(np.asarray(xy, dtype=float) - end_xy).T) <= self.join_band_m + tolerance_m
        return self.joined & (np.asarray(d_e_m) <= tolerance_m) & near


class PathTracker:
    """Follows one robot along one path (the daemon, the harness, evaluation): TrackerBatch of one."""

    def __init__(self, path: Path, target_distance_m: float, join_band_m: float = DEFAULT_JOIN_BAND_M):
        self.path = path
        self.target_distance_m = float(target_distance_m)
        self._batch = TrackerBatch(1, join_band_m)
        self._batch.reset(0, path, [0.0, 0.0], target_distance_m)

    @property
    def s_start_m(self) -> float:
        return float(self._batch.s_start_m[0])

    @property
    def s_target_m(self) -> float:
        return float(self._batch.s_target_m[0])

    @property
    def s_join_m(self) -> float | None:
        """s where the robot joined the path (None before)."""
        return float(self._batch.s_join_m[0]) if self._batch.joined[0] else None

    @property
    def target_xy(self) -> np.ndarray:
        return self._batch.target_xy[0].copy()

    def reset(self, start_xy: ArrayLike) -> PathState:
        self._batch.reset(0, self.path, start_xy, self.target_distance_m)
        return self.update(start_xy)

    def update(self, xy: ArrayLike) -> PathState:
        return self._batch.update(as_points(xy)).of(0)

    def reached(self, xy: ArrayLike, state: PathState, tolerance_m: float) -> bool:
        return bool(self._batch.reached(as_points(xy), np.array([state.d_e_m]), tolerance_m)[0])
