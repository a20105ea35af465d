"""The model card: what a policy was trained with, stored in the ONNX metadata (key `model_card`) and as
JSON beside the file. The daemon refuses a policy whose card disagrees with its config."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from firmware_py import strict_json
from firmware_py.observation import LAYOUTS

CARD_FORMAT = "snake-policy-card/1"
CARD_METADATA_KEY = "model_card"
ACTION_KINDS = {"gait_offset": 1, "joint_angles": 8}


class CardMismatch(ValueError):
    """The card disagrees with the config: the message names the key and both values."""


@dataclass(frozen=True)
class Expectation:
    """What the config says a policy must have been trained with."""

    d_e_clip_m: float
    tick_hz: float
    policy_period_s: float
    gait: dict  # GaitParams fields
    los: dict | None = None  # LosParams fields (controller.los): a residual policy's LOS must be the config's


def check_card(card: dict, expected: Expectation, source: str) -> None:
    """Raise CardMismatch naming `source`, the key, the card's value and the config's value."""
    if card.get("format") != CARD_FORMAT:
        raise CardMismatch(f"{source}: model card format is {card.get('format')!r}, expected {CARD_FORMAT!r}")
    obs = card.get("observation", {})
    name = card_layout(card)
    if name not in LAYOUTS:
        raise CardMismatch(f"{source}: policy card observation.layout_name = {name!r}: this firmware builds "
                           f"only {sorted(LAYOUTS)}")
    pairs = [
        ("observation.size", obs.get("size"), LAYOUTS[name].size),
        ("observation.d_e_clip_m", card.get("observation", {}).get("d_e_clip_m"), expected.d_e_clip_m),
        ("rates.tick_hz", card.get("rates", {}).get("tick_hz"), expected.tick_hz),
        ("rates.policy_period_s", card.get("rates", {}).get("policy_period_s"), expected.policy_period_s),
    ]
    pairs += [(f"gait.{k}", card.get("gait", {}).get(k), v) for k, v in expected.gait.items()]
    for key, got, want in pairs:
        if got is None or abs(float(got) - float(want)) > 1e-9 * max(1.0, abs(float(want))):
            raise CardMismatch(f"{source}: policy card {key} = {got}, but the config has {want}")
    kind = card.get("action", {}).get("kind")
    if kind not in ACTION_KINDS:
        raise CardMismatch(f"{source}: policy card action.kind = {kind!r}, expected one of {sorted(ACTION_KINDS)}")
    if "residual" in card:
        _check_residual_los(card["residual"], expected, source)


def _check_residual_los(residual: dict, expected: Expectation, source: str) -> None:
    """A residual on LOS was trained on one LOS law: the daemon's own LineOfSight (controller.los) feeds its
    φ_LOS feature, so every setting must be the config's."""
    if expected.los is None:
        raise CardMismatch(f"{source}: policy card residual.los is set, but the config has no controller.los")
    card_los = residual.get("los") or {}
    for key, want in expected.los.items():
        got = card_los.get(key)
        if got is None or abs(float(got) - float(want)) > 1e-9 * max(1.0, abs(float(want))):
            raise CardMismatch(f"{source}: policy card residual.los.{key} = {got}, but the config has "
                               f"controller.los.{key} = {want}")


def card_layout(card: dict) -> str:
    """The observation layout a card names (cards from before layouts were named are the paper's)."""
    return card.get("observation", {}).get("layout_name", "paper")


def expectation_from(gait, tick_hz: float, policy_period_s: float, d_e_clip_m: float, los=None) -> Expectation:
    return Expectation(d_e_clip_m, tick_hz, policy_period_s, dataclasses.asdict(gait),
                       None if los is None else dataclasses.asdict(los))


def card_json(card: dict) -> str:
    return strict_json.dumps(card, indent=2, sort_keys=True)  # null, never NaN (issue 17)
