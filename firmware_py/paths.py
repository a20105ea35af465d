"""Desired paths and the geometry the policy, the reward and the evaluation share (written once).

Conventions (docs/conventions.md):
- Every path has a direction of travel: lines and sines towards +x, circles counter-clockwise.
- d_p, the signed distance, is positive when the point lies to the LEFT of the path's direction of travel
  (for a circle: inside it). The closest point, the tangent yaw there and the arc-length coordinate s come
  with it.
- Following a path towards a target (the goal rule: d_e, progress, reached) is firmware_py/path_tracker.py.
"""
from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

ACCEPTED_SPECS = "line:y=Y | sine:a=A,w=W,phi=PHI | circle:r=R (metres, rad/m)"


class PathSpecError(ValueError):
    """A path spec that cannot be parsed; the message names the spec and the accepted forms."""


@dataclass(frozen=True)
class Projection:
    closest_xy: np.ndarray  # (2,) closest point on the path
    tangent_yaw_rad: float  # direction of travel at the closest point
    s_m: float  # arc-length coordinate of the closest point
    d_p_m: float  # signed distance, + left of the direction of travel


class Path(ABC):
    @property
    @abstractmethod
    def spec(self) -> str:
        """The spec `parse_path` reads back (`line:y=0.8`)."""

    @abstractmethod
    def project(self, xy: ArrayLike, s_hint_m: float | None = None) -> Projection:
        """Closest point of the path to `xy`. `s_hint_m` picks the branch of periodic paths (circles)."""

    @abstractmethod
    def point_at(self, s_m: float) -> np.ndarray:
        """The path point at arc-length coordinate s."""

    @abstractmethod
    def tangent_yaw_at(self, s_m: float) -> float:
        """Direction of travel at arc-length coordinate s."""

    def sample(self, s_from_m: float, s_to_m: float, step_m: float = 0.01) -> np.ndarray:
        """Points along the path (for plots and brute-force checks), shape (N, 2)."""
        batch = PathBatch(1)
        batch.set(0, self)
        s = np.arange(s_from_m, s_to_m + step_m / 2, step_m)
        return batch.points_at(s, np.zeros(len(s), dtype=int))[0]


def _signed(xy: np.ndarray, closest: np.ndarray, yaw) -> np.ndarray:
    """d_p of points xy [N, 2] against closest points [N, 2] with tangent yaw [N]: + left of travel."""
    return (xy[:, 1] - closest[:, 1]) * np.cos(yaw) - (xy[:, 0] - closest[:, 0]) * np.sin(yaw)


def as_points(xy: ArrayLike) -> np.ndarray:
    return np.asarray(xy, dtype=float).reshape(-1, 2)


# ---------------------------------------------------------------------------------------- vector forms
# Each kind's geometry is written once, for N paths of that kind at once (parameter arrays [N], points
# [N, 2]); the classes below call them with N = 1 and PathBatch (the batched training env) with N snakes.
def project_lines(y_m: np.ndarray, xy: np.ndarray):
    """(closest [N, 2], tangent yaw [N], s [N], d_p [N]) of points on lines y = y_m, travelled towards +x."""
    closest = np.stack([xy[:, 0], y_m], axis=1)
    return closest, np.zeros(len(xy)), xy[:, 0].copy(), xy[:, 1] - y_m


