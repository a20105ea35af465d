"""Camera pose from every visible mapped tag at once, for a camera mounted (nearly) level at a known height.

Why: a single small tag's 6-DOF pose (pupil-apriltags) has two near-equal minima when seen square-on, and
its rotation is weakly observable at 2–3 m. The camera sits level on the pan axis at a known height, so
what is really unknown is the optical centre's x, y and yaw ψ. Minimising the reprojection error of every
corner of every visible tag over those few numbers uses all the geometry at once: with two tags in view
the yaw comes from their bearings, which are good to a fraction of a pixel.

Parameters (x, y, z, ψ, roll, pitch); roll and pitch and z are held by priors, not fixed: the head rocks
by a few tenths of a degree while the gait runs (MuJoCo harness: |roll| p99 0.35°) and a real pan axis is
never exactly vertical, and with two tags 0.4° of unmodelled roll already puts 0.5 px of error on the
corners, which the yaw would otherwise soak up (tens of cm at 5 m).

Residuals, each divided by its standard deviation so the cost is a χ²:
- every corner: (projected − detected) / corner_sigma_px, in u and v;
- height: (z − z_prior) / height_sigma_m; roll, pitch: angle / tilt_sigma_rad;
- yaw, optional: wrap(ψ − ψ_prior) / σ (e.g. from the daemon's predicted head yaw + pan).
Levenberg–Marquardt with the analytic Jacobian, run from several starts at once (batched, so the flip
minima and the prior's basin cost one solve); the lowest-cost result wins.

Frames as in geometry.py. Camera to world: R = level_frame_in_world(ψ) · Rx(pitch) · Rz(roll), in the
camera's own (right, down, forward) axes; level_frame_in_world(ψ) has columns (sin ψ, −cos ψ, 0),
(0, 0, −1), (cos ψ, sin ψ, 0).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_py.angles import wrap_angle

_MIN_DEPTH_M = 0.05  # a corner nearer than this to the image plane (or behind it) makes a start invalid
N_PARAMS = 6  # x, y, z, ψ, roll, pitch
# starts this close to the best one (m, m, m, rad, rad, rad) have fallen into its basin
_SAME_BASIN = np.array([0.01, 0.01, 0.005, 0.003, 0.003, 0.003])
# a Gauss–Newton step smaller than this in every parameter (m, rad) means converged: 1 mm and 0.011°, a
# tenth of the best σ seen at 1 m (the corners' noise moves the answer more than such a step would)
_STEP_TOL = np.array([1e-3, 1e-3, 1e-3, 2e-4, 2e-4, 2e-4])


@dataclass(frozen=True)
class LevelPoseSolution:
    camera_xyz_m: np.ndarray  # (3,) optical centre in the world
    camera_yaw_rad: float  # ψ, world yaw of the optical axis
    roll_rad: float  # about the optical axis (+ = image turned clockwise as seen by the camera)
    pitch_rad: float  # about the camera's x axis (+ = optical axis tilted down)
    reproj_rms_px: float  # RMS over all corner coordinates (u and v) of the tags used
    tag_rms_px: np.ndarray  # (n_tags,) the same per tag, in input order
    cost: float  # χ² including the priors (what the starts are compared by)
    covariance: np.ndarray  # (6, 6), from the Gauss–Newton normal matrix at the solution
    n_starts: int

    @property
    def yaw_sigma_rad(self) -> float:
        return float(math.sqrt(max(0.0, self.covariance[3, 3])))

    @property
    def xy_sigma_m(self) -> float:
        """Standard deviation along the worst horizontal direction."""
        return float(math.sqrt(max(0.0, np.linalg.eigvalsh(self.covariance[:2, :2])[-1])))


def tag_corners_world_m(position_m: np.ndarray, rotation_tag_to_world: np.ndarray, tag_size_m: float) -> np.ndarray:
    """(4, 3) world corners in the detector's order (tag frame (−s/2, +s/2), (+s/2, +s/2), (+s/2, −s/2), (−s/2, −s/2))."""
    h = 0.5 * tag_size_m
    local = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    return local @ np.asarray(rotation_tag_to_world).T + np.asarray(position_m, dtype=float)


