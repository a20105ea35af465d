"""The marker map: where each AprilTag board is in the world.

File format (YAML):

    tag_family: tag36h11
    tag_size_m: 0.30            # side of the black square
    markers:
      - {id: 0, position_m: [x, y, z], facing_yaw_rad: 1.5708}

position_m is the tag centre (world: x, y on the floor, z up); facing_yaw_rad is the world yaw toward which
the printed face points (boards are vertical). β = facing_yaw + π is the yaw along which the camera must
look to face the marker squarely. Unknown keys are errors: a typo such as `facing_yaw_deg` must not be
silently ignored.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from firmware_py.angles import wrap_angle
from firmware_py.input_file import InputFileError
from firmware_py.yaml_file import read_yaml_file

from .geometry import tag_rotation_in_world

_TOP_KEYS = {"tag_family", "tag_size_m", "markers"}
# The families pupil-apriltags detects, with their number of codes (valid ids are 0 … n − 1): a map naming
# another family, or an id its family does not have, could never be seen, so it is refused at load time.
TAG_FAMILY_SIZES = {
    "tag36h11": 587, "tag25h9": 35, "tag16h5": 30, "tagCircle21h7": 38, "tagCircle49h12": 65535,
    "tagCustom48h12": 42211, "tagStandard41h12": 2115, "tagStandard52h13": 48714,
}
_MARKER_KEYS = {"id", "position_m", "facing_yaw_rad"}


class MarkerMapError(InputFileError):
    """Bad marker map; the message names the file and the key."""


@dataclass(frozen=True)
class Marker:
    id: int
    position_m: np.ndarray  # (3,) tag centre in the world
    facing_yaw_rad: float

    @property
    def beta_rad(self) -> float:
        """World yaw along which the camera looks when it faces this marker squarely."""
        return wrap_angle(self.facing_yaw_rad + math.pi)

    @property
    def rotation_tag_to_world(self) -> np.ndarray:
        """R^w_tgt: columns are the pupil-apriltags tag axes (x right, y down, z into the board) in the world."""
        return tag_rotation_in_world(self.beta_rad)


@dataclass(frozen=True)
class MarkerMap:
    tag_family: str
    tag_size_m: float
    markers: dict[int, Marker] = field(default_factory=dict)

    def get(self, tag_id: int) -> Marker | None:
        return self.markers.get(tag_id)

    def __contains__(self, tag_id: int) -> bool:
        return tag_id in self.markers

    def __len__(self) -> int:
        return len(self.markers)


def _number(path: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MarkerMapError(path, key, f"expected a finite number, got {value!r}")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond a float's range
        number = math.inf
    if not math.isfinite(number):
        raise MarkerMapError(path, key, f"expected a finite number, got {value!r}")
    return number


def marker_map_from_dict(data: Any, path: str = "<marker map>") -> MarkerMap:
    _check_keys(path, data, _TOP_KEYS, None)
    family = data["tag_family"]
    if not isinstance(family, str) or not family:
        raise MarkerMapError(path, "tag_family", f"expected a family name such as tag36h11, got {family!r}")
    if family not in TAG_FAMILY_SIZES:
        raise MarkerMapError(path, "tag_family", f"{family!r} is not one of {', '.join(TAG_FAMILY_SIZES)}")
    size = _number(path, "tag_size_m", data["tag_size_m"])
    if size <= 0:
        raise MarkerMapError(path, "tag_size_m", f"expected > 0 (metres), got {size}")
    items = data["markers"]
    if not isinstance(items, list) or not items:
        raise MarkerMapError(path, "markers", f"expected a non-empty list of markers, got {items!r}")
    markers: dict[int, Marker] = {}
    for i, item in enumerate(items):
        marker = _marker(path, f"markers[{i}]", item, family)
        if marker.id in markers:
            raise MarkerMapError(path, f"markers[{i}].id", f"duplicate id {marker.id}")
        markers[marker.id] = marker
    return MarkerMap(family, size, markers)


def _check_keys(path: str, data: object, keys: frozenset[str] | set[str], where: str | None) -> None:
    """`data` is a mapping with exactly `keys`; unknown before missing: a misspelt key is reported as itself,
    not as the key it was meant to be."""
    if not isinstance(data, dict):
        got = repr(data) if where else type(data).__name__
        raise MarkerMapError(path, where, f"expected a mapping with keys {sorted(keys)}, got {got}")
    prefix = f"{where}." if where else ""
    for key in sorted(data.keys() - keys, key=str):
        raise MarkerMapError(path, f"{prefix}{key}", f"unknown key (expected only {sorted(keys)})")
    for key in sorted(keys - data.keys()):
        raise MarkerMapError(path, f"{prefix}{key}", "missing")


def _marker(path: str, where: str, item: object, family: str) -> Marker:
    """One entry of `markers` (at `where`, e.g. markers[2]), its id within the family's."""
    _check_keys(path, item, _MARKER_KEYS, where)
    assert isinstance(item, dict)  # _check_keys refused anything else
    n_ids = TAG_FAMILY_SIZES[family]
    tag_id = item["id"]
    if isinstance(tag_id, bool) or not isinstance(tag_id, int) or tag_id < 0:
        raise MarkerMapError(path, f"{where}.id", f"expected a non-negative integer, got {tag_id!r}")
    if tag_id >= n_ids:
        raise MarkerMapError(path, f"{where}.id", f"{tag_id} is outside {family} (ids 0..{n_ids - 1})")
    pos = item["position_m"]
    if not isinstance(pos, list) or len(pos) != 3:
        raise MarkerMapError(path, f"{where}.position_m", f"expected [x, y, z] in metres, got {pos!r}")
    xyz = np.array([_number(path, f"{where}.position_m[{k}]", v) for k, v in enumerate(pos)])
    yaw = _number(path, f"{where}.facing_yaw_rad", item["facing_yaw_rad"])
    return Marker(tag_id, xyz, yaw)


def load_marker_map(path: str) -> MarkerMap:
    data = read_yaml_file(path, lambda problem: MarkerMapError(path, None, problem), "a YAML marker map")
    return marker_map_from_dict(data, path)
