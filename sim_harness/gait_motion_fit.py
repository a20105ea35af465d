"""Fit firmware_py.gait_motion's FIT (where the commanded gait takes the head) from MuJoCo runs.

    .venv/bin/python -m sim_harness.gait_motion_fit            # fit, validate, print the table and the constants
    .venv/bin/python -m sim_harness.gait_motion_fit --write    # … and write them into firmware_py/gait_motion.py

The runs: the harness's robot (sim_harness/model.py, the shipped config's gait and module size) driven at the
50 Hz tick with the gait as the daemon commands it: a start ramp, an offset that changes every policy period
(a random walk with jumps, within the offset limit, as a controller's does), stretches at the slowed amplitude
(localization.slow_amplitude_scale) and at other frequencies. The fit: Levenberg–Marquardt on the error of the
model's prediction from a pose (every 0.2 s of the fit runs) to 0.25, 0.5, 1 and 2 s later, against the true
head; the σ growth from the RMS of those errors. Validation on runs of other seeds, with the model's turn and
with the simulated BMI055 (sim_harness/twins/gyro.py) giving the yaw instead.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from firmware_py import gait_motion as gm
from firmware_py.config import load_config
from firmware_py.gait import GaitParams, gait_angles
from sim_harness import model as sim
from sim_harness.harness import DEFAULT_CONFIG
from sim_harness.twins.gyro import GyroTwin

HORIZONS_S = (0.25, 0.5, 1.0, 2.0)
YAW_WEIGHT_M = 0.2  # a yaw error of 0.05 rad weighs as 1 cm of position in the fit
ANCHOR_EVERY_S = 0.2
FIT_SEEDS, VALIDATION_SEEDS = (1, 2, 3, 4, 5, 6), (101, 102, 103)
EPISODE_S = 60.0
FREQS_HZ = (0.5, 0.5, 0.35, 0.5, 0.7, 0.5)  # mostly the configured one; others to fit the speed's scaling
LOG_KEYS = ("speed_alpha0_rad", "offset_lag_s")  # fitted as logarithms: they must stay positive


@dataclass
class Episode:
    """Per tick k (at t_k, the command held over [t_k, t_k+1)): the gait inputs and the true head at t_k."""

    tick_s: float
    phase: np.ndarray
    amp: np.ndarray
    freq: np.ndarray
    offset: np.ndarray
    xy: np.ndarray  # [K, 2]
    yaw: np.ndarray  # unwrapped
    gyro_yaw_step: np.ndarray  # the simulated gyro's yaw change over each tick (noisy, biased)


def offset_walk(rng: np.random.Generator, n_steps: int, limit: float) -> np.ndarray:
    """A controller-like offset per policy period: mean-reverting steps, now and then a jump."""
    out, phi = np.empty(n_steps), 0.0
    for i in range(n_steps):
        phi += -0.08 * phi + rng.normal(0.0, 0.06)
        if rng.random() < 0.02:
            phi = rng.uniform(-limit, limit)
        phi = float(np.clip(phi, -limit, limit))
        out[i] = phi
    return out


def amplitude_scales(rng: np.random.Generator, n: int, tick_s: float, slow: float) -> np.ndarray:
    """1, with stretches of 1-3 s at the slowed amplitude (an ageing fix) every ~10 s."""
    scale = np.ones(n)
    t = rng.uniform(5.0, 10.0)
    while t < n * tick_s:
        a, b = round(t / tick_s), round((t + rng.uniform(1.0, 3.0)) / tick_s)
        scale[a:b] = slow
        t += rng.uniform(6.0, 14.0)
    return scale


def simulate(seed: int, gait: GaitParams, policy_period_s: float, tick_s: float, slow: float, robot) -> Episode:
    rng = np.random.default_rng([seed, 0x6A17])
    freq = FREQS_HZ[seed % len(FREQS_HZ)]
    g = dataclasses.replace(gait, frequency_hz=freq)
    model = sim.build_model(robot=robot)
    data = mujoco.MjData(model)
    idx = sim.SnakeIndex.of(model)
    sim.reset(model, data, idx, 0.0, 0.0, rng.uniform(-math.pi, math.pi))
    k, n = sim.substeps(model, tick_s), round(EPISODE_S / tick_s)
    per_step = round(policy_period_s / tick_s)
    offsets = np.repeat(offset_walk(rng, n // per_step + 1, gait.offset_limit_rad), per_step)[:n]
    t = np.arange(n) * tick_s
    amp = gait.amplitude_rad * amplitude_scales(rng, n, tick_s, slow) * np.clip(t / g.period_s, 0.0, 1.0)
    xy, yaw = np.zeros((n + 1, 2)), np.zeros(n + 1)
    for i in range(n + 1):
        pose = sim.head_pose(data, idx)
        xy[i], yaw[i] = pose[:2], pose[2]
        if i < n:
            sim.set_joint_targets(data, idx, gait_angles(g, t[i], offsets[i], amp[i] / gait.amplitude_rad))
            mujoco.mj_step(model, data, nstep=k)
    yaw = np.unwrap(yaw)
    return Episode(tick_s, 2 * math.pi * freq * t, amp, np.full(n, freq), offsets, xy[:n], yaw[:n],
                   gyro_steps(seed, tick_s, np.diff(yaw) / tick_s))


def gyro_steps(seed: int, tick_s: float, true_rate: np.ndarray) -> np.ndarray:
    """The BMI055 twin at 200 Hz on each tick's true mean yaw rate: its samples over the tick, integrated (the
    pan held still: the camera turns with the head)."""
    gyro = GyroTwin(200.0, seed)
    gyro.advance(0.0, np.zeros(3))
    steps = np.zeros(len(true_rate))
    for i, rate in enumerate(true_rate):
        samples = gyro.advance((i + 1) * tick_s, np.array([0.0, 0.0, rate]))
        steps[i] = sum(r[2] for _, r in samples) / gyro.rate_hz
    return steps


def taken_offsets(fit: gm.GaitMotionFit, ep: Episode) -> np.ndarray:
    """φe at every tick: the commanded offsets through the model's lag."""
    lag = 1.0 - math.exp(-ep.tick_s / fit.offset_lag_s)
    out, phi = np.empty(len(ep.offset)), 0.0
    for i, cmd in enumerate(ep.offset):
        out[i] = phi
        phi += (cmd - phi) * lag
    return out


