"""AprilTag detection (pupil-apriltags) with a region-of-interest fast path.

One pupil_apriltags.Detector is created per TagDetector and reused: creating it allocates the family's
decode tables, which costs far more than a detection.

Distortion: when the intrinsics carry non-zero coefficients, the frame (or just the ROI) is remapped to an
ideal pinhole image with the same camera matrix (cv2.initUndistortRectifyMap, maps cached per intrinsics),
and detection and pose run on that image. Corners are therefore reported in undistorted pixel coordinates,
and ROI tracking works in those coordinates too.

ROI path: the crop around the last (or predicted) corners is aligned to the detector's threshold-tile grid
(4 decimated pixels = 4·decimate full pixels) so the decimated image and the local-threshold tiles inside
the crop are the very ones the full frame would give; the margin keeps the tag clear of the crop's edge
tiles. At the same decimation the corners match the full-frame ones to ≤ 0.06 px (measured); a near tag
searched at a coarser decimation differs by ≤ 0.35 px, and is as close to the true corners (≈ 0.2 px).
Corners are shifted back into full-frame pixels, and a tag's pose is solved from them only when asked.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import cv2
import numpy as np
import pupil_apriltags

from .geometry import camera_in_tag_m, distance_m, theta_ac_rad
from .intrinsics import CameraIntrinsics


@dataclass(frozen=True)
class TagPose:
    R: np.ndarray  # (3, 3) tag → camera
    t: np.ndarray  # (3,) tag centre in the camera frame, m
    err: float  # IPPE: RMS corner reprojection error (px); pupil-apriltags: its object-space error


# the tag's corners in its own frame (geometry.py), in the detector's corner order: what IPPE_SQUARE expects
_UNIT_SQUARE = np.array([[-0.5, 0.5, 0.0], [0.5, 0.5, 0.0], [0.5, -0.5, 0.0], [-0.5, -0.5, 0.0]])


def solve_tag_pose(corners_px: np.ndarray, camera_k: tuple[float, float, float, float],
                   tag_size_m: float) -> TagPose:
    """The tag's 6-DOF pose from its four corners (OpenCV's IPPE for squares: both minima, the better one).

    ~20 µs, against ~0.4 ms for pupil-apriltags' own estimate_tag_pose per tag; the two agree to 0.04° and
    0.01 % of the range (measured on rendered frames) except where a tag seen square-on is ambiguous and each
    picks a different one of the two minima — the level solver is started from both anyway.
    """
    fx, fy, cx, cy = camera_k
    k = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    img = np.ascontiguousarray(corners_px, dtype=np.float64).reshape(4, 1, 2)
    _, rvecs, tvecs, errs = cv2.solvePnPGeneric(_UNIT_SQUARE * tag_size_m, img, k, None,
                                                flags=cv2.SOLVEPNP_IPPE_SQUARE)
    r, _ = cv2.Rodrigues(rvecs[0])
    return TagPose(r, tvecs[0].ravel(), float(np.ravel(errs)[0]))


@dataclass(eq=False)
class Detection:
    """One decoded tag. Its 6-DOF pose is pupil-apriltags' when the detector was asked to estimate it, else
    solved from the corners on first use (most tags of a frame in the loop never need it: the level solver
    uses their corners)."""

    id: int
    family: str
    corners_px: np.ndarray  # (4, 2), order in geometry.py; OpenCV convention (pixel centres at integers)
    center_px: np.ndarray  # (2,), same convention
    homography: np.ndarray  # (3, 3) tag square [−1, 1]² → full-frame pixels (as detected, before `upright`)
    decision_margin: float
    hamming: int
    tag_size_m: float
    camera_k: tuple[float, float, float, float] | None = None  # (fx, fy, cx, cy) the corners are in
    pose: TagPose | None = None  # solved lazily from corners_px and camera_k when None

    def solved_pose(self) -> TagPose:
        if self.pose is None:
            if self.camera_k is None:
                raise ValueError(f"tag {self.id}: no pose given and no camera_k to solve one")
            self.pose = solve_tag_pose(self.corners_px, self.camera_k, self.tag_size_m)
        return self.pose

    @property
    def pose_R(self) -> np.ndarray:
        return self.solved_pose().R

    @property
    def pose_t(self) -> np.ndarray:
        return self.solved_pose().t

    @property
    def area_px(self) -> float:
        """Area of the tag's quadrilateral in the image (pixels²)."""
        c = self.corners_px
        n = c[_NEXT]  # shoelace formula; indexing, not np.roll, which costs more than the rest together
        return 0.5 * abs(float(np.dot(c[:, 0], n[:, 1]) - np.dot(c[:, 1], n[:, 0])))

    @property
    def theta_ac_rad(self) -> float:
        return theta_ac_rad(self.pose_R)

    @property
    def distance_m(self) -> float:
        return distance_m(self.pose_t)

    @property
    def camera_in_tag_m(self) -> np.ndarray:
        return camera_in_tag_m(self.pose_R, self.pose_t)


