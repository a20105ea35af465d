"""Which boards the pan-mounted camera can keep in view, for N head poses × M boards at once (written once).

The rule is the aim rule of `pan.aim: marker` (docs/localization.md): the pan turns the camera to look at a
board's centre, so a board is *keepable* from a head pose while

- the pan angle that looks at it, |wrap(bearing(head → board centre) − θ_head)|, is within the pan's reach
  (the pan limit, less PanAim's switch margin where a caller asks for one);
- the board is within `max_range_m` of the head;
- it is seen within `max_obliqueness_rad` of face-on: |wrap(bearing − β)| with β the yaw along which the
  camera faces the board squarely.

`slack_rad` widens the two angle rules (the hysteresis a board already followed keeps). The daemon's PanAim
and the training environments use this one function; `margin_rad` says how far inside the rules the best
board is (negative: none is keepable), a smooth quantity a policy can learn to keep positive.

    geometry = BoardGeometry.of(marker_map)
    view = board_view(geometry, head_xy [N, 2], head_yaw [N], pan_limit_rad, max_range_m, max_obliqueness_rad)
    view.visible [N], view.margin_rad [N], view.keepable [N, M]

PanAim asks once per head pose (N = 1) and applies its slack variants (the current board's hysteresis, the
hold after a hand-over, the last resort's extra obliqueness) to the same view with `rule_slack`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from firmware_py.angles import wrap_angle

from .marker_map import MarkerMap

BOARD_RADIUS_M = 0.6  # tags this near each other and facing the same way are one board (looked at between them)
SAME_FACING_RAD = 0.1
OUT_OF_RANGE_MARGIN_RAD = -math.pi  # the margin of a board beyond max_range_m: no angle brings it back


@dataclass(frozen=True)
class BoardGeometry:
    """One row per marker of the map: the centre of the board it sits on and the board's β."""

    ids: np.ndarray  # [M] marker ids
    centre_xy_m: np.ndarray  # [M, 2] the board's centre (the mean of its tags)
    beta_rad: np.ndarray  # [M] yaw along which the camera faces the board squarely

    @classmethod
    def of(cls, marker_map: MarkerMap) -> BoardGeometry:
        markers = list(marker_map.markers.values())
        xy = np.array([m.position_m[:2] for m in markers], dtype=float).reshape(-1, 2)
        facing = np.array([m.facing_yaw_rad for m in markers], dtype=float)
        near = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) <= BOARD_RADIUS_M
        same = np.abs(wrap_angle(facing[:, None] - facing[None, :])) < SAME_FACING_RAD
        group = (near & same).astype(float)
        centres = group @ xy / group.sum(axis=1, keepdims=True)
        return cls(np.array([m.id for m in markers]), centres, np.array([m.beta_rad for m in markers], dtype=float))

    def same_board(self, row: int) -> np.ndarray:
        """[M] bool: the markers on the board of the marker in `row` (the same centre)."""
        return np.all(np.isclose(self.centre_xy_m, self.centre_xy_m[row]), axis=1)


@dataclass(frozen=True)
class BoardView:
    pan_rad: np.ndarray  # [N, M] the pan angle that looks at each board
    range_m: np.ndarray  # [N, M]
    obliqueness_rad: np.ndarray  # [N, M] 0 = face on
    keepable: np.ndarray  # [N, M] bool: all three rules hold
    margin_rad: np.ndarray  # [N] the best board's smaller angular slack (negative: no board keepable)

    @property
    def visible(self) -> np.ndarray:
        """[N] bool: at least one board keepable."""
        return self.margin_rad >= 0.0


class Bearings(NamedTuple):
    pan_rad: np.ndarray  # [N, M] the pan angle that looks at each board
    range_m: np.ndarray  # [N, M]
    obliqueness_rad: np.ndarray  # [N, M] 0 = face on


def board_bearings(geometry: BoardGeometry, head_xy_m: ArrayLike, head_yaw_rad: ArrayLike) -> Bearings:
    """The boards as seen from N head poses. (Column arithmetic, no [N, M, 2] temporaries: PanAim asks this
    every tick with N = 1, where the number of numpy calls is the cost.)"""
    xy = np.asarray(head_xy_m, dtype=float).reshape(-1, 2)
    yaw = np.asarray(head_yaw_rad, dtype=float).reshape(-1, 1)
    dx = geometry.centre_xy_m[:, 0] - xy[:, :1]
    dy = geometry.centre_xy_m[:, 1] - xy[:, 1:]
    bearing = np.arctan2(dy, dx)
    return Bearings(wrap_angle(bearing - yaw), np.hypot(dx, dy), np.abs(wrap_angle(bearing - geometry.beta_rad)))


def rule_slack(pan_rad: np.ndarray, range_m: np.ndarray, obliqueness_rad: np.ndarray, pan_limit_rad: float,
               max_range_m: float, max_obliqueness_rad: float, switch_margin_rad: float = 0.0,
               slack_rad: float = 0.0) -> np.ndarray:
    """The keepable rule: how far inside it each board is (the smaller of the pan's and the obliqueness's
    angular slack; ≥ 0: keepable; OUT_OF_RANGE_MARGIN_RAD beyond max_range_m). The pan reaches
    min(limit − switch margin + slack, limit)."""
    pan_slack = min(pan_limit_rad - switch_margin_rad + slack_rad, pan_limit_rad) - np.abs(pan_rad)
    oblique_slack = max_obliqueness_rad + slack_rad - obliqueness_rad
    return np.where(range_m <= max_range_m, np.minimum(pan_slack, oblique_slack), OUT_OF_RANGE_MARGIN_RAD)


def board_view(geometry: BoardGeometry, head_xy_m: ArrayLike, head_yaw_rad: ArrayLike, pan_limit_rad: float, max_range_m: float,
               max_obliqueness_rad: float, switch_margin_rad: float = 0.0, slack_rad: float = 0.0) -> BoardView:
    """The boards' view from N head poses (head_xy_m [N, 2], head_yaw_rad [N]) under `rule_slack` (PanAim's
    rule: a board to hand over to keeps the switch margin to spare; the environments ask with none, what the
    camera can be turned to at all)."""
    pan, rng, oblique = board_bearings(geometry, head_xy_m, head_yaw_rad)
    slack = rule_slack(pan, rng, oblique, pan_limit_rad, max_range_m, max_obliqueness_rad, switch_margin_rad,
                       slack_rad)
    margin = slack.max(axis=1) if slack.shape[1] else np.full(len(pan), OUT_OF_RANGE_MARGIN_RAD)
    return BoardView(pan, rng, oblique, slack >= 0.0, margin)