def predict(fit: gm.GaitMotionFit, ep: Episode, anchors: np.ndarray, gyro: bool = False) -> dict:
    """The model's head pose at each horizon after each anchor tick, from the true pose there."""
    taken = taken_offsets(fit, ep)
    body = gm.anchor(fit, ep.xy[anchors], ep.yaw[anchors], ep.phase[anchors], ep.amp[anchors], taken[anchors])
    out, last = {}, round(max(HORIZONS_S) / ep.tick_s)
    at = {round(h / ep.tick_s): h for h in HORIZONS_S}  # 0.25 s: the nearest tick
    for j in range(1, last + 1):
        i = anchors + j - 1
        yaw_step = ep.gyro_yaw_step[i] if gyro else None
        body = gm.step(fit, body, ep.tick_s, ep.amp[i], ep.freq[i], ep.offset[i], yaw_step,
                       (ep.phase[i], ep.amp[i]), (ep.phase[i + 1], ep.amp[i + 1]))
        if j in at:
            out[at[j]] = gm.head_pose(fit, body, ep.phase[i + 1], ep.amp[i + 1])
    return out


def anchors_of(ep: Episode) -> np.ndarray:
    last = len(ep.phase) - round(max(HORIZONS_S) / ep.tick_s) - 1
    return np.arange(round(2.0 / ep.tick_s), last, round(ANCHOR_EVERY_S / ep.tick_s))


def errors(fit: gm.GaitMotionFit, episodes: list[Episode], gyro: bool = False) -> dict:
    """horizon → (position errors m, yaw errors rad) over every anchor of every episode."""
    pos: dict = {h: [] for h in HORIZONS_S}
    yaw: dict = {h: [] for h in HORIZONS_S}
    for ep in episodes:
        a = anchors_of(ep)
        for h, (xy, y) in predict(fit, ep, a, gyro).items():
            k = a + round(h / ep.tick_s)
            pos[h].append(xy - ep.xy[k])
            yaw[h].append(y - ep.yaw[k])
    return {h: (np.concatenate(pos[h]), np.concatenate(yaw[h])) for h in HORIZONS_S}


def residuals(fit: gm.GaitMotionFit, episodes: list[Episode]) -> np.ndarray:
    e = errors(fit, episodes)
    return np.concatenate([np.concatenate([p.ravel(), YAW_WEIGHT_M * y]) for p, y in e.values()])


def to_params(fit: gm.GaitMotionFit) -> np.ndarray:
    v = fit.as_vector()
    for k in LOG_KEYS:
        v[gm.MODEL_KEYS.index(k)] = math.log(v[gm.MODEL_KEYS.index(k)])
    return v


def from_params(p: np.ndarray, base: gm.GaitMotionFit) -> gm.GaitMotionFit:
    v = np.array(p, dtype=float)
    for k in LOG_KEYS:
        v[gm.MODEL_KEYS.index(k)] = math.exp(v[gm.MODEL_KEYS.index(k)])
    return gm.GaitMotionFit.from_vector(v, base)


def levenberg_marquardt(base: gm.GaitMotionFit, episodes: list[Episode], iterations: int = 25) -> gm.GaitMotionFit:
    """Least squares of `residuals` over the model's constants (finite-difference Jacobian)."""
    p, lam = to_params(base), 1e-2
    r = residuals(from_params(p, base), episodes)
    for it in range(iterations):
        jac = np.empty((len(r), len(p)))
        for j in range(len(p)):
            dp = np.zeros(len(p))
            dp[j] = 1e-5 * max(1.0, abs(p[j]))
            jac[:, j] = (residuals(from_params(p + dp, base), episodes) - r) / dp[j]
        jtj, jtr = jac.T @ jac, jac.T @ r
        while True:
            step = -np.linalg.solve(jtj + lam * np.diag(np.diag(jtj) + 1e-12), jtr)
            r_new = residuals(from_params(p + step, base), episodes)
            if r_new @ r_new < r @ r:
                p, r, lam = p + step, r_new, lam * 0.3
                break
            lam *= 10.0
            if lam > 1e8:
                return from_params(p, base)
        print(f"  iteration {it + 1}: rms {math.sqrt(r @ r / len(r)) * 100:.2f} cm", file=sys.stderr)
    return from_params(p, base)