@dataclass
class DetectWork:
    """What the detector's searches cost: regions searched, their decimated pixels, the quads decoded, and the
    calling thread's CPU time in C (OpenCV's crop conversion and pupil-apriltags, both with the GIL released;
    with detector_threads > 1 the detector's own threads' time is not in it)."""

    regions: int = 0
    decimated_px: float = 0.0
    tags: int = 0
    c_s: float = 0.0

    def add_region(self, c_s: float, decimated_px: float, tags: int) -> None:
        self.regions += 1
        self.decimated_px += decimated_px
        self.tags += tags
        self.c_s += c_s


_NEXT = np.array([1, 2, 3, 0])  # each corner's successor around the quad
_CROP_EDGE_PX = 3.0  # a corner this near a crop edge inside the frame marks a tag cut by the crop
BITS_ACROSS = 8.0  # tag36h11's black square is 8 bits across


def clearance_for_side_px(side_px: float, min_px: float = _CROP_EDGE_PX) -> float:
    """How far a tag's corners must stay from an image or crop edge for the tag to be surely whole.

    A tag cut by an edge can still decode, with its cut side found on an inner bit edge instead (seen on
    rendered frames: 11 px off with the true corner 1 px outside the frame). One bit of the code (side / 8)
    is the widest such mistake, and a whole tag's white quiet zone is at least that wide anyway.
    `side_px`: the larger side of the tag's bounding box.
    """
    return max(min_px, side_px / BITS_ACROSS)


def edge_clearance_px(corners_px: np.ndarray, min_px: float = _CROP_EDGE_PX) -> float:
    """clearance_for_side_px for a tag with these corners."""
    lo, hi = corner_bounds(corners_px)
    return clearance_for_side_px(max(hi[0] - lo[0], hi[1] - lo[1]), min_px)


def corner_bounds(corners_px: np.ndarray) -> tuple[list[float], list[float]]:
    """([x_min, y_min], [x_max, y_max]) as Python floats: the crop arithmetic on them is scalar, and scalar
    numpy calls cost microseconds each, which added up to a tenth of a millisecond a frame."""
    c = np.asarray(corners_px, dtype=float).reshape(-1, 2)
    return c.min(axis=0).tolist(), c.max(axis=0).tolist()


def wholly_inside(corners_px: np.ndarray, width: int, height: int, min_px: float = _CROP_EDGE_PX) -> bool:
    """Wholly in a width × height image, clear of its edges by edge_clearance_px(corners, min_px)."""
    (x0, y0), (x1, y1) = corner_bounds(corners_px)
    e = clearance_for_side_px(max(x1 - x0, y1 - y0), min_px)
    return min(x0, y0) >= e and x1 <= width - 1 - e and y1 <= height - 1 - e


