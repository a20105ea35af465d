"""Messages in Foxglove's well-known schemas, so a run opens in Foxglove with the robot in the 3D panel and no
set-up: /tf (foxglove.FrameTransforms: world → head, head → camera with the pan angle), /head_pose (the
estimate; the harness adds /truth_pose) as foxglove.PoseInFrame, /path, the desired path, as a
foxglove.SceneUpdate line strip written once at the start, and, when camera frames are recorded
(telemetry/camera_log.py), /camera (foxglove.CompressedImage, JPEG) with /camera/annotations
(foxglove.ImageAnnotations: each detected tag's outline and id).

Frames: `world` (x, y on the floor, z up), `head` (the head module on the floor plane: x forward, yaw from
the head pose), `camera` (the optical centre, turned by the pan angle about z and lifted to the camera
height). Times are {sec, nsec} of the wall clock (TelemetryWriter.wall_ns). The JSON schemas are the subset
of Foxglove's own schema files (github.com/foxglove/schemas, JSON flavour) that these messages fill.
"""
from __future__ import annotations

import base64
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # numpy only names a type here
    import numpy as np

_NUM = {"type": "number"}
_TIME = {"type": "object", "title": "time", "properties": {"sec": {"type": "integer", "minimum": 0},
                                                           "nsec": {"type": "integer", "minimum": 0}}}
_VEC3 = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM}}
_QUAT = {"type": "object", "properties": {"x": _NUM, "y": _NUM, "z": _NUM, "w": _NUM}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {"r": _NUM, "g": _NUM, "b": _NUM, "a": _NUM}}

FRAME_TRANSFORM_SCHEMA = {
    "title": "foxglove.FrameTransform", "type": "object",
    "properties": {"timestamp": _TIME, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
                   "translation": _VEC3, "rotation": _QUAT},
}
FRAME_TRANSFORMS_SCHEMA = {
    "title": "foxglove.FrameTransforms", "type": "object",
    "properties": {"transforms": {"type": "array", "items": FRAME_TRANSFORM_SCHEMA}},
}
POSE_IN_FRAME_SCHEMA = {
    "title": "foxglove.PoseInFrame", "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
}
_LINE = {"type": "object", "properties": {
    "type": {"type": "integer", "description": "0 LINE_STRIP, 1 LINE_LOOP, 2 LINE_LIST"}, "pose": _POSE,
    "thickness": _NUM, "scale_invariant": {"type": "boolean"}, "points": {"type": "array", "items": _VEC3},
    "color": _COLOR, "colors": {"type": "array", "items": _COLOR}, "indices": {"type": "array", "items": {"type": "integer"}},
}}
_EMPTY_LIST = {"type": "array", "items": {"type": "object", "properties": {}}}
SCENE_UPDATE_SCHEMA = {
    "title": "foxglove.SceneUpdate", "type": "object",
    "properties": {
        "deletions": _EMPTY_LIST,
        "entities": {"type": "array", "items": {"type": "object", "properties": {
            "timestamp": _TIME, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": _TIME,
            "frame_locked": {"type": "boolean"},
            "metadata": {"type": "array", "items": {"type": "object", "properties": {
                "key": {"type": "string"}, "value": {"type": "string"}}}},
            "arrows": _EMPTY_LIST, "cubes": _EMPTY_LIST, "spheres": _EMPTY_LIST, "cylinders": _EMPTY_LIST,
            "lines": {"type": "array", "items": _LINE}, "triangles": _EMPTY_LIST, "texts": _EMPTY_LIST,
            "models": _EMPTY_LIST}}},
    },
}

COMPRESSED_IMAGE_SCHEMA = {
    "title": "foxglove.CompressedImage", "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"},
                   "data": {"type": "string", "contentEncoding": "base64"},
                   "format": {"type": "string", "description": "jpeg"}},
}
_POINT2 = {"type": "object", "properties": {"x": _NUM, "y": _NUM}}
_POINTS_ANNOTATION = {"type": "object", "properties": {
    "timestamp": _TIME, "type": {"type": "integer", "description": "1 POINTS, 2 LINE_LOOP, 3 LINE_STRIP, 4 LINE_LIST"},
    "points": {"type": "array", "items": _POINT2}, "outline_color": _COLOR,
    "outline_colors": {"type": "array", "items": _COLOR}, "fill_color": _COLOR, "thickness": _NUM}}
