"""Where the pan axis points: the board it follows, the hand-over to the next board, and the acquire sweep.

Two aims (config `pan.aim`):
- "marker" (the default in both shipped configs): θ_PT = wrap(bearing(head → board centre) − θ_head). The
  camera looks at the board, so the board stays in the middle of the image as the robot drives past it, and
  the pan hands over to the next board before the current one is lost (`PanAim._handover`).
- "square" (the paper, eq. 3 generalised): θ_PT = wrap(β_m − θ_head), the image plane parallel to the
  marker's. It lets a board slide out of view once the robot is sideways of it by ~0.6 × its distance.
"""
from __future__ import annotations

import math

import numpy as np

from firmware_py.angles import wrap_angle

from .geometry import PAN_LIMIT_RAD
from .marker_map import Marker, MarkerMap

AIMS = ("marker", "square")
HANDOVER_HOLD_CALLS = 75  # a board just handed over to is kept this many calls (1.5 s at 50 Hz)
_CURRENT_SLACK_RAD = math.radians(10.0)  # the current board's slack on the hand-over rules (hysteresis)


def search_pan_angle(elapsed_s: float, start_rad: float = 0.0, direction: int = 1, sweep_rad_s: float = 1.0,
                     limit_rad: float = PAN_LIMIT_RAD) -> float:
    """Acquire sweep: a triangle wave between ±limit at `sweep_rad_s`, from `start_rad` heading `direction`.

    Start where the marker was last seen (the last pan command), heading the way it was drifting, so a marker
    lost off one edge is usually found within the first leg. Pure function of time: the loop needs no state.
    """
    if limit_rad <= 0:
        return 0.0
    span = 2.0 * limit_rad
    # unfold the triangle into a sawtooth coordinate u ∈ [0, 2·span): u < span rising, else falling
    start = float(np.clip(start_rad, -limit_rad, limit_rad)) + limit_rad
    u0 = start if direction >= 0 else 2.0 * span - start
    u = (u0 + sweep_rad_s * max(0.0, elapsed_s)) % (2.0 * span)
    pos = u if u <= span else 2.0 * span - u
    return pos - limit_rad