# What the C detector survives, measured (pupil-apriltags 1.0.4): a frame whose decimated side is below 3
# pixels crashes it (SIGSEGV, or SIGFPE at decimate 1.5), e.g. 2×2 at any decimation or 8×8 at 4. So each
# side must keep MIN_DECIMATED_SIDE_PX after decimation (one more than the last size that crashed), and the
# decimation stays in the range anyone uses (above 8, a 640-px frame keeps 80 px: no tag survives that).
MIN_DECIMATED_SIDE_PX = 4
DECIMATE_RANGE = (1.0, 8.0)


def check_decimate(decimate: float) -> float:
    """The decimation as a float, or ValueError saying the accepted range (before it reaches C code)."""
    d = float(decimate)
    if not DECIMATE_RANGE[0] <= d <= DECIMATE_RANGE[1]:  # NaN fails too
        raise ValueError(f"quad decimation must be in [{DECIMATE_RANGE[0]:g}, {DECIMATE_RANGE[1]:g}], got {decimate!r}")
    return d


def min_side_px(decimate: float) -> int:
    """The smallest image side the detector may be given at this decimation."""
    return max(MIN_DECIMATED_SIDE_PX, math.ceil(MIN_DECIMATED_SIDE_PX * decimate))


def _align_px(decimate: float) -> int:
    # threshold tiles are 4 decimated pixels; 1.5 decimates 3 → 2, so 6 full pixels are aligned too
    return max(1, round(4 * decimate))


