"""The field spec of the config schema, in a neutral module so domain modules can declare their own fields.

A config node is a plain frozen dataclass declared in its domain module (firmware_py.gait.GaitParams,
firmware_py.reward.RewardParams, ...); each field's `spec(...)` metadata holds its range, choices, unit
notes and whether the config must set it. firmware_py.config's loader reads that metadata to validate
the YAML, and `check_fields` applies the same rule to an object built in code, so a range is written once.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
from collections.abc import Mapping
from dataclasses import field, fields
from typing import Any


class FieldError(ValueError):
    """A field outside its spec: the loader turns it into a one-line ConfigError naming file and key."""

    def __init__(self, name: str, expected: str, got: object) -> None:
        super().__init__(f"{name}: expected {expected}, got {got!r}")
        self.name, self.expected, self.got = name, expected, got


def spec(lo: float | None = None, hi: float | None = None, choices: tuple | None = None, file: bool = False,
         relpath: bool = False, default: Any = dataclasses.MISSING, required: bool = False, copied_from: str = "",
         doc: str = "") -> Any:
    """A dataclass field with a range [lo, hi], a set of choices, 'is a file that must exist' or 'a path
    relative to the config file'. `required`: the config must set it even though code may leave it at its
    default. `copied_from`: not a YAML key; the loader fills it from that (already loaded) dotted key, so a
    value the domain object needs but another section owns is written once in the YAML."""
    meta = {"lo": lo, "hi": hi, "choices": choices, "file": file, "relpath": relpath or file,
            "required": required, "copied_from": copied_from, "doc": doc}
    if isinstance(default, (list, dict)):
        return field(default_factory=functools.partial(copy.copy, default), metadata=meta)  # each its own copy
    return field(default=default, metadata=meta)


def describe(meta: Mapping[str, Any], typ: Any) -> str:
    """What a field expects, as the error message says it."""
    if meta.get("choices"):
        return "one of " + ", ".join(str(c) for c in meta["choices"])
    name = getattr(typ, "__name__", str(typ))
    if meta.get("lo") is not None:
        return f"{name} in [{meta['lo']}, {meta['hi']}]"
    return name


def out_of_spec(meta: Mapping[str, Any], value: object) -> bool:
    """True if a (type-checked) scalar breaks its field's choices or range."""
    if meta.get("choices") and value not in meta["choices"]:
        return True
    return meta.get("lo") is not None and not (meta["lo"] <= value <= meta["hi"])


def check_fields(obj: Any) -> None:
    """Raise FieldError for the first field of `obj` outside its spec: a domain object built in code obeys
    the ranges the config loader enforces (call from __post_init__)."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        if isinstance(value, (int, float, str)) and out_of_spec(f.metadata, value):
            raise FieldError(f.name, describe(f.metadata, type(value)), value)
