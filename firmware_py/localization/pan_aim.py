"""The pan axis's one owner: the board it follows, the angle last commanded, the limit, the hand-over between
boards and the acquire sweep. The estimator reports (the boards a fix was solved from, most prominent first);
PanAim decides. The daemon gives it, each tick, the time on the injected clock, the head estimate, the ids
detected in the last frame and the ids used in the last fix, and sends what it returns.

Two aims (config `pan.aim`):
- "marker" (the default in both shipped configs): θ_PT = wrap(bearing(head → board centre) − θ_head). The
  camera looks at the board, so the board stays in the middle of the image as the robot drives past it, and
  the pan hands over to the next board before the current one is lost (`PanAim._handover`).
- "square" (the paper, eq. 3 generalised): θ_PT = wrap(β_m − θ_head), the image plane parallel to the
  marker's. It lets a board slide out of view once the robot is sideways of it by ~0.6 × its distance.

The board followed (`followed_id`), decided on each fix (`on_fix`):
- aim "marker": the first fix picks the used board seen most face-on (then the most prominent); from then on
  the hand-over alone changes it (`command`).
- aim "square" (the paper's rule): the current marker is kept while the fix used it and the pan angle needed to
  face it squarely, |wrap(β_m − θ_head)|, is within the limit less the switch margin; otherwise the most
  prominent used marker within that range (the estimator's order: largest in the image, then the smaller |θ_ac|,
  then the smaller id); if none is in range, the most prominent of all.
"""
from __future__ import annotations

import math
from collections.abc import Collection, Sequence

import numpy as np

from firmware_py.angles import wrap_angle

from .board_view import Bearings, BoardGeometry, board_bearings, rule_slack
from .geometry import PAN_LIMIT_RAD
from .marker_map import Marker, MarkerMap

