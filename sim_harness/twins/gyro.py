"""The D435i's gyro (a Bosch BMI055) in simulation: the MuJoCo head_gyro's true rate, sampled on the gyro's
own grid (200 or 400 Hz) and given the BMI055's noise and bias.

From the BMI055 data sheet (Bosch Sensortec, BST-BMI055-DS000, gyroscope specification; docs/sim_model.md):
- rate noise density 0.014 °/s/√Hz: white noise of σ = density · √(rate / 2) per sample (the band up to
  Nyquist), 0.14 °/s at 200 Hz;
- zero-rate offset ±1 °/s: each axis's turn-on bias is drawn once per run, Gaussian with σ = 1/3 °/s (the
  data sheet's ±1 °/s as 3σ; an uncalibrated part, which the head estimator must not trust blindly);
- the data sheet gives no in-run bias instability; it gives the offset's temperature drift, 0.015 °/s/K.
  The bias wanders as a random walk that reaches that much in 10 minutes (as if the head's temperature
  wandered by 1 K over a run): 0.015 °/s / √600 s per √s. This last figure is our assumption, not Bosch's.

The physics runs at 100 Hz and the harness ticks at 50 Hz, so the true rate is known once per tick. The twins
give GyroTwin the tick's mean yaw rate (`CameraRate`: from the camera's yaw at both ends of the tick), held over the tick's samples, so the samples integrate to the camera's true turn: the pan slews at
6 rad/s within a few ms, which samples interpolated between two point readings a tick apart would integrate
wrong by up to ~0.03 rad a slew (measured: 1.4° of yaw error a second against the head's true yaw).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_harness import model as sim

DEG = math.pi / 180.0


@dataclass(frozen=True)
class Bmi055:
    noise_density_rad_s_sqrt_hz: float = 0.014 * DEG
    turn_on_bias_sigma_rad_s: float = (1.0 / 3.0) * DEG
    bias_walk_rad_s_sqrt_s: float = 0.015 * DEG / math.sqrt(600.0)


class GyroTwin:
    """Samples on the grid k / rate_hz; `advance(t_s, true_rate)` returns those in (last t, t_s]."""

    def __init__(self, rate_hz: float, seed: int, spec: Bmi055 | None = None, noisy: bool = True):
        self.rate_hz = float(rate_hz)
        self.spec = spec or Bmi055()
        self.noisy = noisy
        self._rng = np.random.default_rng([seed, 0x6B70])
        self.bias_rad_s = (self._rng.standard_normal(3) * self.spec.turn_on_bias_sigma_rad_s
                           if noisy else np.zeros(3))
        self._last: tuple[float, np.ndarray] | None = None
        self._next_k: int | None = None

    @property
    def sample_sigma_rad_s(self) -> float:
        return self.spec.noise_density_rad_s_sqrt_hz * math.sqrt(self.rate_hz / 2.0)

    def advance(self, t_s: float, true_rate_rad_s: np.ndarray, hold: bool = False) -> list[tuple[float, np.ndarray]]:
        """The samples (time s, rate xyz rad/s) due in (previous t_s, t_s]; none on the first call. `hold`: the
        rate is the interval's mean, every sample in it measures it (else interpolated from the last call's)."""
        rate = np.asarray(true_rate_rad_s, dtype=float)
        out: list[tuple[float, np.ndarray]] = []
        if self._last is None:
            self._next_k = math.floor(t_s * self.rate_hz + 1e-9) + 1
        else:
            t0, r0 = self._last
            while self._next_k / self.rate_hz <= t_s + 1e-9:
                t = self._next_k / self.rate_hz
                w = 1.0 if hold or t_s <= t0 else (t - t0) / (t_s - t0)
                out.append((t, self._measured(r0 + w * (rate - r0))))
                self._next_k += 1
        self._last = (t_s, rate)
        return out

    def _measured(self, true_rate: np.ndarray) -> np.ndarray:
        if not self.noisy:
            return true_rate
        dt = 1.0 / self.rate_hz
        self.bias_rad_s = self.bias_rad_s + self._rng.standard_normal(3) * self.spec.bias_walk_rad_s_sqrt_s * math.sqrt(dt)
        return true_rate + self.bias_rad_s + self._rng.standard_normal(3) * self.sample_sigma_rad_s


class CameraRate:
    """The camera's true angular rate over the tick just simulated (IMU axes: x right, y down, z forward): the
    yaw rate as the exact mean over the tick (the camera's yaw at both ends), the other axes from the sensor."""

    def __init__(self, idx: sim.SnakeIndex):
        self.idx = idx
        self._last: tuple[float, float] | None = None

    def __call__(self, t_s: float, data) -> np.ndarray:
        yaw = sim.camera_yaw(data, self.idx)
        rate = sim.camera_gyro(data, self.idx)
        if self._last is not None and t_s > self._last[0]:
            turn = math.remainder(yaw - self._last[1], 2.0 * math.pi)
            rate[1] = -turn / (t_s - self._last[0])  # the IMU's y points down: a turn to the left is −y
        self._last = (t_s, yaw)
        return rate