class PanAim:
    """The board the pan follows (`marker_id`, set by the estimator on each fix) and the pan command for it."""

    def __init__(self, marker_map: MarkerMap, limit_rad: float, switch_margin_rad: float, aim: str = "square",
                 max_obliqueness_rad: float = math.radians(45.0), max_range_m: float = 5.0):
        if aim not in AIMS:
            raise ValueError(f"aim must be 'square' or 'marker', got {aim!r}")
        self.marker_map, self.aim = marker_map, aim
        self.limit_rad, self.switch_margin_rad = float(limit_rad), float(switch_margin_rad)
        self.max_obliqueness_rad, self.max_range_m = float(max_obliqueness_rad), float(max_range_m)
        self.marker_id: int | None = None
        self._last_cmd_rad: float | None = None
        self._hold = 0  # calls left during which a new board is kept (see _handover)
        self._centres: dict[int, np.ndarray] = {}

    @property
    def reach_rad(self) -> float:
        """The pan angle within which a board may be kept or chosen."""
        return self.limit_rad - self.switch_margin_rad

    def command(self, head_yaw_rad: float, head_xy_m=None, seen_ids=()) -> float | None:
        """The pan angle for the current board, clamped to ±limit; None before the first fix. `head_yaw_rad`
        and `head_xy_m` are the caller's best current estimates (predicted between fixes); `seen_ids` the
        markers of the last pose, preferred when handing over."""
        if self.marker_id is None:
            return None
        if self.aim == "marker" and head_xy_m is not None:
            self.marker_id = self._handover(head_xy_m, head_yaw_rad, set(seen_ids))
            target = wrap_angle(self.aim_yaw(self.marker_map.get(self.marker_id), head_xy_m) - head_yaw_rad)
        else:
            target = wrap_angle(self.marker_map.get(self.marker_id).beta_rad - head_yaw_rad)
        lim = self.limit_rad
        if abs(target) > lim:  # behind, in the pan's dead zone: wait at the limit on the side the pan is on,
            side = self._last_cmd_rad if self._last_cmd_rad else target  # never swing it round the front
            target = math.copysign(lim, side)
        self._last_cmd_rad = float(target)
        return self._last_cmd_rad

    def _feasible(self, m: Marker, here: np.ndarray, head_yaw_rad: float, slack_rad: float = 0.0) -> bool:
        pan = wrap_angle(self.aim_yaw(m, here) - head_yaw_rad)
        return (float(np.hypot(*(self.board_centre(m) - here))) <= self.max_range_m
                and abs(pan) <= min(self.reach_rad + slack_rad, self.limit_rad)
                and self.obliqueness(m, here) <= self.max_obliqueness_rad + slack_rad)

    def _handover(self, head_xy_m, head_yaw_rad: float, seen: set[int]) -> int:
        """The board the pan should look at: the current one while it is seen within max_obliqueness of
        face-on, within max_range_m and within the pan's reach less the switch margin; otherwise the board
        that is, seen most face-on (then nearest). Chosen from the map, so the pan turns to the next board
        before the current one is lost: the paper's future work, selecting a marker in the direction the
        head faces."""
        here = np.asarray(head_xy_m, dtype=float)
        current = self.marker_map.get(self.marker_id)
        # hysteresis: the head swings ±0.26 rad with the gait, so a board at the edge of the rules would be
        # dropped and taken back every half wave; the current board keeps 10° of slack on both rules, and a
        # board just handed over to is kept for HANDOVER_HOLD_CALLS calls if the pan reaches it
        self._hold = max(0, self._hold - 1)
        if current is not None and (self._feasible(current, here, head_yaw_rad, _CURRENT_SLACK_RAD)
                                    or (self._hold and self._feasible(current, here, head_yaw_rad,
                                                                      self.switch_margin_rad))):
            return current.id
        options = [m for m in self.marker_map.markers.values() if self._feasible(m, here, head_yaw_rad)]
        if not options:
            return self.marker_id
        now = self._last_cmd_rad or 0.0

        def swing(m) -> float:  # how far the pan must turn to it
            return abs(wrap_angle(self.aim_yaw(m, here) - head_yaw_rad) - now)

        # a board already in the image first, then the shortest swing of the pan (the view goes empty while
        # it turns: 6 rad/s at best), then the most face-on, then the nearest
        best = min(options, key=lambda m: (m.id not in seen, round(swing(m) / 0.35),
                                           round(self.obliqueness(m, here) / 0.17),
                                           float(np.hypot(*(self.board_centre(m) - here))), m.id))
        self._hold = HANDOVER_HOLD_CALLS
        return best.id

    def board_centre(self, marker: Marker) -> np.ndarray:
        """Centre of the board a tag sits on: the mean of the mapped tags within 0.6 m facing the same way
        (a board with two tags is looked at between them, so both stay in view)."""
        if marker.id not in self._centres:
            near = [m.position_m[:2] for m in self.marker_map.markers.values()
                    if np.hypot(*(m.position_m[:2] - marker.position_m[:2])) <= 0.6
                    and abs(wrap_angle(m.facing_yaw_rad - marker.facing_yaw_rad)) < 0.1]
            self._centres[marker.id] = np.mean(near, axis=0)
        return self._centres[marker.id]

    def aim_yaw(self, marker: Marker, from_xy) -> float:
        c = self.board_centre(marker)
        return math.atan2(c[1] - from_xy[1], c[0] - from_xy[0])

    def obliqueness(self, marker: Marker, from_xy) -> float:
        """How far off its face normal the board is seen (0 = face on)."""
        return abs(wrap_angle(self.aim_yaw(marker, from_xy) - marker.beta_rad))

    def reset(self) -> None:
        self.marker_id = None
        self._last_cmd_rad = None