AIMS = ("marker", "square")
HANDOVER_HOLD_S = 1.5  # a board just handed over to is kept this long (on the injected clock) if the pan reaches it
RECENT_SEEN_S = 1.5  # a board in an image this recently is preferred when handing over (after those in it now)
REFUSE_S = 3.0  # a board given up on is not chosen again for this long (unless it shows it is back, below)
LAST_RESORT_OBLIQUENESS_RAD = math.radians(25.0)  # when no board passes the rules: one this much more oblique
#                                                   (the detector decodes a tag to ~75° off its normal)
LOOK_SIGMAS = 3.0  # the look sweep covers the board's predicted bearing ± this many σ …
LOOK_MIN_RAD, LOOK_MAX_RAD = 0.15, 0.5  # … and at least / at most this (the image is ±0.48 rad wide)
DRIFT_TAU_S = 1.0  # the aim's drift (which way a lost board went) is its command rate smoothed over this: the
#                    gait swings the head, and the aim with it, ±0.26 rad every 2 s; the bearing drifts slowly
_CURRENT_SLACK_RAD = math.radians(10.0)  # the current board's slack on the hand-over rules (hysteresis)
_HOLD_EPS_S = 1e-9  # clock sums: 75 ticks of 0.02 s are 1.5 s give or take a few ulps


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
    """The pan's owner. Every pan command the daemon sends comes from `command`, `sweep` or `centre`, so the
    last one (`last_cmd_rad`) is where the pan was sent: the sweep starts there, the dead-zone rule waits on
    its side, the hand-over measures the swing from it."""

    def __init__(self, marker_map: MarkerMap, limit_rad: float, switch_margin_rad: float, aim: str = "square",
                 max_obliqueness_rad: float = math.radians(45.0), max_range_m: float = 5.0, *,
                 board_drop_after_s: float = 0.4, handover_appear_s: float = 0.6, look_sweep_rad_s: float = 2.0):
        if aim not in AIMS:
            raise ValueError(f"aim must be 'square' or 'marker', got {aim!r}")
        self.marker_map, self.aim = marker_map, aim
        self.limit_rad, self.switch_margin_rad = float(limit_rad), float(switch_margin_rad)
        self.max_obliqueness_rad, self.max_range_m = float(max_obliqueness_rad), float(max_range_m)
        self.board_drop_after_s, self.handover_appear_s = float(board_drop_after_s), float(handover_appear_s)
        self.look_sweep_rad_s = float(look_sweep_rad_s)
        self._seen_s: dict[int, float] = {}  # id → when it was last in an image (the frame's stamp)
        self._fixed_s: dict[int, float] = {}  # id → when it was last used in an accepted fix
        self._last_fix_s = -math.inf
        self._handed: tuple[float, int] | None = None  # (when, to which board) the last hand-over
        # boards given up on: id → (until when, lifted by a sighting: True for one that did not appear, False for
        # one that was seen but gave no fix, which only an accepted fix lifts)
        self._refused: dict[int, tuple[float, bool]] = {}
        self._look: tuple[float, list[int]] | None = None  # (start, boards) of the look sweep in progress
        # the bearing the look sweep was centred on last (where the board should be): the search turns that way
        self._look_centre_rad: float | None = None
        self.followed_id: int | None = None
        self.last_cmd_rad: float | None = None
        self._drift_rad_s = 0.0  # the aim's command rate, smoothed (DRIFT_TAU_S): the sweep starts that way
        self._aimed: tuple[float, float] | None = None  # (t_s, angle) of the last aim command
        self._hold_until_s = -math.inf  # a board just handed over to is kept until then (see _handover)
        self._sweep_from: tuple[float, int] | None = None  # (start, direction) of the sweep in progress
        # the boards' geometry and rule: board_view's (one rule for "keepable", shared with the training envs)
        self.boards = BoardGeometry.of(marker_map)
        self._row = {int(i): k for k, i in enumerate(self.boards.ids)}
        self._view_at: tuple[tuple[float, float, float], Bearings] | None = None  # the last head pose's view
        self._keep_at: dict[tuple[float, float], np.ndarray] = {}  # its keepable masks by (slack, oblique)

    @property
    def reach_rad(self) -> float:
        """The pan angle within which a board may be kept or chosen."""
        return self.limit_rad - self.switch_margin_rad

    # ------------------------------------------------------------------------------------ the decisions
    def on_frame(self, stamp_s: float, detected_ids: Collection[int]) -> None:
        """The tags in a frame exposed at stamp_s: those boards are in the image (and no longer given up on)."""
        for i in detected_ids:
            self._seen_s[i] = stamp_s
            if self._refused.get(i, (0.0, False))[1]:
                del self._refused[i]

    def on_fix(self, used_ids: Sequence[int], head_xy_m: Sequence[float], head_yaw_rad: float,
               stamp_s: float | None = None) -> None:
        """A new accepted fix, solved from `used_ids` (most prominent first), the head at head_xy_m /
        head_yaw_rad at its capture (stamp_s): the board to follow (see the module docstring)."""
        used = [m for m in (self.marker_map.get(i) for i in used_ids) if m is not None]
        if not used:
            return
        if stamp_s is not None:
            self._last_fix_s = stamp_s
            for m in used:
                self._fixed_s[m.id] = stamp_s
                self._refused.pop(m.id, None)  # it gives fixes again
        if self.aim == "marker":
            if self.followed_id is None:  # the first fix: the visible board seen most face-on
                here = np.asarray(head_xy_m, dtype=float)
                self.followed_id = min(enumerate(used), key=lambda r: (
                    round(self.obliqueness(r[1], here) / 0.17), r[0], r[1].id))[1].id
            return
        def needed(m: Marker) -> float:  # the pan angle that faces m squarely
            return abs(wrap_angle(m.beta_rad - head_yaw_rad))
        if any(m.id == self.followed_id and needed(m) <= self.reach_rad for m in used):
            return
        self.followed_id = next((m.id for m in used if needed(m) <= self.reach_rad), used[0].id)

    def command(self, t_s: float, head_yaw_rad: float, head_xy_m: Sequence[float] | None,
                detected_ids: Collection[int] = (), used_ids: Collection[int] = ()) -> float:
        """The pan angle for the followed board, within ±limit (0 before the first fix). `head_yaw_rad` and
        `head_xy_m`: the daemon's best estimates now (carried on between fixes); `detected_ids`: the tags in
        the last frame; `used_ids`: those the last fix was solved from, preferred when handing over."""
        if self.followed_id is None:
            return self.centre()
        if self.aim == "marker" and head_xy_m is not None:
            self.followed_id = self._handover(t_s, head_xy_m, head_yaw_rad, set(used_ids))
            target = self._pan_to(self.followed_id, np.asarray(head_xy_m, dtype=float), head_yaw_rad)
        else:
            target = wrap_angle(self.marker_map.get(self.followed_id).beta_rad - head_yaw_rad)
        lim = self.limit_rad
        if abs(target) > lim:  # behind, in the pan's dead zone: wait at the limit on the side the pan is on,
            side = self.last_cmd_rad if self.last_cmd_rad else target  # never swing it round the front
            target = math.copysign(lim, side)
        self._track_drift(t_s, target)
        self._sweep_from = self._look = self._look_centre_rad = None
        return self._sent(target)

    def look(self, t_s: float, head_yaw_rad: float, head_xy_m: Sequence[float], sigma_xy_m: float,
             sigma_yaw_rad: float) -> float:
        """A stale fix (no accepted one for localization.fix_slow_after_s): a short sweep around where the
        followed board should be, then around the next candidate, by turns, each over its predicted bearing ±
        LOOK_SIGMAS σ of the prediction (LOOK_MIN_RAD … LOOK_MAX_RAD) at look_sweep_rad_s, while the robot
        drives on slowly. The stop-and-search (`sweep`) comes only after it."""
        here = np.asarray(head_xy_m, dtype=float)
        if self._look is None:
            self._look = (t_s, self._look_boards(t_s, here, head_yaw_rad))
        t0, ids = self._look
        if not ids:
            return self._sent(self.last_cmd_rad or 0.0)
        spans = [self._look_span(i, here, head_yaw_rad, sigma_xy_m, sigma_yaw_rad) for i in ids]
        legs = [4.0 * a / self.look_sweep_rad_s for a in spans]  # centre → +a → −a → centre
        e = (t_s - t0) % sum(legs)
        k = 0
        while e >= legs[k]:
            e, k = e - legs[k], k + 1
        offset = search_pan_angle(e, 0.0, 1, self.look_sweep_rad_s, spans[k])
        centre = self._pan_to(ids[k], here, head_yaw_rad)
        self._look_centre_rad = float(centre)
        target = centre + offset
        self._sweep_from = None
        return self._sent(float(np.clip(target, -self.limit_rad, self.limit_rad)))

    def _look_boards(self, t_s: float, here: np.ndarray, head_yaw_rad: float) -> list[int]:
        """The followed board and the best other candidate (a different board), from the prediction now."""
        ids = [] if self.followed_id is None else [self.followed_id]
        followed = set() if self.followed_id is None else {m.id for m in self._same_board(self.followed_id)}
        others = [m for m in self._candidates(t_s, here, head_yaw_rad) if m.id not in followed]
        if others:
            ids.append(min(others, key=self._rank(t_s, here, head_yaw_rad, set())).id)
        return ids

    def _look_span(self, marker_id: int, here: np.ndarray, head_yaw_rad: float, sigma_xy_m: float,
                   sigma_yaw_rad: float) -> float:
        dist = max(float(self._view(here, head_yaw_rad).range_m[0, self._row[marker_id]]), 0.3)
        sigma = math.atan2(sigma_xy_m, dist) + sigma_yaw_rad
        return float(np.clip(LOOK_SIGMAS * sigma, LOOK_MIN_RAD, LOOK_MAX_RAD))

    def sweep(self, elapsed_s: float, sweep_rad_s: float) -> float:
        """The acquire sweep, `elapsed_s` into it: from the last command, the way the commands were moving; after
        a look sweep, towards the bearing it was centred on (where the board should be: its swing may have
        left the pan at one side of it when the stop came)."""
        self._look = None
        if self._sweep_from is None:
            start = self.last_cmd_rad or 0.0
            towards = self._drift_rad_s if self._look_centre_rad is None else self._look_centre_rad - start
            self._sweep_from = (start, 1 if towards >= 0.0 else -1)
            self._aimed, self._drift_rad_s = None, 0.0  # a new drift after the sweep
        start, direction = self._sweep_from
        return self._sent(search_pan_angle(elapsed_s, start, direction, sweep_rad_s, self.limit_rad))

    def centre(self) -> float:
        """The safe pose's pan angle (start-up, the stops)."""
        self._sweep_from = self._look = self._look_centre_rad = None
        return self._sent(0.0)

    def _sent(self, angle_rad: float) -> float:
        self.last_cmd_rad = float(angle_rad)
        return self.last_cmd_rad

    def _track_drift(self, t_s: float, angle_rad: float) -> None:
        if self._aimed is not None and t_s > self._aimed[0]:
            dt_s = t_s - self._aimed[0]
            a = min(1.0, dt_s / DRIFT_TAU_S)
            self._drift_rad_s += a * ((angle_rad - self._aimed[1]) / dt_s - self._drift_rad_s)
        self._aimed = (t_s, angle_rad)

    # -------------------------------------------------------------------------------------- the hand-over
    def _feasible(self, m: Marker, here: np.ndarray, head_yaw_rad: float, slack_rad: float = 0.0,
                  oblique_rad: float = 0.0) -> bool:
        return bool(self.keepable(here, head_yaw_rad, slack_rad, oblique_rad)[self._row[m.id]])

    def _handover(self, t_s: float, head_xy_m: Sequence[float], head_yaw_rad: float, seen: set[int]) -> int:
        """The board the pan should look at: the current one while it is seen within max_obliqueness of
        face-on, within max_range_m and within the pan's reach less the switch margin, and while it gives fixes
        (`_failing`); otherwise the board that is, preferring those in the image (`_rank`). Chosen from the map,
        so the pan turns to the next board before the current one is lost: the paper's future work, selecting
        a marker in the direction the head faces."""
        here = np.asarray(head_xy_m, dtype=float)
        current = self.marker_map.get(self.followed_id)
        if current is not None and self._keeps(t_s, current, here, head_yaw_rad):
            return current.id
        failing = current is not None and self._failing(t_s, current.id)
        if failing:  # given up on: not taken again at once
            self._refuse(t_s, current.id)
        options = self._candidates(t_s, here, head_yaw_rad, seen)
        if not options and current is not None and not failing and self._feasible(
                current, here, head_yaw_rad, _CURRENT_SLACK_RAD, LAST_RESORT_OBLIQUENESS_RAD):
            return current.id  # a last resort already: kept while nothing better comes
        options = options or self._candidates(t_s, here, head_yaw_rad, seen, LAST_RESORT_OBLIQUENESS_RAD)
        if not options:
            return self.followed_id
        best = min(options, key=self._rank(t_s, here, head_yaw_rad, seen))
        self._hold_until_s = t_s + HANDOVER_HOLD_S
        if best.id != self.followed_id:
            self._handed = (t_s, best.id)
        return best.id

    def _keeps(self, t_s: float, current: Marker, here: np.ndarray, head_yaw_rad: float) -> bool:
        """Hysteresis: the head swings ±0.26 rad with the gait, so a board at the edge of the rules would be
        dropped and taken back every half wave; the current board keeps 10° of slack on the geometric rules,
        and a board just handed over to is kept for HANDOVER_HOLD_S if the pan reaches it. Either way only
        while it gives fixes."""
        held = t_s < self._hold_until_s - _HOLD_EPS_S
        reachable = (self._feasible(current, here, head_yaw_rad, _CURRENT_SLACK_RAD)
                     or (held and self._feasible(current, here, head_yaw_rad, self.switch_margin_rad)))
        return reachable and not self._failing(t_s, current.id)

    def _failing(self, t_s: float, marker_id: int) -> bool:
        """The followed board gives the pan nothing to go on: handed over to and not in an image within
        handover_appear_s; or no accepted fix from it for board_drop_after_s (for a board handed over to,
        counted from the end of its time to appear) while it is in the image or other boards give fixes (all
        blind: the look sweep's business)."""
        handed_s = self._handed_at(marker_id)
        if self._seen_s.get(marker_id, -math.inf) <= handed_s:  # (seen as the pan turned to it: before it)
            return t_s - handed_s > self.handover_appear_s
        since_fix = t_s - max(self._fixed_s.get(marker_id, -math.inf), handed_s + self.handover_appear_s)
        busy = (t_s - self._seen_s.get(marker_id, -math.inf) <= self.board_drop_after_s
                or t_s - self._last_fix_s <= self.board_drop_after_s)
        return since_fix > self.board_drop_after_s and busy

    def _refuse(self, t_s: float, current_id: int) -> None:
        unseen = self._seen_s.get(current_id, -math.inf) <= self._handed_at(current_id)
        for m in self._same_board(current_id):  # its other tags are as hidden as it is
            self._refused[m.id] = (t_s + REFUSE_S, unseen)

    def _handed_at(self, marker_id: int) -> float:
        """When the pan was handed over to this board (−inf: it was not the last hand-over's board)."""
        return self._handed[0] if self._handed is not None and self._handed[1] == marker_id else -math.inf

    def _candidates(self, t_s: float, here: np.ndarray, head_yaw_rad: float, seen: Collection[int] = (),
                    oblique_rad: float = 0.0) -> list[Marker]:
        """The boards the pan may turn to: feasible (one in an image in the last RECENT_SEEN_S: with the
        current board's slack; `oblique_rad` more off its normal as a last resort), not the current one, not
        given up on."""
        recent = np.array([i in seen or t_s - self._seen_s.get(i, -math.inf) <= RECENT_SEEN_S for i in self._row])
        feasible = np.where(recent, self.keepable(here, head_yaw_rad, _CURRENT_SLACK_RAD, oblique_rad),
                            self.keepable(here, head_yaw_rad, 0.0, oblique_rad))
        return [self.marker_map.get(i) for i, ok in zip(self._row, feasible) if ok and i != self.followed_id
                and not t_s < self._refused.get(i, (-math.inf, False))[0]]

    def _same_board(self, marker_id: int) -> list[Marker]:
        return [self.marker_map.get(int(i)) for i in self.boards.ids[self.boards.same_board(self._row[marker_id])]]

    def _rank(self, t_s: float, here: np.ndarray, head_yaw_rad: float, seen: Collection[int]):
        """A board already in the image first, then one seen in the last RECENT_SEEN_S (the board just left:
        "back to the last board seen"), then the shortest swing of the pan (the view goes empty while it turns:
        6 rad/s at best), then the most face-on, then the nearest."""
        now = self.last_cmd_rad or 0.0
        view = self._view(here, head_yaw_rad)

        def key(m: Marker):
            k = self._row[m.id]
            swing = abs(float(view.pan_rad[0, k]) - now)
            recent = t_s - self._seen_s.get(m.id, -math.inf) <= RECENT_SEEN_S
            return (m.id not in seen, not recent, round(swing / 0.35), round(float(view.obliqueness_rad[0, k]) / 0.17),
                    float(view.range_m[0, k]), m.id)
        return key

    # -------------------------------------------------------------------------------------- the geometry
    def _view(self, here: np.ndarray, head_yaw_rad: float) -> Bearings:
        """board_view's bearings from this head pose ([1, M]), computed once per pose (a command call asks
        for them several times)."""
        key = (float(here[0]), float(here[1]), float(head_yaw_rad))
        if self._view_at is None or self._view_at[0] != key:
            self._view_at = (key, board_bearings(self.boards, here, head_yaw_rad))
            self._keep_at = {}
        return self._view_at[1]

    def keepable(self, head_xy_m: Sequence[float], head_yaw_rad: float, slack_rad: float = 0.0,
                 oblique_rad: float = 0.0) -> np.ndarray:
        """[M] bool, in `self.boards.ids` order: board_view's rule from this head pose, its angle rules widened
        by `slack_rad` and its obliqueness by `oblique_rad` more (the last resort)."""
        view = self._view(np.asarray(head_xy_m, dtype=float), head_yaw_rad)
        if (slack_rad, oblique_rad) not in self._keep_at:
            self._keep_at[(slack_rad, oblique_rad)] = rule_slack(
                view.pan_rad[0], view.range_m[0], view.obliqueness_rad[0], self.limit_rad, self.max_range_m,
                self.max_obliqueness_rad + oblique_rad, self.switch_margin_rad, slack_rad) >= 0.0
        return self._keep_at[(slack_rad, oblique_rad)]

    def _pan_to(self, marker_id: int, here: np.ndarray, head_yaw_rad: float) -> float:
        """The pan angle that looks at this marker's board from the head pose."""
        return float(self._view(here, head_yaw_rad).pan_rad[0, self._row[marker_id]])

    def board_centre(self, marker: Marker) -> np.ndarray:
        """Centre of the board a tag sits on (board_view's BoardGeometry: the mean of the mapped tags within
        0.6 m facing the same way; a board with two tags is looked at between them, so both stay in view)."""
        return self.boards.centre_xy_m[self._row[marker.id]]

    def aim_yaw(self, marker: Marker, from_xy: Sequence[float]) -> float:
        c = self.board_centre(marker)
        return math.atan2(c[1] - from_xy[1], c[0] - from_xy[0])

    def obliqueness(self, marker: Marker, from_xy: Sequence[float]) -> float:
        """How far off its face normal the board is seen (0 = face on)."""
        return abs(wrap_angle(self.aim_yaw(marker, from_xy) - marker.beta_rad))

    def reset(self) -> None:
        self.followed_id = None
        self.last_cmd_rad = None
        self._drift_rad_s, self._aimed, self._hold_until_s, self._sweep_from = 0.0, None, -math.inf, None
        self._seen_s, self._fixed_s, self._refused = {}, {}, {}
        self._last_fix_s, self._handed, self._look, self._look_centre_rad = -math.inf, None, None, None