def project_circles(r_m: np.ndarray, xy: np.ndarray, s_hint_m: np.ndarray | None = None):
    """Counter-clockwise circles about the origin. `s_hint_m` (NaN = none) picks the lap: the branch nearest
    the hint keeps s continuous over many laps."""
    theta = np.arctan2(xy[:, 1], xy[:, 0])
    if s_hint_m is not None:
        ref = s_hint_m / r_m
        lap = np.round((ref - theta) / (2 * math.pi))
        theta = theta + 2 * math.pi * np.where(np.isnan(lap), 0.0, lap)
    closest = r_m[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
    return closest, theta + math.pi / 2, r_m * theta, r_m - np.hypot(xy[:, 0], xy[:, 1])


def circle_points(r_m: np.ndarray, s_m: np.ndarray):
    """(points [N, 2], tangent yaw [N]) at arc length s."""
    th = s_m / r_m
    return r_m[:, None] * np.stack([np.cos(th), np.sin(th)], axis=1), th + math.pi / 2


@dataclass
class SineTables:
    """What projecting onto N sines needs, tabulated once per path on the shared x grid of `Sine`."""

    a_m: np.ndarray  # [N]
    w_rad_m: np.ndarray
    phi_m: np.ndarray
    y_m: np.ndarray  # [N, G] y at the grid's x
    s_m: np.ndarray  # [N, G] arc length at the grid's x (0 at x = 0)
    x_of_s: np.ndarray  # [N, Gs] x on a uniform arc-length grid s_first + k·S_STEP_M (rows padded at the end)
    s_first_m: np.ndarray  # [N] arc length at the grid's first x


def _lerp_rows(table: np.ndarray, first, step: float, values: np.ndarray, rows=None) -> np.ndarray:
    """Row-wise linear interpolation on a uniform grid (first + k·step; first a float or one per value),
    clamped to its ends: np.interp for N rows at once. values[k] is looked up in row rows[k] (default k)."""
    u = np.clip((values - first) / step, 0.0, table.shape[1] - 1.000001)
    i = u.astype(int)
    f = u - i
    rows = np.arange(len(values)) if rows is None else rows
    return table[rows, i] * (1.0 - f) + table[rows, i + 1] * f


def project_sines(t: SineTables, xy: np.ndarray):
    """Closest points on y = a·sin(w·x) + phi: the nearest grid point, then Newton steps on d/dx of half the
    squared distance, kept within one grid step of it."""
    a, w, phi = t.a_m, t.w_rad_m, t.phi_m
    px, py = xy[:, 0], xy[:, 1]
    grid, c = Sine.GRID_X_M, Sine.COARSE
    # nearest point of every c-th grid point, then of the fine grid around it: a tenth of the work of a
    # full fine search (this runs for every sine snake at every training step)
    coarse = np.argmin((grid[None, ::c] - px[:, None]) ** 2 + (t.y_m[:, ::c] - py[:, None]) ** 2, axis=1)
    near = np.clip(coarse[:, None] * c + np.arange(-c, c + 1)[None, :], 0, len(grid) - 1)
    rows = np.arange(len(px))[:, None]
    i = near[rows[:, 0], np.argmin((grid[near] - px[:, None]) ** 2 + (t.y_m[rows, near] - py[:, None]) ** 2, axis=1)]
    x = grid[i]
    lo, hi = x - Sine.GRID_STEP_M, x + Sine.GRID_STEP_M
    for _ in range(2):  # from within a grid step (5 mm), two steps reach ~1e-7 m
        wx = w * x
        sin_wx, cos_wx = np.sin(wx), np.cos(wx)
        f, df, ddf = a * sin_wx + phi, a * w * cos_wx, -a * w * w * sin_wx
        g = (x - px) + (f - py) * df
        h = 1.0 + df * df + (f - py) * ddf
        step = np.where(h > 0, g / np.where(h > 0, h, 1.0), 0.0)
        x = np.minimum(np.maximum(x - step, lo), hi)
    y = a * np.sin(w * x) + phi
    yaw = sine_tangent_yaw(a, w, x)
    closest = np.stack([x, y], axis=1)
    s = _lerp_rows(t.s_m, Sine.X_MIN_M, Sine.GRID_STEP_M, x)
    return closest, yaw, s, _signed(xy, closest, yaw)


def sine_x_at(t: SineTables, s_m: np.ndarray) -> np.ndarray:
    """x at arc length s, from the inverse table (tabulated once per path: the preview asks every step)."""
    return _lerp_rows(t.x_of_s, t.s_first_m, Sine.S_STEP_M, s_m)


def sine_tangent_yaw(a_m, w_rad_m, x_m):
    """Direction of travel of y = a·sin(w·x) + phi at x (towards +x)."""
    return np.arctan2(a_m * w_rad_m * np.cos(w_rad_m * x_m), 1.0)


def sine_points(t: SineTables, s_m: np.ndarray):
    """(points [N, 2], tangent yaw [N]) at arc length s."""
    x = sine_x_at(t, s_m)
    return (np.stack([x, t.a_m * np.sin(t.w_rad_m * x) + t.phi_m], axis=1), sine_tangent_yaw(t.a_m, t.w_rad_m, x))


def _projection(parts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> Projection:
    closest, yaw, s, d_p = parts
    return Projection(closest[0], float(yaw[0]), float(s[0]), float(d_p[0]))


@dataclass(frozen=True)
class Line(Path):
    y_m: float

    @property
    def spec(self) -> str:
        return f"line:y={self.y_m:g}"

    def project(self, xy: ArrayLike, s_hint_m: float | None = None) -> Projection:
        return _projection(project_lines(np.array([self.y_m]), as_points(xy)))

    def point_at(self, s_m: float) -> np.ndarray:
        return np.array([s_m, self.y_m])

    def tangent_yaw_at(self, s_m: float) -> float:
        return 0.0


@dataclass(frozen=True)
class Circle(Path):
    r_m: float

    @property
    def spec(self) -> str:
        return f"circle:r={self.r_m:g}"

    def project(self, xy: ArrayLike, s_hint_m: float | None = None) -> Projection:
        hint = None if s_hint_m is None else np.array([float(s_hint_m)])
        return _projection(project_circles(np.array([self.r_m]), as_points(xy), hint))

    def point_at(self, s_m: float) -> np.ndarray:
        return circle_points(np.array([self.r_m]), np.array([float(s_m)]))[0][0]

    def tangent_yaw_at(self, s_m: float) -> float:
        return float(circle_points(np.array([self.r_m]), np.array([float(s_m)]))[1][0])


class Sine(Path):
    """y = a·sin(w·x) + phi, s measured from x = 0, tabulated on a dense grid and refined by Newton steps."""

    X_MIN_M, X_MAX_M, GRID_STEP_M = -6.0, 16.0, 0.005
    COARSE = 10  # the closest-point search looks at every 10th grid point first (5 cm)
    S_STEP_M = 0.005  # the inverse table x(s)
    GRID_X_M = np.arange(X_MIN_M, X_MAX_M + 1e-9, GRID_STEP_M)

    def __init__(self, a_m: float, w_rad_m: float, phi_m: float):
        self.a_m, self.w_rad_m, self.phi_m = float(a_m), float(w_rad_m), float(phi_m)
        self._x = self.GRID_X_M
        self._y = self._f(self._x)
        speed = np.hypot(1.0, self._df(self._x))  # ds/dx
        s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(self._x))])
        self._s = s - np.interp(0.0, self._x, s)
        s_grid = self._s[0] + self.S_STEP_M * np.arange(int(np.ceil((self._s[-1] - self._s[0]) / self.S_STEP_M)) + 1)
        self.tables = SineTables(np.array([self.a_m]), np.array([self.w_rad_m]), np.array([self.phi_m]),
                                 self._y[None, :], self._s[None, :], np.interp(s_grid, self._s, self._x)[None, :],
                                 np.array([self._s[0]]))

    def __repr__(self) -> str:
        return f"Sine({self.spec})"

    @property
    def spec(self) -> str:
        return f"sine:a={self.a_m:g},w={self.w_rad_m:g},phi={self.phi_m:g}"

    def _f(self, x: np.ndarray) -> np.ndarray:
        return self.a_m * np.sin(self.w_rad_m * x) + self.phi_m

    def _df(self, x: np.ndarray) -> np.ndarray:
        return self.a_m * self.w_rad_m * np.cos(self.w_rad_m * x)

    def project(self, xy: ArrayLike, s_hint_m: float | None = None) -> Projection:
        return _projection(project_sines(self.tables, as_points(xy)))

    def sample(self, s_from_m: float, s_to_m: float, step_m: float = 0.01) -> np.ndarray:
        s = np.arange(s_from_m, s_to_m + step_m / 2, step_m)  # many points of one sine: its one table row
        x = _lerp_rows(self.tables.x_of_s, self.tables.s_first_m[0], self.S_STEP_M, s, np.zeros(len(s), dtype=int))
        return np.stack([x, self._f(x)], axis=1)

    def point_at(self, s_m: float) -> np.ndarray:
        return sine_points(self.tables, np.array([float(s_m)]))[0][0]

    def tangent_yaw_at(self, s_m: float) -> float:
        return float(sine_points(self.tables, np.array([float(s_m)]))[1][0])


