"""A policy's model card in its ONNX file: read it, or store it (in the metadata, replacing an older one, and as JSON
beside the file). Apart from policies.export so that a tool that only reads or restamps cards (policies.report)
needs onnx, not torch."""
from __future__ import annotations

import json
import os

import onnx

from firmware_py import strict_json
from firmware_py.atomic_file import atomic_path, write_text_atomic
from firmware_py.controllers.policy_card import CARD_METADATA_KEY, card_json


def write_card(onnx_path: str, card: dict, model: onnx.ModelProto | None = None) -> None:
    """Store the card in the ONNX metadata (replacing an older one) and as JSON beside the file."""
    model = model or onnx.load(onnx_path)
    keep = [p for p in model.metadata_props if p.key != CARD_METADATA_KEY]
    del model.metadata_props[:]
    model.metadata_props.extend(keep)
    model.metadata_props.append(onnx.StringStringEntryProto(key=CARD_METADATA_KEY, value=strict_json.dumps(card, sort_keys=True)))
    with atomic_path(onnx_path, suffix=".onnx") as tmp:  # a daemon starting now reads the old model or the new
        onnx.save(model, tmp)
    write_text_atomic(os.path.splitext(onnx_path)[0] + ".json", card_json(card) + "\n")


def read_card(onnx_path: str) -> dict:
    model = onnx.load(onnx_path)
    for p in model.metadata_props:
        if p.key == CARD_METADATA_KEY:
            return json.loads(p.value)
    raise ValueError(f"{onnx_path}: no model card")
