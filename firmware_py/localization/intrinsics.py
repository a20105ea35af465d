"""Camera intrinsics and their files: an OpenCV FileStorage YAML or a ROS camera_info YAML; both are read,
`make calibrate` writes both (the camera_info one beside the OpenCV one, see camera_info_path).

OpenCV FileStorage keys read: camera_matrix (3×3), distortion_coefficients (1×N, OpenCV order k1 k2 p1 p2
k3 …; N ∈ {0, 4, 5, 8, 12, 14}), image_width, image_height (pixels); optional rms (pixels) and date. Other
keys (board, views_used, note, …) are kept by nobody here but are not an error, so the calibration tool may
add its own.

ROS camera_info (the fields camera_calibration_parsers reads and writes): image_width, image_height,
camera_name, camera_matrix {rows: 3, cols: 3, data: [9]}, distortion_model (plumb_bob: 5 coefficients,
rational_polynomial: 8; both OpenCV's order), distortion_coefficients {rows: 1, cols: N, data: [N]},
rectification_matrix (3×3) and projection_matrix (3×4). Only K and D are used: the detector works on the
raw (distorted) image, so R and P, which describe a rectified one, are read for their shape only.
A file is taken as OpenCV's when it carries an `!!opencv-matrix` or a `%YAML:1.0` directive, else as
camera_info (plain YAML, which OpenCV's reader cannot parse: it raised a cv2.error traceback).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import cv2
import numpy as np
import yaml

from firmware_py.atomic_file import atomic_path, write_text_atomic
from firmware_py.input_file import InputFileError
from firmware_py.yaml_file import read_yaml_file

_DIST_LENGTHS = (0, 4, 5, 8, 12, 14)  # what cv2.undistort and friends accept


class IntrinsicsError(InputFileError):
    """Bad intrinsics file or values; the message names the file and the key."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; pixel centres at integer coordinates (OpenCV convention)."""

    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()  # OpenCV order k1 k2 p1 p2 k3 …; empty or all zero = no distortion
    width: int | None = None  # image size the values belong to; None = not checked
    height: int | None = None
    rms_px: float | None = None  # calibration reprojection error, when known
    date: str | None = None

    def __post_init__(self) -> None:
        # tuple, so the dataclass stays hashable (the detector caches undistortion maps per intrinsics)
        object.__setattr__(self, "dist", tuple(float(d) for d in np.ravel(self.dist)))
        for name in ("fx", "fy", "cx", "cy"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"intrinsics {name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, v)
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"intrinsics fx, fy must be > 0, got {self.fx}, {self.fy}")
        if len(self.dist) not in _DIST_LENGTHS:
            raise ValueError(f"intrinsics dist must have one of {_DIST_LENGTHS} coefficients, got {len(self.dist)}")

    @property
    def camera_params(self) -> tuple[float, float, float, float]:
        """(fx, fy, cx, cy), the form pupil-apriltags takes."""
        return (self.fx, self.fy, self.cx, self.cy)

    @property
    def matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return any(d != 0.0 for d in self.dist)

    def without_distortion(self) -> CameraIntrinsics:
        return CameraIntrinsics(self.fx, self.fy, self.cx, self.cy, (), self.width, self.height)


def _read_int(fs: cv2.FileStorage, path: str, key: str) -> int:
    node = fs.getNode(key)
    if node.empty() or not (node.isInt() or node.isReal()):
        raise IntrinsicsError(path, key, "missing or not a number (expected a positive integer, pixels)")
    v = node.real()
    if not math.isfinite(v) or v != int(v) or v <= 0:
        raise IntrinsicsError(path, key, f"expected a positive integer (pixels), got {v}")
    return int(v)


def _read_matrix(fs: cv2.FileStorage, path: str, key: str) -> np.ndarray:
    node = fs.getNode(key)
    mat = None if node.empty() else node.mat()
    if mat is None:
        raise IntrinsicsError(path, key, "missing or not an !!opencv-matrix")
    mat = np.asarray(mat, dtype=np.float64)
    if not np.all(np.isfinite(mat)):
        raise IntrinsicsError(path, key, "contains a non-finite value")
    return mat


_FORMATS = "an OpenCV FileStorage YAML or a ROS camera_info YAML"


def load_intrinsics(path: str) -> CameraIntrinsics:
    """Either format (see the module doc); IntrinsicsError naming the file and key on anything wrong."""
    if not os.path.isfile(path):
        raise IntrinsicsError(path, None, f"no such file (expected {_FORMATS})")
    try:
        with open(path, "rb") as fh:
            head = fh.read(1 << 20)
    except OSError as exc:
        raise IntrinsicsError(path, None, f"cannot read ({exc.strerror})") from None
    try:
        return _load_opencv(path) if _looks_like_opencv(head) else _load_camera_info(path)
    except IntrinsicsError:
        raise
    except ValueError as exc:  # CameraIntrinsics' own checks (a principal point of NaN, …)
        raise IntrinsicsError(path, None, str(exc)) from None


