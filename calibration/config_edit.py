"""Targeted edits of the robot's config file: change a few scalar values, keep everything else byte for byte.

The config is hand-written YAML with comments that explain the numbers; a load/dump round trip through
PyYAML would drop them (and reorder, reflow and requote the rest). Instead the file is *composed* (PyYAML's
node tree carries each scalar's start and end offsets in the text), only the spans of the scalars being
changed are replaced, and the result is checked twice before it replaces the file:

1. read back, it is the old document with exactly those values changed (nothing else moved: an anchor/alias
   shared with another key, say, would change that key too and is refused);
2. `firmware_py.config.load_config` accepts it (it is written as a temporary file beside the original, so
   relative file paths in it resolve as they will for the daemon).

The file is then replaced atomically (temp file, fsync, rename; mode kept): a reader, or a power cut, sees
the old file or the new one, never half of one.
"""

from __future__ import annotations

import copy
import itertools
import math
import os
import re
from collections.abc import Mapping, Sequence

import yaml

from firmware_py.atomic_file import atomic_path
from firmware_py.config import ConfigError, load_config

_NUMBER = re.compile(r"^[-+]?(\d[\d_]*)?\.?\d*([eE][-+]?\d+)?$")
Key = tuple  # e.g. ("devices", "pan", "zero_ticks") or ("devices", "joints", "channels", 3, "neutral_us")


class ConfigEditError(ValueError):
    """The edit cannot be made safely; the message names the file and the key."""


def dotted(key: Key) -> str:
    out = ""
    for k in key:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out


def _format(value) -> str:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TypeError(f"only finite numbers can be written, got {value!r}")
    if isinstance(value, float):
        return str(int(value)) if value.is_integer() else repr(value)
    return str(value)


def _scalar_node(root, key: Key, path: str):
    node = root
    for i, k in enumerate(key):
        where = dotted(key[: i + 1])
        if isinstance(k, int):
            if not isinstance(node, yaml.SequenceNode) or not 0 <= k < len(node.value):
                raise ConfigEditError(f"{path}: {where}: no such list item")
            node = node.value[k]
        else:
            if not isinstance(node, yaml.MappingNode):
                raise ConfigEditError(f"{path}: {where}: the parent is not a mapping")
            for kn, vn in node.value:
                if isinstance(kn, yaml.ScalarNode) and kn.value == k:
                    node = vn
                    break
            else:
                raise ConfigEditError(f"{path}: {where}: missing")
    if not isinstance(node, yaml.ScalarNode) or node.style is not None:
        raise ConfigEditError(f"{path}: {dotted(key)}: expected a plain number to replace")
    return node


def _set(doc, key: Key, value) -> None:
    for k in key[:-1]:
        doc = doc[k]
    doc[key[-1]] = value


def edit_text(text: str, changes: Mapping[Key, float], path: str = "<config>") -> str:
    """The text with each key's scalar replaced; ConfigEditError if a key is missing or not a plain number,
    or if the edit would change anything else."""
    root = yaml.compose(text)
    spans = []
    for key, value in changes.items():
        node = _scalar_node(root, tuple(key), path)
        start, end = node.start_mark.index, node.end_mark.index
        if not _NUMBER.match(text[start:end]):  # e.g. '&anchor 7': the span is more than the number
            raise ConfigEditError(f"{path}: {dotted(key)}: expected a plain number to replace, found "
                                  f"{text[start:end]!r}; edit the file by hand")
        spans.append((start, end, _format(value), key))
    spans.sort(reverse=True)
    for (start, _, _, k1), (_, end, _, k2) in itertools.pairwise(spans):
        if end > start:  # the same text twice: an alias
            raise ConfigEditError(f"{path}: {dotted(k1)} and {dotted(k2)} share one value (anchor/alias)")
    out = text
    for start, end, new, _ in spans:
        out = out[:start] + new + out[end:]
    expected = copy.deepcopy(yaml.safe_load(text))
    for key, value in changes.items():
        _set(expected, tuple(key), yaml.safe_load(_format(value)))
    try:
        same = yaml.safe_load(out) == expected
    except yaml.YAMLError:
        same = False
    if not same:
        raise ConfigEditError(f"{path}: editing {', '.join(dotted(k) for k in changes)} would change other "
                              "values too (an anchor/alias?); edit the file by hand")
    return out


def write_config_values(path: str, changes: Mapping[Key, float]) -> list[tuple[str, object, object]]:
    """Edit `path` in place (atomically, validated); returns (key, old, new) for each change.

    Raises ConfigEditError, or firmware_py.config.ConfigError when the edited config does not validate
    (the file is then left as it was).
    """
    path = os.path.realpath(path)  # a symlinked config: edit the file it points to
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    old_doc = yaml.safe_load(text)
    report = []
    for key in changes:
        node = old_doc
        for k in key:
            node = node[k]
        report.append((dotted(tuple(key)), node, changes[key]))
    new_text = edit_text(text, changes, path)
    with atomic_path(path, suffix=".tmp.yaml") as tmp:  # the edit replaces the file only once it validates
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(new_text)
        try:
            load_config(tmp)
        except ConfigError as exc:  # name the real file, not the temporary one
            raise ConfigError(str(exc).replace(tmp, path)) from None
    return report


def channel_key(index: int, field: str) -> Key:
    return ("devices", "joints", "channels", index, field)


PAN_ZERO_KEY: Key = ("devices", "pan", "zero_ticks")


def describe(report: Sequence[tuple[str, object, object]]) -> list[str]:
    def fmt(v):
        try:
            return _format(v)
        except TypeError:
            return repr(v)

    return [f"{k}: {fmt(old)} -> {fmt(new)}" for k, old, new in report]
