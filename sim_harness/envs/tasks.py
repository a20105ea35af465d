"""Task sampling: a path from the paper's ranges (section 3.1), a start and a target distance along it.

Starts (`sim.start` in the config):
- `paper`: lines and sines start at (0, 0) heading +x, as in the paper. Circles cannot: their centre (0, 0)
  has no closest point, so s and d_e jump with the first centimetres of gait sway (measured with LOS on 16
  centre-start circles: 6 ended within 2 steps, 9 more "reached" the target by a jump of s while 0.5-1.5 m
  off the path). A circle starts at (0, −ρ) heading along its tangent ±0.5 rad, the path R − ρ ∈ [−1.5, 1.5]
  m to the left or right as for lines, ρ ≥ 0.5 m.
- Either way, the training environments keep only starts from which a board is keepable
  (`sim.boards_in_view`): the daemon does not start following without a fix (a third of the r = 3 m circles'
  outside starts lie beyond the arena's south wall).
- `around_path`: every kind starts beside its path point nearest x = 0 (a circle's at (0, −R)), offset
  sideways by `start_offset_m` (+ = left of the direction of travel, as d_p) and
  heading `start_heading_rad` off the tangent there: far off, heading away, heading backwards. A circle keeps
  ρ ≥ 0.5 m from its centre for the reason above.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from firmware_py.paths import parse_path
from sim_harness.config import SimCfg

PATH_KINDS = ("line", "sine", "circle")
MIN_CENTRE_DISTANCE_M = 0.5  # a circle start this near its centre would make s ill-defined


@dataclass(frozen=True)
class Task:
    path_spec: str
    start: tuple[float, float, float]  # head x_m, y_m, yaw_rad
    target_distance_m: float


def sample_path_spec(rng: np.random.Generator, sim: SimCfg, kinds=PATH_KINDS) -> str:
    kind = kinds[int(rng.integers(len(kinds)))]
    u = lambda pair: float(rng.uniform(*pair))
    if kind == "line":
        return f"line:y={u(sim.line_y_m):.4f}"
    if kind == "sine":
        return f"sine:a={u(sim.sine_a_m):.4f},w={u(sim.sine_w_rad_m):.4f},phi={u(sim.sine_phi_m):.4f}"
    return f"circle:r={u(sim.circle_r_m):.4f}"


def _around_path_start(rng, sim: SimCfg, spec: str) -> tuple[float, float, float]:
    path = parse_path(spec)
    s0 = -math.pi / 2 * path.r_m if spec.startswith("circle") else 0.0  # circle: the point (0, −R)
    px, py = path.point_at(s0)
    tangent = path.tangent_yaw_at(s0)
    lo, hi = sim.start_offset_m
    if spec.startswith("circle"):  # + offset = towards the centre; keep the start off it
        hi = min(hi, path.r_m - MIN_CENTRE_DISTANCE_M)
        lo = min(lo, hi)
    offset = float(rng.uniform(lo, hi))
    # not wrap_angle: (−π, π] here keeps the fixed suite's backwards starts (policies/suite.py) at +3.1416, as
    # the shipped reports list them (docs/conventions.md, angles)
    heading = tangent + float(rng.uniform(*sim.start_heading_rad))
    return (float(px - offset * math.sin(tangent)), float(py + offset * math.cos(tangent)),
            float(math.atan2(math.sin(heading), math.cos(heading))))


def _paper_start(rng, spec: str) -> tuple[float, float, float]:
    if not spec.startswith("circle"):
        return (0.0, 0.0, 0.0)
    r = float(spec.split("=")[1])
    offset = float(rng.uniform(-1.5, min(1.5, r - MIN_CENTRE_DISTANCE_M)))  # d_p at the start
    return (0.0, -(r - offset), float(rng.uniform(-0.5, 0.5)))


MAX_START_DRAWS = 50  # starts drawn for one task before its path is given up for another


def sample_task(rng: np.random.Generator, sim: SimCfg, kinds=PATH_KINDS, path_spec: str | None = None,
                accept_start: Callable[[tuple], bool] | None = None) -> Task:
    """A task; with `path_spec` given, only its start and target distance are drawn. `accept_start` (the
    training envs: a board is keepable from there) redraws the start until it accepts one, and draws a new
    path (unless one is given) when none of MAX_START_DRAWS starts is accepted."""
    while True:
        spec = path_spec or sample_path_spec(rng, sim, kinds)
        for _ in range(MAX_START_DRAWS):
            start = _around_path_start(rng, sim, spec) if sim.start == "around_path" else _paper_start(rng, spec)
            if accept_start is None or accept_start(start):
                return Task(spec, start, float(rng.uniform(*sim.target_distance_m)))
        if path_spec:
            raise ValueError(f"{path_spec}: no start of sim.start={sim.start!r} has a board in view")
