"""The generic half of the config: a YAML mapping into frozen dataclasses, checked against their `spec` metadata.

It knows nothing of the robot: firmware_py.config declares the sections and the rules across them and calls this.
Every error is one line naming the file, the key and what was expected (ConfigError).

- `SchemaLoader.build(cls, mapping, prefix)`: a dataclass from a mapping, recursively (nested dataclasses, lists of
  them, `X | None`), each scalar checked against its field's range or choices (firmware_py.schema.spec); a field
  with `copied_from` is filled from that already-loaded dotted key, a field marked `not_a_key` is left to the caller.
- `read_tree(path, root)` / `expand(data, source, root, chain)`: a file's mapping with its `extends: PATH` applied
  (the base's keys overlaid, a mapping merged key by key, anything else replaced) and every relative path field
  made absolute from the folder of the file that names it.
- `as_dict(obj)`: the mapping `build` reads back.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import os
import types
import typing
from dataclasses import fields
from typing import Any

from firmware_py.schema import FieldError, describe, out_of_spec
from firmware_py.yaml_file import read_yaml_file

EXTENDS = "extends"


class ConfigError(ValueError):
    """A bad config: the message is the one line the user sees."""


def is_key(f: dataclasses.Field) -> bool:
    """A field read from the YAML (not copied from another section, not set by the loader's caller)."""
    return not f.metadata.get("copied_from") and not f.metadata.get("not_a_key")


def without_none(typ: Any) -> Any:
    """`X | None` → X; any other type unchanged."""
    if typing.get_origin(typ) in (typing.Union, types.UnionType):
        return next(a for a in typing.get_args(typ) if a is not type(None))
    return typ


class SchemaLoader:
    def __init__(self, source: str, require_files: bool = True, label: str | None = None) -> None:
        """`label`: how messages name the config (default `source`; a config over another names both)."""
        self.source = source
        self.label = label or source
        self.require_files = require_files
        self.loaded: dict[str, object] = {}  # dotted key → value, for the fields copied from another section

    def fail(self, key: str, expected: str, got: object) -> typing.NoReturn:
        raise ConfigError(f"{self.label}: {key}: expected {expected}, got {got!r}")

    def build(self, cls: type, data: object, prefix: str) -> Any:
        if not isinstance(data, dict):
            self.fail(prefix or "(top level)", f"a mapping of {cls.__name__}", data)
        hints = typing.get_type_hints(cls)
        own = [f for f in fields(cls) if is_key(f)]
        names = {f.name for f in own}
        unknown = sorted(set(data) - names, key=str)  # YAML keys may be numbers too
        if unknown:
            self.fail(f"{prefix}{unknown[0]}", f"one of the keys {', '.join(sorted(names))}", unknown[0])
        values = {f.name: self.loaded[f.metadata["copied_from"]]
                  for f in fields(cls) if f.metadata.get("copied_from")}
        for f in own:
            values[f.name] = self.field_value(f, hints[f.name], data, prefix)
            self.loaded[prefix + f.name] = values[f.name]
        try:
            return cls(**values)
        except FieldError as exc:  # a rule across fields of a domain dataclass (its __post_init__)
            self.fail(prefix + exc.name, exc.expected, exc.got)

    def field_value(self, f: dataclasses.Field, typ: Any, data: dict, prefix: str) -> Any:
        key = f"{prefix}{f.name}"
        if f.name in data:
            return self.value(typ, f.metadata, data[f.name], key)
        if not f.metadata.get("required"):
            optional = type(None) in typing.get_args(typ)
            if f.default is not dataclasses.MISSING and (f.default is not None or optional):
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
        raise ConfigError(f"{self.label}: {key}: missing (expected {describe(f.metadata, typ)})")

    def value(self, typ: Any, meta: typing.Mapping, raw: object, key: str) -> Any:
        origin = typing.get_origin(typ)
        if origin in (typing.Union, types.UnionType):
            return None if raw is None else self.value(without_none(typ), meta, raw, key)
        if dataclasses.is_dataclass(typ):
            return self.build(typ, raw, key + ".")  # type: ignore[arg-type]  # a dataclass type, not an instance
        if origin is list:
            (item,) = typing.get_args(typ)
            if not isinstance(raw, list):
                self.fail(key, "a list", raw)
            return [self.value(item, meta if not dataclasses.is_dataclass(item) else {}, v, f"{key}[{i}]")
                    for i, v in enumerate(raw)]
        return self.scalar(typ, meta or {}, raw, key)

    def scalar(self, typ: type, meta: typing.Mapping, raw: object, key: str) -> object:
        val: object
        if typ is bool:
            if not isinstance(raw, bool):
                self.fail(key, "true or false", raw)
            return raw
        if typ in (int, float):
            val = self.number(typ, meta, raw, key)
        elif typ is str:
            if not isinstance(raw, (str, int)):
                self.fail(key, "a string", raw)
            val = str(raw)
        else:  # pragma: no cover - schema bug
            raise TypeError(typ)
        if out_of_spec(meta, val):
            self.fail(key, describe(meta, typ), raw)
        if meta.get("file") and val and self.require_files and not os.path.isfile(str(val)):  # made absolute before
            raise ConfigError(f"{self.label}: {key}: file not found: {val}")
        return val

    def number(self, typ: type, meta: typing.Mapping, raw: object, key: str) -> float:
        ok = isinstance(raw, (int, float)) and not isinstance(raw, bool) and (typ is float or isinstance(raw, int))
        if not ok:
            self.fail(key, describe(meta, typ), raw)
        try:
            val = typ(raw)
        except OverflowError:  # an integer too large for a float
            self.fail(key, describe(meta, typ), raw)
        if typ is float and not math.isfinite(val):  # .nan / .inf: no key of the schema means anything by them
            self.fail(key, "a finite " + describe(meta, typ), raw)
        return val


def read_tree(path: str, root: type, chain: tuple[str, ...] = ()) -> tuple[object, list[str]]:
    """The mapping the file `path` describes (see `expand`), and the files it came from, `path` first."""
    if not os.path.isfile(path):
        raise ConfigError(f"{path}: config file not found")
    data = read_yaml_file(path, lambda problem: ConfigError(f"{path}: {problem}"), "a YAML config")
    return expand(data, path, root, (*chain, os.path.abspath(path)))


def expand(data: object, source: str, root: type, chain: tuple[str, ...]) -> tuple[object, list[str]]:
    """`data` (from `source`, read for the dataclass `root`) with its paths resolved and its `extends` applied;
    and the files it came from. `chain`: the files already on the way here (a loop is an error)."""
    if not isinstance(data, dict):
        return data, [source]  # the loader says what was expected
    data = copy.deepcopy(data)
    folder = os.path.dirname(os.path.abspath(source))
    resolve_paths(data, root, folder)
    base = data.pop(EXTENDS, None)
    if base is None:
        return data, [source]
    if not isinstance(base, str) or not base:
        raise ConfigError(f"{source}: {EXTENDS}: expected the path of the config this one changes, got {base!r}")
    base_path = os.path.normpath(os.path.join(folder, base))
    if os.path.abspath(base_path) in chain:
        raise ConfigError(f"{source}: {EXTENDS}: {base_path} extends this file again (a loop)")
    if not os.path.isfile(base_path):
        raise ConfigError(f"{source}: {EXTENDS}: file not found: {base_path}")
    base_data, files = read_tree(base_path, root, chain)
    if not isinstance(base_data, dict):
        raise ConfigError(f"{base_path}: (top level): expected a mapping of {root.__name__}, got {base_data!r}")
    return overlay(base_data, data), [source, *files]


def overlay(base: dict, top: dict) -> dict:
    """`top` over `base`: mappings merged key by key; anything else in `top` replaces."""
    out = dict(base)
    for key, value in top.items():
        out[key] = overlay(base[key], value) if isinstance(value, dict) and isinstance(base.get(key), dict) else value
    return out


def resolve_paths(raw: object, cls: Any, folder: str) -> None:
    """In place: every relative path in `raw` (a YAML mapping for the dataclass `cls`) at a path field of the
    schema, made absolute from `folder`. Anything the schema does not expect is left to the loader to refuse."""
    if not isinstance(raw, dict) or not dataclasses.is_dataclass(cls):
        return
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        value = raw.get(f.name)
        typ = without_none(hints[f.name])
        if f.metadata.get("relpath") and isinstance(value, str) and value and not os.path.isabs(value):
            raw[f.name] = os.path.normpath(os.path.join(folder, value))
        elif typing.get_origin(typ) is list and isinstance(value, list):
            for item in value:
                resolve_paths(item, typing.get_args(typ)[0], folder)
        else:
            resolve_paths(value, typ, folder)


def as_dict(obj: object) -> Any:
    """The YAML mapping of a loaded dataclass (its keys only: copied and caller-set fields are left out)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: as_dict(getattr(obj, f.name)) for f in fields(obj) if is_key(f)}
    if isinstance(obj, list):
        return [as_dict(v) for v in obj]
    return obj