def _merge_boxes(boxes: list[list], shape_hw: tuple[int, int]) -> list[list]:
    """Union overlapping crops [x0, y0, x1, y1, decimate] until none overlap; a union keeps the finer
    decimation, re-snapped to that decimation's tile grid (so it still sees what the full frame sees)."""
    out = [list(b) for b in boxes]
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i], out[j]
                if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                    dec = min(a[4], b[4])
                    g = _align_px(dec)
                    h, w = shape_hw
                    out[i] = [min(a[0], b[0]) // g * g, min(a[1], b[1]) // g * g,
                              min(w, -(-max(a[2], b[2]) // g) * g), min(h, -(-max(a[3], b[3]) // g) * g), dec]
                    del out[j]
                    merged = True
                    break
            if merged:
                break
    return out


def free_detector(d: pupil_apriltags.Detector) -> None:
    """Free a pupil_apriltags.Detector safely; idempotent. Whoever creates a bare Detector must call this.

    pupil-apriltags 1.0.4's own __del__ frees the tag families first and then the detector, whose
    destructor still reads them (quick_decode_uninit): an intermittent segfault whenever a Detector is
    collected, at the latest at interpreter exit (pupil-labs/apriltags#34, #46; fixed that way in the
    dt-apriltags fork, duckietown/lib-dt-apriltags#26). Freeing detector-then-families here and clearing
    the pointer leaves its __del__ nothing to do.
    """
    if d is None or getattr(d, "tag_detector_ptr", None) is None:
        return
    d.libc.apriltag_detector_destroy.restype = None
    d.libc.apriltag_detector_destroy(d.tag_detector_ptr)
    d.tag_detector_ptr = None
    for name, fam in d.tag_families.items():
        destroy = getattr(d.libc, f"{name}_destroy")
        destroy.restype = None
        destroy(fam)
    d.tag_families = {}


class TagDetector:
    """Detects tags of one family; `track` is the loop's entry point (ROI first, full frame on a miss)."""

    def __init__(self, family: str = "tag36h11", quad_decimate: float = 2.0, quad_sigma: float = 0.0,
                 refine_edges: bool = True, decode_sharpening: float = 0.25, nthreads: int = 1,
                 min_decision_margin: float = 0.0, roi_margin_frac: float = 0.35, roi_min_margin_px: int = 24,
                 roi_max_decimate: float = 4.0, roi_min_decimated_side_px: float = 48.0, full_frame_every: int = 0):
        """`roi_margin_frac`: margin added on each side of the last tag's bounding box, as a fraction of its
        larger side (head motion between frames). In the ROI a large tag is searched with a coarser
        decimation, up to `roi_max_decimate`, keeping its decimated side ≥ `roi_min_decimated_side_px`: quads
        are found on the decimated image but refined and decoded at full resolution, so the corners stay
        as accurate and a near tag costs no more than a far one. `full_frame_every`: every n-th `track` call
        scans the whole frame anyway so newly visible markers are found (0 = only on a miss)."""
        self.family = family
        self.quad_decimate = check_decimate(quad_decimate)
        self.min_decision_margin = float(min_decision_margin)
        self.roi_margin_frac = float(roi_margin_frac)
        self.roi_min_margin_px = int(roi_min_margin_px)
        self.full_frame_every = int(full_frame_every)
        self.roi_max_decimate = max(self.quad_decimate, check_decimate(roi_max_decimate))
        self.roi_min_decimated_side_px = float(roi_min_decimated_side_px)
        self._detector = pupil_apriltags.Detector(
            families=family, nthreads=int(nthreads), quad_decimate=self.quad_decimate, quad_sigma=quad_sigma,
            refine_edges=int(bool(refine_edges)), decode_sharpening=decode_sharpening)
        self._maps: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._last: dict[int, np.ndarray] = {}  # id → corners of the last sighting (for the ROI)
        self._calls = 0
        self.last_path = "none"  # "roi" or "full": which path produced the last `track` result
        self.work = DetectWork()  # what the searches cost so far (the worker's compute scale and cost model)

    # -- public -------------------------------------------------------------------------------------------
    def detect(self, gray: np.ndarray, intrinsics: CameraIntrinsics, tag_size_m: float,
               estimate_pose: bool = True) -> list[Detection]:
        """Whole frame. `estimate_pose`: each tag's pose from pupil-apriltags (see _detect_region)."""
        gray = self._check(gray, intrinsics)
        h, w = gray.shape[:2]
        if min(w, h) < min_side_px(self.quad_decimate):
            raise ValueError(f"image is {w}×{h}, too small for quad decimation {self.quad_decimate:g} (each side "
                             f"≥ {min_side_px(self.quad_decimate)} px)")
        return self._detect_region(gray, intrinsics, tag_size_m, (0, 0, w, h), self.quad_decimate, estimate_pose)

    def detect_roi(self, gray: np.ndarray, intrinsics: CameraIntrinsics, tag_size_m: float,
                   roi_xyxy: tuple[int, int, int, int], decimate: float | None = None,
                   estimate_pose: bool = True) -> list[Detection]:
        """Only inside roi_xyxy = (x0, y0, x1, y1) (pixels, x1/y1 exclusive); results in full-frame pixels."""
        gray = self._check(gray, intrinsics)
        h, w = gray.shape[:2]
        x0, y0, x1, y1 = (int(v) for v in roi_xyxy)
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(w, x1), min(h, y1)
        if x1 - x0 < 8 or y1 - y0 < 8:
            return []
        return self._detect_region(gray, intrinsics, tag_size_m, (x0, y0, x1, y1), decimate or self.quad_decimate,
                                   estimate_pose)

    def roi_decimate(self, corners_px: np.ndarray) -> float:
        """Decimation for a ROI search around a tag with these corners (see __init__)."""
        lo, hi = corner_bounds(corners_px)
        steps = math.floor(max(hi[0] - lo[0], hi[1] - lo[1]) / self.roi_min_decimated_side_px)
        return float(min(max(steps, self.quad_decimate), self.roi_max_decimate))

    def roi_around(self, corners_px: np.ndarray, shape_hw: tuple[int, int], decimate: float | None = None,
                   min_margin_px: float | None = None) -> tuple[int, int, int, int]:
        """Crop around `corners_px` with the configured margin (at least `min_margin_px` if given), on the
        threshold-tile grid, clipped to the frame."""
        lo, hi = corner_bounds(corners_px)
        floor_px = self.roi_min_margin_px if min_margin_px is None else max(self.roi_min_margin_px, min_margin_px)
        margin = max(floor_px, self.roi_margin_frac * max(hi[0] - lo[0], hi[1] - lo[1]))
        a = _align_px(decimate or self.quad_decimate)
        x0 = math.floor((lo[0] - margin) / a) * a
        y0 = math.floor((lo[1] - margin) / a) * a
        x1 = math.ceil((hi[0] + margin) / a) * a
        y1 = math.ceil((hi[1] + margin) / a) * a
        h, w = shape_hw
        return max(0, x0), max(0, y0), min(w, x1), min(h, y1)

    def track(self, gray: np.ndarray, intrinsics: CameraIntrinsics, tag_size_m: float, focus_id: int | None = None,
              predicted_corners_px: np.ndarray | None = None, estimate_pose: bool = True) -> list[Detection]:
        """Detect, searching first around where the focus marker was last seen (or `predicted_corners_px`).

        Falls back to the full frame when the ROI does not contain the focus marker (any tag if
        focus_id is None), when nothing has been seen yet, or every `full_frame_every` calls.
        """
        gray = self._check(gray, intrinsics)
        self._calls += 1
        anchor = predicted_corners_px
        if anchor is None and self._last:
            if focus_id is not None:
                anchor = self._last.get(focus_id)
            else:  # the largest tag last seen
                anchor = max(self._last.values(), key=lambda c: float(np.ptp(c[:, 0]) * np.ptp(c[:, 1])))
        periodic = self.full_frame_every > 0 and self._calls % self.full_frame_every == 0
        dets: list[Detection] = []
        if anchor is not None and not periodic:
            h, w = gray.shape[:2]
            dec = self.roi_decimate(anchor)
            # even a crop as big as the frame pays: a near tag is searched at a coarser decimation
            roi = self.roi_around(anchor, (h, w), dec)
            dets = self._detect_region(gray, intrinsics, tag_size_m, roi, dec, estimate_pose)
            ok = any(d.id == focus_id for d in dets) if focus_id is not None else bool(dets)
            self.last_path = "roi"
            if not ok:
                dets = []
        if not dets:
            h, w = gray.shape[:2]
            dets = self._detect_region(gray, intrinsics, tag_size_m, (0, 0, w, h), self.quad_decimate, estimate_pose)
            self.last_path = "full"
        self._last = {d.id: d.corners_px for d in dets}
        return dets

    def track_many(self, gray: np.ndarray, intrinsics: CameraIntrinsics, tag_size_m: float,
                   focus_id: int | None = None, expected_corners_px: dict[int, np.ndarray] | None = None,
                   expected_margin_px: float = 32.0) -> list[Detection]:
        """Detect every tag seen last time, each in its own crop (overlapping crops merged), then the tags
        `expected_corners_px` predicts but that were not found (id → corners where the caller's pose
        prediction puts them in this frame, e.g. the mapped tags in view).

        A tag seen last time is searched where the prediction puts it, else where it was. The remaining
        predictions are then moved by the median image shift of the tags found against where they were
        searched (what the prediction got wrong is mostly a turn of the view, which moves every tag by
        about the same pixels), and searched with at least `expected_margin_px`. Falls back to the full
        frame when nothing was found, when the focus marker was not found although it was searched for or
        predicted in view (a focus marker predicted out of view — the pan still turning to it — is not
        scanned for), or every `full_frame_every` calls.
        """
        gray = self._check(gray, intrinsics)
        self._calls += 1
        h, w = gray.shape[:2]
        periodic = self.full_frame_every > 0 and self._calls % self.full_frame_every == 0
        expected = expected_corners_px or {}
        dets: dict[int, Detection] = {}
        anchors = {i: expected.get(i, c) for i, c in self._last.items()}
        if anchors and not periodic:
            self._search(gray, intrinsics, tag_size_m, anchors, None, dets)
            self.last_path = "roi"
        todo = {i: c for i, c in expected.items() if i not in dets}
        if dets and todo and not periodic:
            moved = np.array([(dets[i].corners_px - c).mean(axis=0) for i, c in anchors.items() if i in dets])
            shift = np.sort(moved, axis=0)[len(moved) // 2] if len(moved) else np.zeros(2)  # (upper) median
            todo = {i: c + shift for i, c in todo.items() if wholly_inside(c + shift, w, h)}
            self._search(gray, intrinsics, tag_size_m, todo, expected_margin_px, dets)
        if focus_id is None or focus_id in dets:
            ok = bool(dets)
        else:  # a full scan only where it can find the focus marker: not while the pose puts it out of view
            ok = bool(dets) and expected_corners_px is not None and focus_id not in todo
        if not ok or periodic:
            dets = {d.id: d for d in self._detect_region(gray, intrinsics, tag_size_m, (0, 0, w, h),
                                                         self.quad_decimate)}
            self.last_path = "full"
        self._last = {d.id: d.corners_px for d in dets.values()}
        return list(dets.values())

    def _search(self, gray: np.ndarray, intr: CameraIntrinsics, tag_size_m: float, anchors: dict[int, np.ndarray],
                margin_px: float | None, found: dict[int, Detection]) -> None:
        """Detect in merged crops around `anchors` (id → corners); adds new ids to `found`."""
        if not anchors:
            return
        hw = gray.shape[:2]
        boxes = []
        for c in anchors.values():
            dec = self.roi_decimate(c)
            boxes.append([*self.roi_around(c, hw, dec, margin_px), dec])
        for x0, y0, x1, y1, dec in _merge_boxes(boxes, hw):
            if x1 - x0 < 8 or y1 - y0 < 8:
                continue
            for d in self._detect_region(gray, intr, tag_size_m, (x0, y0, x1, y1), dec):
                found.setdefault(d.id, d)  # a tag in two crops: either copy will do

    def forget(self) -> None:
        """Drop the tracking state (e.g. after the camera was moved by hand)."""
        self._last = {}

    def close(self) -> None:
        """Free the C detector in the right order; idempotent, and run by __del__ (see free_detector)."""
        free_detector(getattr(self, "_detector", None))

    def __del__(self) -> None:
        self.close()

    # -- internals ----------------------------------------------------------------------------------------
    @staticmethod
    def _check(image: np.ndarray, intrinsics: CameraIntrinsics) -> np.ndarray:
        """An 8-bit grey or BGR frame of the intrinsics' size, returned as is: a BGR frame is turned grey crop
        by crop in _detect_region (converting the whole 640×480 frame costs more than searching a crop)."""
        if image.dtype != np.uint8 or not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
            raise ValueError(f"expected an 8-bit grey or BGR image, got dtype {image.dtype}, shape {image.shape}")
        h, w = image.shape[:2]
        if intrinsics.width is not None and intrinsics.height is not None and (w, h) != (intrinsics.width,
                                                                                          intrinsics.height):
            raise ValueError(f"image is {w}×{h} but the intrinsics are for {intrinsics.width}×{intrinsics.height}")
        return image

    def _undistort_maps(self, intr: CameraIntrinsics, shape_hw: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
        key = (intr, shape_hw)
        if key not in self._maps:
            h, w = shape_hw
            k = intr.matrix
            # CV_32FC1 maps, so a crop of the maps undistorts exactly the crop of the output image
            self._maps[key] = cv2.initUndistortRectifyMap(k, np.asarray(intr.dist), None, k, (w, h), cv2.CV_32FC1)
        return self._maps[key]

    def _gray_crop(self, image: np.ndarray, intr: CameraIntrinsics, roi: tuple[int, int, int, int]) -> np.ndarray:
        """The roi of the image, undistorted when the camera has distortion, in grey."""
        x0, y0, x1, y1 = roi
        if intr.has_distortion:
            mx, my = self._undistort_maps(intr, image.shape[:2])
            img = cv2.remap(image, mx[y0:y1, x0:x1], my[y0:y1, x0:x1], cv2.INTER_LINEAR)
        else:
            img = image[y0:y1, x0:x1]  # pupil-apriltags copies into its own buffer: a view is enough
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY) if img.ndim == 3 else img

    def _detect_region(self, image: np.ndarray, intr: CameraIntrinsics, tag_size_m: float,
                       roi: tuple[int, int, int, int], decimate: float, estimate_pose: bool = False) -> list[Detection]:
        """Tags in roi. With `estimate_pose`, each tag's pose from pupil-apriltags (orthogonal iteration from
        both minima, ~0.4 ms a tag: the better single-tag θ_ac, measured on the real photographs; for the CLI
        and calibration); without, a Detection solves its pose with IPPE when first asked (~20 µs; the loop,
        which only starts the level solver from it)."""
        x0, y0, x1, y1 = roi
        if self._detector.tag_detector_ptr is None:
            raise RuntimeError("TagDetector used after close()")
        decimate = check_decimate(decimate)
        if min(x1 - x0, y1 - y0) < min_side_px(decimate):  # the C code would crash; no tag fits there anyway
            return []
        # the C detector reads quad_decimate on every call, so one detector serves every decimation
        self._detector.tag_detector_ptr.contents.quad_decimate = float(decimate)
        t_c = time.thread_time()  # CPU time: the C below runs on this thread (detector_threads 1)
        img = self._gray_crop(image, intr, roi)
        # AprilTag puts pixel centres at +0.5 (its corners are OpenCV's + 0.5, measured on rendered frames), so
        # its pose is solved with the principal point in that convention and the corners are shifted back
        params = (intr.fx, intr.fy, intr.cx - x0 + 0.5, intr.cy - y0 + 0.5)
        raw = self._detector.detect(img, estimate_pose, params, float(tag_size_m))
        self.work.add_region(time.thread_time() - t_c, (x1 - x0) * (y1 - y0) / (decimate * decimate), len(raw))
        off = np.array([x0 - 0.5, y0 - 0.5])
        shift = np.array([[1.0, 0.0, off[0]], [0.0, 1.0, off[1]], [0.0, 0.0, 1.0]])
        camera_k = (intr.fx, intr.fy, intr.cx, intr.cy)
        out = []
        h, w = image.shape[:2]
        # crop edges inside the frame: a tag cut by one can still decode, with a corner on the cut (seen: 5 px
        # off); such a detection is dropped, and the caller's fallback searches wider (frame edges: estimator)
        x_lo, y_lo = (x0 if x0 > 0 else -math.inf), (y0 if y0 > 0 else -math.inf)
        x_hi, y_hi = (x1 - 1 if x1 < w else math.inf), (y1 - 1 if y1 < h else math.inf)
        for r in raw:
            if r.decision_margin < self.min_decision_margin:
                continue
            c = r.corners + off
            (cx0, cy0), (cx1, cy1) = corner_bounds(c)
            clear = clearance_for_side_px(max(cx1 - cx0, cy1 - cy0))
            if cx0 < x_lo + clear or cy0 < y_lo + clear or cx1 > x_hi - clear or cy1 > y_hi - clear:
                continue
            fam = r.tag_family.decode() if isinstance(r.tag_family, bytes) else str(r.tag_family)
            out.append(Detection(
                id=int(r.tag_id), family=fam, corners_px=c, center_px=r.center + off,
                homography=shift @ r.homography, decision_margin=float(r.decision_margin), hamming=int(r.hamming),
                tag_size_m=float(tag_size_m), camera_k=camera_k,
                pose=TagPose(np.array(r.pose_R), np.ravel(r.pose_t).copy(), float(r.pose_err)) if estimate_pose
                else None))
        return out