_TEXT_ANNOTATION = {"type": "object", "properties": {
    "timestamp": _TIME, "position": _POINT2, "text": {"type": "string"}, "font_size": _NUM,
    "text_color": _COLOR, "background_color": _COLOR}}
IMAGE_ANNOTATIONS_SCHEMA = {
    "title": "foxglove.ImageAnnotations", "type": "object",
    "properties": {"timestamp": _TIME, "circles": _EMPTY_LIST, "points": {"type": "array", "items": _POINTS_ANNOTATION},
                   "texts": {"type": "array", "items": _TEXT_ANNOTATION}},
}

# topic → (schema name, schema); registered by TelemetryWriter beside the snake.* topics
FOXGLOVE_TOPICS = {
    "/tf": ("foxglove.FrameTransforms", FRAME_TRANSFORMS_SCHEMA),
    "/head_pose": ("foxglove.PoseInFrame", POSE_IN_FRAME_SCHEMA),
    "/truth_pose": ("foxglove.PoseInFrame", POSE_IN_FRAME_SCHEMA),
    "/path": ("foxglove.SceneUpdate", SCENE_UPDATE_SCHEMA),
    "/camera": ("foxglove.CompressedImage", COMPRESSED_IMAGE_SCHEMA),
    "/camera/annotations": ("foxglove.ImageAnnotations", IMAGE_ANNOTATIONS_SCHEMA),
}


def stamp(wall_ns: int) -> dict:
    return {"sec": wall_ns // 1_000_000_000, "nsec": wall_ns % 1_000_000_000}


def yaw_quaternion(yaw_rad: float) -> dict:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw_rad / 2.0), "w": math.cos(yaw_rad / 2.0)}


def _transform(ts: dict, parent: str, child: str, xyz: tuple[float, float, float], yaw_rad: float) -> dict:
    return {"timestamp": ts, "parent_frame_id": parent, "child_frame_id": child,
            "translation": {"x": xyz[0], "y": xyz[1], "z": xyz[2]}, "rotation": yaw_quaternion(yaw_rad)}


def frame_transforms(wall_ns: int, head_xy_yaw: tuple[float, float, float] | None, pan_rad: float | None,
                     camera_height_m: float, camera_ahead_m: float) -> dict:
    """/tf for one tick: world → head when the head pose is known, head → camera when the pan angle is.
    The camera sits `camera_ahead_m` ahead of the pan axis along its own look direction."""
    ts, out = stamp(wall_ns), []
    if head_xy_yaw is not None:
        x, y, yaw = head_xy_yaw
        out.append(_transform(ts, "world", "head", (x, y, 0.0), yaw))
    if pan_rad is not None:
        ahead = (camera_ahead_m * math.cos(pan_rad), camera_ahead_m * math.sin(pan_rad), camera_height_m)
        out.append(_transform(ts, "head", "camera", ahead, pan_rad))
    return {"transforms": out}


def pose_in_frame(wall_ns: int, x_m: float, y_m: float, yaw_rad: float, frame_id: str = "world") -> dict:
    return {"timestamp": stamp(wall_ns), "frame_id": frame_id,
            "pose": {"position": {"x": x_m, "y": y_m, "z": 0.0}, "orientation": yaw_quaternion(yaw_rad)}}