_NUM = r"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
_FORMS = {
    "line": (re.compile(rf"^line:y={_NUM}$"), lambda g: Line(float(g[0]))),
    "sine": (
        re.compile(rf"^sine:a={_NUM},w={_NUM},phi={_NUM}$"),
        lambda g: Sine(float(g[0]), float(g[1]), float(g[2])),
    ),
    "circle": (re.compile(rf"^circle:r={_NUM}$"), lambda g: Circle(float(g[0]))),
}


def parse_path(spec: str) -> Path:
    """Build a path from its spec, e.g. `line:y=0.8`, `sine:a=0.6,w=2.5,phi=-0.4`, `circle:r=2.2`."""
    text = str(spec).strip().replace(" ", "")
    kind = text.split(":", 1)[0]
    if kind not in _FORMS:
        raise PathSpecError(f"bad path spec {spec!r}: unknown kind {kind!r}; accepted: {ACCEPTED_SPECS}")
    match = _FORMS[kind][0].match(text)
    if not match:
        raise PathSpecError(f"bad path spec {spec!r}: accepted: {ACCEPTED_SPECS}")
    path = _FORMS[kind][1](match.groups())
    if isinstance(path, Circle) and path.r_m <= 0:
        raise PathSpecError(f"bad path spec {spec!r}: the radius must be > 0; accepted: {ACCEPTED_SPECS}")
    if isinstance(path, Sine) and path.w_rad_m <= 0:
        raise PathSpecError(f"bad path spec {spec!r}: w must be > 0; accepted: {ACCEPTED_SPECS}")
    return path