def sigma_fit(fit: gm.GaitMotionFit, episodes: list[Episode]) -> gm.GaitMotionFit:
    """σ growth: the RMS position error at h as √((a·h)² + (b·h²)²), the yaw's as c·h (least squares)."""
    e = errors(fit, episodes)
    h = np.array(HORIZONS_S)
    pos_ms = np.array([np.mean(np.sum(p ** 2, axis=1)) / 2.0 for p, _ in e.values()])  # per axis
    yaw_ms = np.array([np.mean(y ** 2) for _, y in e.values()])
    ab = np.linalg.lstsq(np.column_stack([h ** 2, h ** 4]), pos_ms, rcond=None)[0]
    c2 = float(np.sum(yaw_ms * h ** 2) / np.sum(h ** 4))
    return dataclasses.replace(fit, sigma_pos_rate_m_s=math.sqrt(max(ab[0], 1e-8)),
                               sigma_pos_curve_m_s2=math.sqrt(max(ab[1], 1e-8)), sigma_yaw_rate_rad_s=math.sqrt(c2))


def table(fit: gm.GaitMotionFit, episodes: list[Episode]) -> str:
    rows = ["| after | position median / p95 (gait) | yaw median / p95 (gait) | position (gyro) | yaw (gyro) |",
            "|---|---|---|---|---|"]
    plain, gyro = errors(fit, episodes), errors(fit, episodes, gyro=True)
    for h in HORIZONS_S:
        cells = []
        for e in (plain, gyro):
            d, y = np.hypot(*e[h][0].T), np.abs(e[h][1])
            cells += [f"{np.median(d) * 100:.1f} / {np.percentile(d, 95) * 100:.1f} cm",
                      f"{np.degrees(np.median(y)):.2f} / {np.degrees(np.percentile(y, 95)):.2f}°"]
        rows.append(f"| {h:g} s | {cells[0]} | {cells[1]} | {cells[2]} | {cells[3]} |")
    return "\n".join(rows)


def fit_text(fit: gm.GaitMotionFit, provenance: str) -> str:
    fields = [f"{k}={getattr(fit, k):.5g}" for k in (*gm.MODEL_KEYS, "sigma_pos_rate_m_s", "sigma_pos_curve_m_s2",
                                                       "sigma_yaw_rate_rad_s")]
    lines, line = [], "   "
    for f in fields:
        if len(line) + len(f) + 2 > 108:
            lines.append(line.rstrip())
            line = "   "
        line += f" {f},"
    lines.append(line.rstrip())
    body = "\n".join(lines)
    return (f"FIT = GaitMotionFit(\n{body}\n    fitted_for={fit.fitted_for!r},\n)\n"
            f"FIT_PROVENANCE = (\n    {provenance!r}\n)\n")


def write_fit(text: str) -> None:
    path = Path(gm.__file__)
    src = path.read_text()
    new = re.sub(r"(# BEGIN FIT[^\n]*\n).*?(# END FIT)", lambda m: m.group(1) + text + m.group(2), src, flags=re.S)
    path.write_text(new)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=DEFAULT_CONFIG, help="harness config (its gait, rates and robot)")
    ap.add_argument("--write", action="store_true", help="write the constants into firmware_py/gait_motion.py")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    tick_s, g, loc = 1.0 / cfg.rates.tick_hz, cfg.gait, cfg.localization
    make = lambda s: simulate(s, g, cfg.rates.policy_period_s, tick_s, loc.slow_amplitude_scale, cfg.robot)
    print(f"simulating {len(FIT_SEEDS) + len(VALIDATION_SEEDS)} runs of {EPISODE_S:g} s …", file=sys.stderr)
    fit_runs, val_runs = [make(s) for s in FIT_SEEDS], [make(s) for s in VALIDATION_SEEDS]
    base = dataclasses.replace(gm.FIT, fitted_for=(g.phase_lag_rad, g.n_joints, cfg.robot.module_length_m))
    fit = sigma_fit(levenberg_marquardt(base, fit_runs), val_runs)
    report = table(fit, val_runs)
    provenance = (f"python -m sim_harness.gait_motion_fit: {len(FIT_SEEDS)} MuJoCo runs of {EPISODE_S:g} s "
                  f"(seeds {FIT_SEEDS}), gait α {g.amplitude_rad} rad, δ {g.phase_lag_rad} rad, f {sorted(set(FREQS_HZ))} Hz, "
                  f"offset walk within ±{g.offset_limit_rad} rad, slowed ×{loc.slow_amplitude_scale}; validated on seeds "
                  f"{VALIDATION_SEEDS}")
    print(report)
    text = fit_text(fit, provenance)
    print(text)
    if args.write:
        write_fit(text)
        print(f"written into {gm.__file__}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