def _looks_like_opencv(head: bytes) -> bool:
    return b"!!opencv-matrix" in head or head.lstrip().startswith(b"%YAML:")


def _load_opencv(path: str) -> CameraIntrinsics:
    try:
        return _read_opencv(path)
    except (cv2.error, SystemError) as exc:  # a node of the wrong kind (mat() of a scalar, …)
        raise IntrinsicsError(path, None, f"not a readable OpenCV FileStorage YAML "
                              f"({(str(exc).splitlines() or [type(exc).__name__])[0]})") from None


def _read_opencv(path: str) -> CameraIntrinsics:
    try:
        fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
        opened = fs.isOpened()
    except (cv2.error, SystemError) as exc:  # what OpenCV raises on a parse error
        raise IntrinsicsError(path, None,
                              f"not a readable OpenCV FileStorage YAML ({str(exc).splitlines()[0]})") from None
    if not opened:
        raise IntrinsicsError(path, None, "not a readable OpenCV FileStorage YAML")
    try:
        k = _read_matrix(fs, path, "camera_matrix")
        if k.shape != (3, 3) or k[0, 0] <= 0 or k[1, 1] <= 0 or k[0, 1] != 0 or np.any(k[2] != [0, 0, 1]):
            raise IntrinsicsError(path, "camera_matrix", f"expected 3×3 [[fx,0,cx],[0,fy,cy],[0,0,1]], got {k.tolist()}")
        node = fs.getNode("distortion_coefficients")
        dist = () if node.empty() else tuple(_read_matrix(fs, path, "distortion_coefficients").ravel())
        if len(dist) not in _DIST_LENGTHS:
            raise IntrinsicsError(path, "distortion_coefficients", f"expected {_DIST_LENGTHS} values, got {len(dist)}")
        width = _read_int(fs, path, "image_width")
        height = _read_int(fs, path, "image_height")
        rms_node, date_node = fs.getNode("rms"), fs.getNode("date")
        rms = None if rms_node.empty() or not math.isfinite(rms_node.real()) else float(rms_node.real())
        date = None if date_node.empty() else (date_node.string() or None)
    finally:
        fs.release()
    return CameraIntrinsics(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), dist, width, height,
                            rms, date)


def write_intrinsics(path: str, intr: CameraIntrinsics, extra: dict[str, str | int | float] | None = None) -> None:
    """Write the FileStorage YAML atomically (a reader never sees half a file); `extra` adds keys (board, …)."""
    if intr.width is None or intr.height is None:
        raise ValueError("write_intrinsics needs the image width and height")
    # FileStorage picks its format from the extension, so the temporary name must end in .yaml
    with atomic_path(path, suffix=".tmp.yaml") as tmp:
        fs = cv2.FileStorage(tmp, cv2.FILE_STORAGE_WRITE)
        fs.write("camera_matrix", intr.matrix)
        fs.write("distortion_coefficients", np.asarray(intr.dist or (0.0,) * 5, np.float64).reshape(1, -1))
        fs.write("image_width", int(intr.width))
        fs.write("image_height", int(intr.height))
        if intr.rms_px is not None:
            fs.write("rms", float(intr.rms_px))
        if intr.date is not None:
            fs.write("date", str(intr.date))
        for key, value in (extra or {}).items():
            fs.write(key, value)
        fs.release()


# -- ROS camera_info ------------------------------------------------------------------------------------
_ROS_MODELS = {"plumb_bob": (5,), "rational_polynomial": (8,)}  # OpenCV's order: k1 k2 p1 p2 k3 [k4 k5 k6]


def camera_info_path(opencv_path: str) -> str:
    """Where `make calibrate` writes the camera_info twin of an OpenCV intrinsics file: x.yaml → x.camera_info.yaml."""
    stem, ext = os.path.splitext(opencv_path)
    return f"{stem}.camera_info{ext or '.yaml'}"


def _ros_matrix(path: str, data: dict, key: str, shape: tuple[int, int]) -> np.ndarray:
    node = data.get(key)
    if not isinstance(node, dict) or not isinstance(node.get("data"), list):
        raise IntrinsicsError(path, key, f"missing or not a {{rows, cols, data}} matrix ({shape[0]}×{shape[1]})")
    values = node["data"]
    if len(values) != shape[0] * shape[1] or node.get("rows", shape[0]) != shape[0] \
            or node.get("cols", shape[1]) != shape[1]:
        raise IntrinsicsError(path, key, f"expected {shape[0]}×{shape[1]} = {shape[0] * shape[1]} values, "
                              f"got rows={node.get('rows')!r} cols={node.get('cols')!r} and {len(values)} values")
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise IntrinsicsError(path, f"{key}.data", "expected numbers")
    with np.errstate(over="ignore"):
        mat = np.array([float(v) if abs(v) < 1e308 else math.inf for v in values]).reshape(shape)
    if not np.all(np.isfinite(mat)):
        raise IntrinsicsError(path, key, "contains a non-finite value")
    return mat