_KINDS = {Line: 0, Sine: 1, Circle: 2}


class PathBatch:
    """N paths of any kinds (one per simulated snake), projected and sampled together in numpy.

    Slots are filled with `set(i, path)` (at every reset); each kind's vector form does the geometry, so the
    figures are exactly those of the one-path classes above (tests/test_paths.py checks it)."""

    def __init__(self, n: int):
        self.n = n
        self.paths: list[Path | None] = [None] * n
        self.kind = np.full(n, -1)
        self.param = np.zeros(n)  # y (line) or r (circle)
        self._sines: SineTables | None = None
        self._sine_rows = np.zeros(0, dtype=int)

    def set(self, i: int, path: Path) -> None:
        self.paths[i] = path
        self.kind[i] = _KINDS[type(path)]
        self.param[i] = path.y_m if isinstance(path, Line) else path.r_m if isinstance(path, Circle) else 0.0
        self._sine_rows = np.flatnonzero(self.kind == 1)
        self._lines, self._circles = np.flatnonzero(self.kind == 0), np.flatnonzero(self.kind == 2)
        sines = [p for p in (self.paths[k] for k in self._sine_rows) if isinstance(p, Sine)]
        if not sines:
            self._sines = None
            return
        width = max(p.tables.x_of_s.shape[1] for p in sines)  # x(s) rows differ in length: pad with their end
        x_of_s = np.stack([np.pad(p.tables.x_of_s[0], (0, width - p.tables.x_of_s.shape[1]), mode="edge")
                           for p in sines])
        a_m, w_rad_m, phi_m, y_m, s_m = (np.concatenate([getattr(p.tables, f) for p in sines])
                                         for f in ("a_m", "w_rad_m", "phi_m", "y_m", "s_m"))
        self._sines = SineTables(a_m, w_rad_m, phi_m, y_m, s_m, x_of_s, np.concatenate([p.tables.s_first_m for p in sines]))

    def _sine_tables(self) -> SineTables:
        """The sine slots' tables (called only where a slot holds a sine: set() built them)."""
        if self._sines is None:
            raise LookupError("no sine in this PathBatch")
        return self._sines

    def _sines_of(self, rows: np.ndarray, sel: np.ndarray) -> SineTables:
        """The tables of the sine slots rows[sel] (all of them, in order, needs no copy: the training step)."""
        t = self._sine_tables()
        if np.array_equal(rows[sel], self._sine_rows):
            return t
        k = np.searchsorted(self._sine_rows, rows[sel])
        return SineTables(t.a_m[k], t.w_rad_m[k], t.phi_m[k], t.y_m[k], t.s_m[k], t.x_of_s[k], t.s_first_m[k])

    def _by_kind(self, rows: np.ndarray | None):
        """(rows, [(kind, positions in rows)]) for the kinds present: one dispatch for project and points_at."""
        rows = np.arange(self.n) if rows is None else np.asarray(rows)
        kind = self.kind[rows]
        return rows, [(k, sel) for k in (0, 1, 2) if (sel := np.flatnonzero(kind == k)).size]

    def project(self, xy: np.ndarray, s_hint_m: np.ndarray | None = None, rows: np.ndarray | None = None):
        """(closest [M, 2], tangent yaw [M], s [M], d_p [M]) for xy [M, 2] of the slots `rows` (all by
        default). s_hint_m [M] (NaN = none) keeps s continuous on circles."""
        rows, kinds = self._by_kind(rows)
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        closest, yaw, s, d_p = np.zeros((len(rows), 2)), np.zeros(len(rows)), np.zeros(len(rows)), np.zeros(len(rows))
        for k, sel in kinds:
            if k == 0:
                part = project_lines(self.param[rows[sel]], xy[sel])
            elif k == 2:
                part = project_circles(self.param[rows[sel]], xy[sel], None if s_hint_m is None else s_hint_m[sel])
            else:
                part = project_sines(self._sines_of(rows, sel), xy[sel])
            closest[sel], yaw[sel], s[sel], d_p[sel] = part
        return closest, yaw, s, d_p

    def points_at(self, s_m: np.ndarray, rows: np.ndarray | None = None):
        """(points [M, 2], tangent yaw [M]) at arc lengths s_m [M] of the slots `rows` (all by default)."""
        rows, kinds = self._by_kind(rows)
        s_m = np.asarray(s_m, dtype=float).reshape(-1)
        pts, yaw = np.zeros((len(rows), 2)), np.zeros(len(rows))
        for k, sel in kinds:
            if k == 0:
                pts[sel] = np.stack([s_m[sel], self.param[rows[sel]]], axis=1)
            elif k == 2:
                pts[sel], yaw[sel] = circle_points(self.param[rows[sel]], s_m[sel])
            else:
                pts[sel], yaw[sel] = sine_points(self._sines_of(rows, sel), s_m[sel])
        return pts, yaw

    def tangents_ahead(self, s_m: np.ndarray, ahead_m) -> np.ndarray:
        """Tangent yaw [N, K] of every slot at s + each of the K `ahead_m` arc lengths (the observation's
        preview): `points_at`'s tangent, all K at once and without copying the sine tables."""
        ahead = np.asarray(ahead_m, dtype=float)
        s_ahead = np.asarray(s_m, dtype=float)[:, None] + ahead[None, :]
        out = np.zeros(s_ahead.shape)
        c = self._circles
        if c.size:
            out[c] = circle_points(np.repeat(self.param[c], len(ahead)), s_ahead[c].ravel())[1].reshape(-1, len(ahead))
        rows = self._sine_rows
        if rows.size:
            t, k = self._sine_tables(), np.repeat(np.arange(rows.size), len(ahead))
            x = _lerp_rows(t.x_of_s, t.s_first_m[k], Sine.S_STEP_M, s_ahead[rows].ravel(), k)
            out[rows] = sine_tangent_yaw(t.a_m[k], t.w_rad_m[k], x).reshape(-1, len(ahead))
        return out  # lines: 0