def path_scene(wall_ns: int, points_xy: Sequence[Sequence[float]] | np.ndarray, entity_id: str = "desired_path") -> dict:
    """The desired path as one green line strip on the floor, shown for the whole run (lifetime 0)."""
    ts = stamp(wall_ns)
    line = {"type": 0, "pose": {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": yaw_quaternion(0.0)},
            "thickness": 0.02, "scale_invariant": False,
            "points": [{"x": float(x), "y": float(y), "z": 0.0} for x, y in points_xy],
            "color": {"r": 0.1, "g": 0.8, "b": 0.2, "a": 1.0}, "colors": [], "indices": []}
    entity = {"timestamp": ts, "frame_id": "world", "id": entity_id, "lifetime": {"sec": 0, "nsec": 0},
              "frame_locked": False, "metadata": [], "arrows": [], "cubes": [], "spheres": [], "cylinders": [],
              "lines": [line], "triangles": [], "texts": [], "models": []}
    return {"deletions": [], "entities": [entity]}


def tick_head_pose(tick: dict) -> tuple[float, float, float] | None:
    """(x, y, yaw) of a /tick message's head pose estimate, or None when it has none."""
    hp = tick.get("head_pose") or {}
    values = (hp.get("x_m"), hp.get("y_m"), hp.get("yaw_rad"))
    if not hp.get("valid") or any(not isinstance(v, (int, float)) or not math.isfinite(v) for v in values):
        return None
    return float(hp["x_m"]), float(hp["y_m"]), float(hp["yaw_rad"])


def tick_pan_rad(tick: dict) -> float | None:
    pan = tick.get("pan") or {}
    for key in ("meas_rad", "cmd_rad"):  # the measured angle when read, else what was commanded
        v = pan.get(key)
        if isinstance(v, (int, float)) and math.isfinite(v):
            return float(v)
    return None


def compressed_image(wall_ns: int, jpeg: bytes, frame_id: str = "camera") -> dict:
    """A /camera message: the JPEG's bytes base64-encoded, as Foxglove's JSON encoding carries `bytes`."""
    return {"timestamp": stamp(wall_ns), "frame_id": frame_id, "data": base64.b64encode(jpeg).decode("ascii"),
            "format": "jpeg"}


# tag outline colours: the marker the pan follows, the others the pose was solved from, tags detected but unused
PAN_TAG_RGBA = (1.0, 0.55, 0.0, 1.0)
POSE_TAG_RGBA = (0.1, 0.8, 0.2, 1.0)
OTHER_TAG_RGBA = (0.9, 0.1, 0.1, 1.0)


@dataclass(frozen=True)
class TagOutline:
    """One detected tag as /camera/annotations draws it: corners in the OpenCV convention (pixel centres
    at integers, the detector's), its id, and its part in the fix ("pan", "pose" or "unused")."""
    tag_id: int
    corners_px: tuple[tuple[float, float], ...]
    role: str


def _rgba(c: tuple[float, float, float, float]) -> dict:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


_ROLE_RGBA = {"pan": PAN_TAG_RGBA, "pose": POSE_TAG_RGBA, "unused": OTHER_TAG_RGBA}


def tag_annotations(wall_ns: int, tags: list[TagOutline]) -> dict:
    """A /camera/annotations message: each tag a closed outline of its 4 corners and a label. Foxglove's
    image coordinates put the origin at the top-left corner of the top-left pixel, OpenCV's at its centre:
    hence the half pixel."""
    ts, clear = stamp(wall_ns), _rgba((0.0, 0.0, 0.0, 0.0))
    points, texts = [], []
    for tag in tags:
        color = _rgba(_ROLE_RGBA.get(tag.role, OTHER_TAG_RGBA))
        corners = [{"x": float(u) + 0.5, "y": float(v) + 0.5} for u, v in tag.corners_px]
        points.append({"timestamp": ts, "type": 2, "points": corners, "outline_color": color,
                       "outline_colors": [], "fill_color": clear, "thickness": 2.0})
        texts.append({"timestamp": ts, "position": corners[0], "text": f"{tag.tag_id} {tag.role}",
                      "font_size": 14.0, "text_color": color, "background_color": _rgba((0.0, 0.0, 0.0, 0.6))})
    return {"timestamp": ts, "circles": [], "points": points, "texts": texts}