def project_level(world_m: np.ndarray, camera_xyz_m: np.ndarray, camera_yaw_rad: float,
                  k: tuple[float, float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (P, 2) of world points (P, 3) seen by the level camera, and their depths (P,) along the axis."""
    a = np.asarray(world_m, dtype=float).reshape(-1, 3) - np.asarray(camera_xyz_m, dtype=float)
    c, s = math.cos(camera_yaw_rad), math.sin(camera_yaw_rad)
    depth = c * a[:, 0] + s * a[:, 1]
    z = np.where(depth > 1e-6, depth, 1e-6)
    fx, fy, cx, cy = k
    return np.stack([fx * (s * a[:, 0] - c * a[:, 1]) / z + cx, -fy * a[:, 2] / z + cy], axis=1), depth


def linear_start(world_m: np.ndarray, image_px: np.ndarray, k: tuple[float, float, float, float],
                 camera_height_m: float) -> np.ndarray | None:
    """(x, y, z, ψ) of a level camera at a known height from a linear least-squares fit (no start needed).

    With c = cos ψ, s = sin ψ, A = c·x + s·y, B = s·x − c·y and normalised pixels ū, v̄, each corner (X, Y, Z)
    gives two equations linear in (c, s, A, B): c(ūX + Y) + s(ūY − X) − ūA + B = 0 and
    c·v̄X + s·v̄Y − v̄A = z − Z. The fit minimises an algebraic error, so it is a start for the
    reprojection fit, not the answer; it does not depend on any single tag's own pose.
    """
    w = np.asarray(world_m, dtype=float).reshape(-1, 3)
    px = np.asarray(image_px, dtype=float).reshape(-1, 2)
    fx, fy, cx, cy = k
    ub, vb = (px[:, 0] - cx) / fx, (px[:, 1] - cy) / fy
    x, y, z = w[:, 0], w[:, 1], w[:, 2]
    zero, one = np.zeros_like(ub), np.ones_like(ub)
    m = np.concatenate([np.stack([ub * x + y, ub * y - x, -ub, one], 1), np.stack([vb * x, vb * y, -vb, zero], 1)])
    rhs = np.concatenate([zero, camera_height_m - z])
    sol, *_ = np.linalg.lstsq(m, rhs, rcond=None)
    c, s, a, b = sol
    n2 = c * c + s * s
    if not np.isfinite(n2) or n2 < 1e-12:
        return None
    return np.array([(c * a + s * b) / n2, (s * a - c * b) / n2, camera_height_m, math.atan2(s, c)])


def _residuals_and_jacobian(params: np.ndarray, world: np.ndarray, image: np.ndarray, k: tuple, sigma_px: float,
                            priors: list[tuple[int, float, float, bool]]):
    """Batched over starts: params (S, 6) → residuals (S, M), Jacobian (S, M, 6), valid (S,).

    Rows: the P corners' u, then their v, then one per prior (parameter index, value, σ, wraps).
    Few, whole-array operations on purpose: with a handful of corners numpy's per-call overhead is the cost.
    """
    fx, fy, cx, cy = k
    n, npt = params.shape[0], world.shape[0]
    c, s = np.cos(params[:, 3]), np.sin(params[:, 3])
    cr, sr = np.cos(params[:, 4]), np.sin(params[:, 4])
    cp, sp = np.cos(params[:, 5]), np.sin(params[:, 5])
    level = np.zeros((n, 3, 3))  # world → level camera: rows right (s, −c, 0), down (0, 0, −1), forward (c, s, 0)
    level[:, 0, 0], level[:, 0, 1], level[:, 1, 2], level[:, 2, 0], level[:, 2, 1] = s, -c, -1.0, c, s
    tilt = np.zeros((n, 3, 3))  # level → camera: Rz(roll)ᵀ · Rx(pitch)ᵀ
    tilt[:, 0, 0], tilt[:, 0, 1], tilt[:, 0, 2] = cr, sr * cp, sr * sp
    tilt[:, 1, 0], tilt[:, 1, 1], tilt[:, 1, 2] = -sr, cr * cp, cr * sp
    tilt[:, 2, 1], tilt[:, 2, 2] = -sp, cp
    rot = tilt @ level  # world → camera
    a = world[None] - params[:, None, :3]  # (S, P, 3)
    lvl = a @ level.transpose(0, 2, 1)  # level-camera coordinates (right, down, forward)
    xc = lvl @ tilt.transpose(0, 2, 1)
    front = xc[..., 2] > _MIN_DEPTH_M
    valid = front.all(axis=1)
    inv = 1.0 / np.where(front, xc[..., 2], 1.0)
    m = 2 * npt + len(priors)
    r = np.empty((n, m))
    j = np.zeros((n, m, N_PARAMS))
    r[:, :npt] = (fx * xc[..., 0] * inv + cx - image[:, 0]) / sigma_px
    r[:, npt:2 * npt] = (fy * xc[..., 1] * inv + cy - image[:, 1]) / sigma_px
    # d(camera coords)/d(x, y, z, ψ, roll, pitch), (S, P, 3, 6)
    d = np.empty((n, npt, 3, N_PARAMS))
    d[..., :3] = -rot[:, None]
    for i in range(3):  # ψ: the level coordinates turn by (l2, 0, −l0), then tilt
        d[..., i, 3] = tilt[:, i, 0, None] * lvl[..., 2] - tilt[:, i, 2, None] * lvl[..., 0]
    d[..., 0, 4], d[..., 1, 4], d[..., 2, 4] = xc[..., 1], -xc[..., 0], 0.0  # roll
    y1 = sr[:, None] * xc[..., 0] + cr[:, None] * xc[..., 1]  # pitch: down coordinate before the roll
    d[..., 0, 5], d[..., 1, 5], d[..., 2, 5] = sr[:, None] * xc[..., 2], cr[:, None] * xc[..., 2], -y1
    j[:, :npt] = (fx / sigma_px) * inv[..., None] * (d[..., 0, :] - (xc[..., 0] * inv)[..., None] * d[..., 2, :])
    j[:, npt:2 * npt] = (fy / sigma_px) * inv[..., None] * (d[..., 1, :] - (xc[..., 1] * inv)[..., None] * d[..., 2, :])
    for row, (i, value, sigma, wraps) in enumerate(priors, start=2 * npt):
        dv = params[:, i] - value
        r[:, row] = (wrap_angle(dv) if wraps else dv) / sigma
        j[:, row, i] = 1.0 / sigma
    return r, j, valid


def _chi2(r: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Per-start cost Σ r²; ∞ for a start with a corner behind the camera (it can never win nor be taken)."""
    return np.where(valid, np.einsum("sm,sm->s", r, r), np.inf)


def _initial_params(world: np.ndarray, image: np.ndarray, k: tuple, starts: np.ndarray,
                    camera_height_m: float, add_linear_start: bool) -> np.ndarray:
    """(S, 6) start parameters: the given (x, y, z, ψ) rows, then the linear fit's; roll = pitch = 0."""
    st = np.asarray(starts, dtype=float).reshape(-1, 4)
    lin = linear_start(world, image, k, camera_height_m) if add_linear_start else None
    if lin is not None:
        st = np.vstack([st, lin])
    return np.concatenate([st, np.zeros((st.shape[0], 2))], axis=1)


def _priors(camera_height_m: float, height_sigma_m: float, tilt_sigma_rad: float,
            yaw_prior: tuple[float, float] | None) -> list[tuple[int, float, float, bool]]:
    """(parameter index, value, σ, wraps) of each prior residual: height, roll, pitch, the optional yaw."""
    priors = [(2, float(camera_height_m), float(height_sigma_m), False), (4, 0.0, float(tilt_sigma_rad), False),
              (5, 0.0, float(tilt_sigma_rad), False)]
    if yaw_prior is not None:
        priors.append((3, float(yaw_prior[0]), float(yaw_prior[1]), True))
    return priors


def _damped_step(r: np.ndarray, j: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """(S, 6) Levenberg–Marquardt step of every start."""
    eye = np.eye(N_PARAMS)
    a = np.einsum("smi,smj->sij", j, j)
    g = np.einsum("smi,sm->si", j, r)
    # Marquardt's scaling: damp each parameter by its own curvature (metres and radians differ)
    damp = lam[:, None, None] * (a * eye + 1e-9 * eye)
    return -np.linalg.solve(a + damp, g[..., None])[..., 0]


def _out_of_the_race(it: int, p: np.ndarray, cost: np.ndarray, done: np.ndarray) -> np.ndarray:
    """(S,) starts not worth more steps because of where the best start is."""
    if p.shape[0] == 1:  # tracking: one start, the best by definition (a tenth of the loop's numpy calls saved)
        return done
    # a start still far above the best one after two steps will not overtake it (a competing flip
    # minimum is within a few χ² by then), and one that has come next to the best one is in its basin
    best = int(np.argmin(cost))
    behind = cost - cost[best]
    near = np.all(np.abs(p - p[best]) < _SAME_BASIN, axis=1)
    return ((it >= 1) & (behind > max(25.0, cost[best]))) | (done[best] & near)


def _levenberg_marquardt(p: np.ndarray, r: np.ndarray, j: np.ndarray, cost: np.ndarray, args: tuple,
                         iterations: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """All starts at once, each with its own λ, until each has converged or dropped out: (p, r, j, cost)."""
    # λ starts (and stays) tiny: along a single tag's weak yaw ridge the normal matrix's eigenvalue is ~1e-5
    # of its diagonal, and even λ = 1e-4 of the diagonal slowed the steps there to a crawl (8 steps, not 3)
    lam = np.full(p.shape[0], 1e-8)
    done = np.zeros(p.shape[0], dtype=bool)
    for it in range(iterations):
        step = _damped_step(r, j, lam)
        # a step this small changes nothing that matters: stop before paying for its residuals
        done |= np.all(np.abs(step) < _STEP_TOL, axis=1) & np.isfinite(cost)
        if np.all(done):
            break
        trial = p + step
        r2, j2, ok2 = _residuals_and_jacobian(trial, *args)
        cost2 = _chi2(r2, ok2)
        better = cost2 < cost
        # converged when the step changes χ² by less than 1e-3 either way (far below the noise), or when λ
        # grew this large without finding a way down
        flat = np.abs(np.subtract(cost, cost2, out=np.full_like(cost, np.inf), where=np.isfinite(cost2)))
        p = np.where(better[:, None], trial, p)
        r = np.where(better[:, None], r2, r)
        j = np.where(better[:, None, None], j2, j)
        lam = np.where(better, np.maximum(lam * 0.1, 1e-10), lam * 10.0)
        cost = np.where(better, cost2, cost)
        done |= (flat < 1e-3 * (1.0 + cost)) | (lam > 1e4) | ~np.isfinite(cost)
        # Gauss–Newton converges quadratically near the minimum: after an accepted step this short the next
        # one would be under _STEP_TOL, so it is not worth another evaluation
        done |= better & np.all(np.abs(step) < 10.0 * _STEP_TOL, axis=1)
        done |= _out_of_the_race(it, p, cost, done)
        if np.all(done):
            break
    return p, r, j, cost


def _solution(p: np.ndarray, r: np.ndarray, j: np.ndarray, cost: np.ndarray, n_tags: int,
              corner_sigma_px: float) -> LevelPoseSolution | None:
    """The lowest-cost start as a LevelPoseSolution, with its per-tag residuals and covariance."""
    best = int(np.argmin(cost))
    if not np.isfinite(cost[best]):
        return None
    pix = r[best, :8 * n_tags] * corner_sigma_px  # u residuals then v residuals, each (4 n)
    sq = (pix[:4 * n_tags] ** 2 + pix[4 * n_tags:] ** 2).reshape(n_tags, 4)
    tag_rms = np.sqrt(sq.mean(axis=1) / 2.0)
    try:
        cov = np.linalg.inv(j[best].T @ j[best])
    except np.linalg.LinAlgError:
        cov = np.full((N_PARAMS, N_PARAMS), np.inf)
    b = p[best]
    return LevelPoseSolution(b[:3].copy(), wrap_angle(b[3]), float(b[4]), float(b[5]),
                             float(np.sqrt(np.mean(sq) / 2.0)), tag_rms, float(cost[best]), cov, p.shape[0])


def solve_level_pose(world_corners_m: np.ndarray, image_corners_px: np.ndarray, k: tuple[float, float, float, float],
                     starts: np.ndarray, camera_height_m: float, height_sigma_m: float = 0.01,
                     yaw_prior: tuple[float, float] | None = None, corner_sigma_px: float = 0.1,
                     tilt_sigma_rad: float = math.radians(0.5), iterations: int = 12,
                     add_linear_start: bool = True) -> LevelPoseSolution | None:
    """Best pose for tags with world corners (n, 4, 3) seen at image corners (n, 4, 2) (undistorted px).

    k = (fx, fy, cx, cy), OpenCV pixel convention. starts: (S, 4) rows (x, y, z, ψ), roll and pitch start
    at 0; the linear fit (linear_start) is added unless add_linear_start is False. yaw_prior = (ψ, σ) in rad. None if no start keeps
    every corner in front of the camera.
    """
    world = np.asarray(world_corners_m, dtype=float).reshape(-1, 3)
    image = np.asarray(image_corners_px, dtype=float).reshape(-1, 2)
    p = _initial_params(world, image, k, starts, camera_height_m, add_linear_start)
    priors = _priors(camera_height_m, height_sigma_m, tilt_sigma_rad, yaw_prior)
    args = (world, image, k, float(corner_sigma_px), priors)
    r, j, ok = _residuals_and_jacobian(p, *args)
    cost = _chi2(r, ok)
    if not np.isfinite(cost).any():
        return None
    p, r, j, cost = _levenberg_marquardt(p, r, j, cost, args, iterations)
    return _solution(p, r, j, cost, world.shape[0] // 4, corner_sigma_px)
