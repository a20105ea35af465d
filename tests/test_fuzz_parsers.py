"""Fuzz the parsers of user input: random bytes and strings into the config, marker map, intrinsics, path
spec and fault spec parsers. Only each parser's typed error may come out (issue 17), never a
UnicodeDecodeError, KeyError, TypeError or a crash of the C code underneath (OpenCV's FileStorage)."""
from __future__ import annotations

import string
from pathlib import Path

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_py.config import ConfigError, load_config, load_config_dict, read_config_tree
from firmware_py.localization.intrinsics import IntrinsicsError, load_intrinsics
from firmware_py.localization.marker_map import MarkerMapError, load_marker_map, marker_map_from_dict
from firmware_py.paths import PathSpecError, parse_path
from sim_harness.faults import FaultSpecError, parse_faults

REPO = Path(__file__).resolve().parents[1]
HARNESS = read_config_tree(str(REPO / "sim_harness" / "configs" / "harness.yaml"))
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])

# YAML-shaped values: what a config or marker map could hold, however wrong
scalars = st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=True, allow_infinity=True),
                    st.text(max_size=20), st.just(10**400))
trees = st.recursive(scalars, lambda kids: st.one_of(st.lists(kids, max_size=4),
                                                     st.dictionaries(st.one_of(st.text(max_size=12), st.integers()),
                                                                     kids, max_size=4)), max_leaves=20)
# text made of the characters the grammars use, so the fuzzer reaches past the first check
spec_text = st.text(alphabet=string.ascii_lowercase + string.digits + ":=,;.-+_ eEnaif", max_size=60)
yaml_text = st.text(alphabet=string.printable + "éλ\u2028", max_size=200)


def _file(tmp_path_factory, data: bytes, suffix=".yaml") -> str:
    path = tmp_path_factory.mktemp("fuzz") / f"input{suffix}"
    path.write_bytes(data)
    return str(path)


@FUZZ
@given(data=st.one_of(st.binary(max_size=400), yaml_text.map(str.encode)))
def test_config_file_of_anything(tmp_path_factory, data):
    try:
        load_config(_file(tmp_path_factory, data))
    except ConfigError:
        pass


@FUZZ
@given(section=st.sampled_from(sorted(HARNESS)), value=trees)
def test_config_with_any_section_value(section, value):
    """One section of the shipped harness config replaced by anything."""
    try:
        load_config_dict({**HARNESS, section: value}, "fuzz.yaml")
    except ConfigError:
        pass


@FUZZ
@given(section=st.sampled_from([k for k, v in HARNESS.items() if isinstance(v, dict)]), data=st.data())
def test_config_with_any_key_value(section, data):
    """One key of one section replaced by anything: the per-key checks, not just the section's shape."""
    key = data.draw(st.sampled_from(sorted(HARNESS[section])))
    try:
        load_config_dict({**HARNESS, section: {**HARNESS[section], key: data.draw(trees)}}, "fuzz.yaml")
    except ConfigError:
        pass


@FUZZ
@given(data=st.one_of(st.binary(max_size=400), yaml_text.map(str.encode)))
def test_marker_map_file_of_anything(tmp_path_factory, data):
    try:
        load_marker_map(_file(tmp_path_factory, data))
    except MarkerMapError:
        pass


@FUZZ
@given(value=trees, markers=st.lists(trees, max_size=3))
def test_marker_map_of_any_shape(value, markers):
    for doc in (value, {"tag_family": "tag36h11", "tag_size_m": 0.2, "markers": markers}):
        try:
            marker_map_from_dict(doc, "fuzz.yaml")
        except MarkerMapError:
            pass


@FUZZ
@given(data=st.one_of(st.binary(max_size=400), yaml_text.map(str.encode),
                      st.sampled_from([b"%YAML:1.0\n", b"%YAML:1.0\ncamera_matrix: 3\n",
                                       b"%YAML:1.0\ncamera_matrix: !!opencv-matrix\n  rows: 3\n"]).flatmap(
                          lambda head: st.binary(max_size=120).map(lambda tail: head + tail))))
def test_intrinsics_file_of_anything(tmp_path_factory, data):
    """Both readers: OpenCV FileStorage (the %YAML:1.0 / !!opencv-matrix files) and camera_info (the rest)."""
    try:
        load_intrinsics(_file(tmp_path_factory, data))
    except IntrinsicsError:
        pass


@FUZZ
@given(doc=st.dictionaries(st.sampled_from(["image_width", "image_height", "camera_matrix", "distortion_model",
                                            "distortion_coefficients", "rectification_matrix",
                                            "projection_matrix", "camera_name"]), trees, max_size=8))
def test_camera_info_of_any_shape(tmp_path_factory, doc):
    try:
        load_intrinsics(_file(tmp_path_factory, yaml.safe_dump(doc).encode()))
    except IntrinsicsError:
        pass


@FUZZ
@given(text=st.one_of(spec_text, st.text(max_size=40),
                      st.sampled_from(["line:y=", "sine:a=", "circle:r="]).flatmap(
                          lambda k: spec_text.map(lambda t: k + t))))
def test_path_spec_of_anything(text):
    try:
        parse_path(text)
    except PathSpecError:
        pass


@FUZZ
@given(text=st.one_of(spec_text, st.text(max_size=40),
                      st.sampled_from(["camera_drop:rate=", "marker_occlusion:t=", "policy_nan:t=",
                                       "pan_error:bit=", "overrun:ms=", "marker_occlusion:id="]).flatmap(
                          lambda k: spec_text.map(lambda t: k + t))))
def test_fault_spec_of_anything(text):
    try:
        parse_faults(text)
    except FaultSpecError:
        pass
