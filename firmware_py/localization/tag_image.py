"""The printed face of an AprilTag, drawn once for the marker sheets, the simulator's boards and synthetic
test frames.

OpenCV's aruco module holds the AprilTag families' codes but draws them turned by 180° against AprilTag's
own images (the corner pupil-apriltags reports first then lands on the printed top-right); turning the
drawing back gives the canonical orientation, so a printed sheet reads the same to every AprilTag tool.
"""
from __future__ import annotations

import cv2
import numpy as np

ARUCO_DICTIONARIES = {
    "tag36h11": "DICT_APRILTAG_36h11",
    "tag25h9": "DICT_APRILTAG_25h9",
    "tag16h5": "DICT_APRILTAG_16h5",
}


def dictionary(family: str) -> cv2.aruco.Dictionary:
    if family not in ARUCO_DICTIONARIES:
        raise ValueError(f"cannot draw tag family {family!r}; drawable: {', '.join(ARUCO_DICTIONARIES)}")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, ARUCO_DICTIONARIES[family]))


def square_bits(family: str = "tag36h11") -> int:
    """Side of the black square in bits: the code plus a one-bit black border each side."""
    return dictionary(family).markerSize + 2


def tag_square(tag_id: int, px_per_bit: int, family: str = "tag36h11") -> np.ndarray:
    """The black square with its code (uint8, side square_bits·px_per_bit), row 0 at the printed top."""
    d = dictionary(family)
    n_ids = d.bytesList.shape[0]
    if not 0 <= int(tag_id) < n_ids:
        raise ValueError(f"{family} id must be in [0, {n_ids - 1}], got {tag_id}")
    img = cv2.aruco.generateImageMarker(d, int(tag_id), (d.markerSize + 2) * px_per_bit, borderBits=1)
    return np.ascontiguousarray(np.rot90(img, 2))
