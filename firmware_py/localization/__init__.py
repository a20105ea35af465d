"""Visual localisation: AprilTag detection, per-detection geometry, and the head pose (paper eqs. 3–5).

See docs/localization.md for the frames, sign conventions and measured accuracy.
"""
from .detector import Detection, TagDetector
from .estimator import (
    EstimatorTuning,
    HeadGeometry,
    HeadPose,
    LocalizationEstimator,
    head_pose_from_detection,
)
from .geometry import (
    PAN_LIMIT_RAD,
    camera_in_tag_m,
    distance_m,
    head_yaw_rad,
    pan_command_rad,
    theta_ac_rad,
    wrap_angle,
)
from .intrinsics import (
    CameraIntrinsics,
    IntrinsicsError,
    load_intrinsics,
    parse_intrinsics_arg,
    write_intrinsics,
)
from .level_pose import LevelPoseSolution, solve_level_pose
from .marker_map import Marker, MarkerMap, MarkerMapError, load_marker_map, marker_map_from_dict
from .pan_aim import PanAim, search_pan_angle

__all__ = [
    "PAN_LIMIT_RAD",
    "CameraIntrinsics",
    "Detection",
    "EstimatorTuning",
    "HeadGeometry",
    "HeadPose",
    "IntrinsicsError",
    "LevelPoseSolution",
    "LocalizationEstimator",
    "Marker",
    "MarkerMap",
    "MarkerMapError",
    "PanAim",
    "TagDetector",
    "camera_in_tag_m",
    "distance_m",
    "head_pose_from_detection",
    "head_yaw_rad",
    "load_intrinsics",
    "load_marker_map",
    "marker_map_from_dict",
    "pan_command_rad",
    "parse_intrinsics_arg",
    "search_pan_angle",
    "solve_level_pose",
    "theta_ac_rad",
    "wrap_angle",
    "write_intrinsics",
]