def _ros_size(path: str, data: dict, key: str) -> int:
    v = data.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or not 0 < v <= 100_000:
        raise IntrinsicsError(path, key, f"expected a positive integer (pixels), got {v!r}")
    return v


def _load_camera_info(path: str) -> CameraIntrinsics:
    data = read_yaml_file(path, lambda problem: IntrinsicsError(path, None, problem), _FORMATS)
    if not isinstance(data, dict) or "camera_matrix" not in data:
        raise IntrinsicsError(path, "camera_matrix", f"missing (expected {_FORMATS})")
    k = _ros_matrix(path, data, "camera_matrix", (3, 3))
    if k[0, 0] <= 0 or k[1, 1] <= 0 or k[0, 1] != 0 or k[1, 0] != 0 or np.any(k[2] != [0, 0, 1]):
        raise IntrinsicsError(path, "camera_matrix", f"expected [fx,0,cx, 0,fy,cy, 0,0,1], got {k.ravel().tolist()}")
    model = data.get("distortion_model", "plumb_bob")
    if model not in _ROS_MODELS:
        raise IntrinsicsError(path, "distortion_model", f"expected one of {', '.join(_ROS_MODELS)}, got {model!r}")
    node = data.get("distortion_coefficients")
    n = len(node["data"]) if isinstance(node, dict) and isinstance(node.get("data"), list) else -1
    if n not in _ROS_MODELS[model] and n != 0:
        raise IntrinsicsError(path, "distortion_coefficients", f"{model} has {_ROS_MODELS[model][0]} coefficients, got "
                              f"{'no matrix' if n < 0 else n}")
    dist = tuple(_ros_matrix(path, data, "distortion_coefficients", (1, n)).ravel()) if n else ()
    for key, shape in (("rectification_matrix", (3, 3)), ("projection_matrix", (3, 4))):
        if key in data:
            _ros_matrix(path, data, key, shape)
    width, height = _ros_size(path, data, "image_width"), _ros_size(path, data, "image_height")
    return CameraIntrinsics(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), dist, width, height)


def _ros_model(dist: tuple[float, ...]) -> tuple[str, tuple[float, ...]]:
    """camera_info's distortion model for OpenCV coefficients (4 and 5 are plumb_bob, padded with k3 = 0)."""
    if len(dist) in (0, 4, 5):
        return "plumb_bob", tuple(dist) + (0.0,) * (5 - len(dist))
    if len(dist) == 8:
        return "rational_polynomial", tuple(dist)
    raise ValueError(f"camera_info has no distortion model for {len(dist)} coefficients (0, 4, 5 or 8 only)")


def write_camera_info(path: str, intr: CameraIntrinsics, camera_name: str = "head_camera") -> None:
    """The ROS camera_info YAML of `intr`, atomically. R = identity and P = [K | 0]: a monocular camera."""
    if intr.width is None or intr.height is None:
        raise ValueError("write_camera_info needs the image width and height")
    model, dist = _ros_model(intr.dist)
    k = intr.matrix
    p = np.hstack([k, np.zeros((3, 1))])

    def matrix(m: np.ndarray) -> dict:
        return {"rows": int(m.shape[0]), "cols": int(m.shape[1]), "data": [float(v) for v in m.ravel()]}

    doc = {"image_width": int(intr.width), "image_height": int(intr.height), "camera_name": camera_name,
           "camera_matrix": matrix(k), "distortion_model": model,
           "distortion_coefficients": matrix(np.array(dist, dtype=float).reshape(1, -1)),
           "rectification_matrix": matrix(np.eye(3)), "projection_matrix": matrix(p)}
    write_text_atomic(path, yaml.safe_dump(doc, sort_keys=False, default_flow_style=None))


def parse_intrinsics_arg(text: str) -> CameraIntrinsics:
    """'fx,fy,cx,cy' (pixels, no distortion), the command-line form."""
    parts = [p.strip() for p in text.split(",")]
    if len(parts) != 4:
        raise ValueError(f"--intrinsics expects fx,fy,cx,cy (4 numbers, pixels), got {text!r}")
    try:
        fx, fy, cx, cy = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--intrinsics expects fx,fy,cx,cy (4 numbers, pixels), got {text!r}") from None
    return CameraIntrinsics(fx, fy, cx, cy)
