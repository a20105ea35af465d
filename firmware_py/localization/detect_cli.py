"""`detect IMAGE --intrinsics fx,fy,cx,cy --tag-size M [--family F] [--json]`: tags in one image.

Prints one object per tag: id, theta_ac (rad, sign in geometry.py), distance_m, camera_in_tag_m [x, y, z]
(tag frame of pupil-apriltags). Bad input → one line on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import typing

import cv2

from firmware_py import strict_json
from firmware_py.localization.intrinsics import CameraIntrinsics

from .detector import TagDetector, check_decimate, min_side_px
from .intrinsics import IntrinsicsError, load_intrinsics, parse_intrinsics_arg

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:  # one line and exit 2, like every other bad input here
        raise _BadInput(message)


class _BadInput(Exception):
    pass


def _intrinsics(text: str) -> CameraIntrinsics:
    # an existing file is an intrinsics YAML (`make calibrate` output); otherwise fx,fy,cx,cy
    if os.path.isfile(text):
        return load_intrinsics(text)
    return parse_intrinsics_arg(text)


def run(argv: list[str]) -> tuple[list[dict], bool]:
    p = _Parser(prog="detect", description="Detect AprilTags in an image and print their pose.")
    p.add_argument("image")
    p.add_argument("--intrinsics", required=True, help="fx,fy,cx,cy in pixels, or an intrinsics YAML file")
    p.add_argument("--tag-size", required=True, type=float, help="side of the black square, m")
    p.add_argument("--family", default="tag36h11")
    p.add_argument("--decimate", type=float, default=2.0, help="AprilTag quad decimation")
    p.add_argument("--json", action="store_true", help="print a JSON list")
    a = p.parse_args(argv)
    if not (math.isfinite(a.tag_size) and a.tag_size > 0):
        raise _BadInput(f"--tag-size: expected a finite number > 0 (metres), got {a.tag_size}")
    try:
        intr = _intrinsics(a.intrinsics)
    except (ValueError, IntrinsicsError) as exc:
        raise _BadInput(str(exc) if os.path.isfile(a.intrinsics) else f"--intrinsics: {exc}") from None
    if not os.path.isfile(a.image):
        raise _BadInput(f"{a.image}: no such image file")
    img = cv2.imread(a.image, cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise _BadInput(f"{a.image}: not an image OpenCV can read")
    try:
        check_decimate(a.decimate)
    except ValueError as exc:
        raise _BadInput(f"--decimate: {exc}") from None
    if min(img.shape[:2]) < min_side_px(a.decimate):  # checked here: the C detector crashes on it
        raise _BadInput(f"{a.image} is {img.shape[1]}×{img.shape[0]}: too small for --decimate {a.decimate:g} "
                        f"(each side ≥ {min_side_px(a.decimate)} px)")
    try:
        detector = TagDetector(family=a.family, quad_decimate=a.decimate)
    except Exception as exc:  # noqa: BLE001 - pupil-apriltags raises a bare Exception for an unknown family
        raise _BadInput(f"--family {a.family!r}: {exc}".strip()) from None
    if intr.width is not None and (img.shape[1], img.shape[0]) != (intr.width, intr.height):
        raise _BadInput(f"{a.image} is {img.shape[1]}×{img.shape[0]} but {a.intrinsics} is for "
                        f"{intr.width}×{intr.height}")
    return [{"id": d.id, "theta_ac": d.theta_ac_rad, "distance_m": d.distance_m,
             "camera_in_tag_m": [float(v) for v in d.camera_in_tag_m], "decision_margin": d.decision_margin}
            for d in detector.detect(img, intr, a.tag_size)], a.json


def main(argv: list[str] | None = None) -> int:
    try:
        tags, as_json = run(sys.argv[1:] if argv is None else list(argv))
    except _BadInput as exc:
        print(f"detect: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if as_json:
        print(strict_json.dumps(tags))
    else:
        for t in tags:
            x, y, z = t["camera_in_tag_m"]
            print(f"id {t['id']}: theta_ac {math.degrees(t['theta_ac']):+.1f}°  distance {t['distance_m']:.3f} m  "
                  f"camera_in_tag [{x:+.3f}, {y:+.3f}, {z:+.3f}] m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
