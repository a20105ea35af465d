"""Which schema each topic carries: written once, for the MCAP file and the live view alike (the live channels
reuse the MCAP channels' definitions, so a panel set up on a log works on the robot live and back)."""
from __future__ import annotations

import json

from .foxglove import FOXGLOVE_TOPICS
from .schemas import GENERIC_SCHEMA, TOPIC_SCHEMAS

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"


def channel_schema(topic: str) -> tuple[str, dict]:
    """(schema name, JSON schema) of a topic: the snake.* and foxglove.* topics their own, any other topic
    (/fault, /truth, /hil) a schema with no declared fields, named after the topic."""
    generic = (topic.strip("/").replace("/", ".") or "topic", GENERIC_SCHEMA)
    return TOPIC_SCHEMAS.get(topic) or FOXGLOVE_TOPICS.get(topic) or generic


def schema_bytes(schema: dict) -> bytes:
    return json.dumps(schema).encode()


def declared_topics() -> list[str]:
    """Topics whose schema is declared: registered up front, so a live client sees them before the first message."""
    return [*TOPIC_SCHEMAS, *FOXGLOVE_TOPICS]
