"""The modelled cost of one localisation result, for the lock-step worker (sim_harness/lockstep_worker.py).

A linear model of each stage's own compute, fitted to measurements (`python -m sim_harness.stage_timing
costs --write`, the frames of a harness run replayed; each frame's time the least of three passes, so that a
busy machine's preemptions do not enter the model), stored in sim_harness/configs/compute_costs.json with
where and when it was measured. In lock-step a result appears K × this after its job started, the same in
every run, whatever the machine is doing.

- detection: intercept + per region searched + per 1000 decimated pixels searched + per quad decoded (what
  the detector did: firmware_py.localization.detector.DetectWork);
- pose: intercept + per tag detected + per start of the solve (1 when tracked from the last pose; a search
  from scratch, after a lost view, starts from several), and nothing when no tag was found (no solve).
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass

import numpy as np

from firmware_py.localization.localizer import Located

COSTS_FILE = os.path.join(os.path.dirname(__file__), "configs", "compute_costs.json")


@dataclass(frozen=True)
class CostModel:
    detect_ms: float  # intercept, per frame
    detect_per_region_ms: float
    detect_per_kpx_ms: float  # per 1000 pixels of the decimated images searched
    detect_per_tag_ms: float  # per quad decoded
    pose_ms: float  # intercept, when a solve runs
    pose_per_tag_ms: float
    pose_per_start_ms: float
    measured_on: str = ""  # machine, load, date, frames

    @staticmethod
    def features(located: Located) -> tuple[np.ndarray, np.ndarray]:
        """(detection features, pose features) of one result, in the coefficients' order."""
        w = located.work
        solved = bool(located.detections)
        return (np.array([1.0, w.regions, w.decimated_px / 1e3, w.tags]),
                np.array([float(solved), float(len(located.detections)) * solved, float(located.solve_starts)]))

    def seconds(self, located: Located) -> float:
        """The modelled compute of this result (detection and pose), K = 1."""
        det, pose = self.features(located)
        ms = float(det @ [self.detect_ms, self.detect_per_region_ms, self.detect_per_kpx_ms, self.detect_per_tag_ms])
        ms += float(pose @ [self.pose_ms, self.pose_per_tag_ms, self.pose_per_start_ms])
        return max(0.0, ms) * 1e-3

    @classmethod
    def fit(cls, detect_x: np.ndarray, detect_ms: np.ndarray, pose_x: np.ndarray, pose_ms: np.ndarray,
            measured_on: str) -> CostModel:
        """Least squares, each stage on its own rows (features from `features`, times in ms)."""
        d, *_ = np.linalg.lstsq(np.asarray(detect_x, float), np.asarray(detect_ms, float), rcond=None)
        p, *_ = np.linalg.lstsq(np.asarray(pose_x, float), np.asarray(pose_ms, float), rcond=None)
        return cls(*(float(v) for v in (*d, *p)), measured_on=measured_on)

    def save(self, path: str = COSTS_FILE) -> None:
        with open(path, "w") as fh:
            json.dump(asdict(self), fh, indent=2)
            fh.write("\n")

    @classmethod
    def load(cls, path: str = COSTS_FILE) -> CostModel:
        with open(path) as fh:
            return cls(**json.load(fh))
