"""JSON schemas of the channels twin records, shipped as package data.

``schemas/foxglove.*.json`` are Foxglove's official schemas (see ``schemas/SOURCE.md``);
``schemas/twin.*.json`` are twin's own. Messages are plain dicts of floats, ints, strings,
bools and lists. The recorder writes NaN and infinities as ``null`` (JSON has no NaN), so a
message holding such a value no longer validates against its schema, which says "number".
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from importlib import resources
from typing import Any

from twin.record.errors import UnknownSchema

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"

# Default schema of each topic twin writes; `Recorder.write` uses it for topics not
# registered explicitly.
TOPIC_SCHEMAS: Mapping[str, str] = {
    "/twin/activation": "twin.Activation",
    "/twin/segments": "twin.Segments",
    "/twin/centerline": "twin.Centerline",
    "/model/centerline": "twin.Centerline",
    "/statics/centerline": "twin.Centerline",
    "/twin/contacts": "twin.Contacts",
    "/twin/settle": "twin.Settle",
    "/twin/state": "twin.State",
    "/twin/scene": "foxglove.SceneUpdate",
    "/tf": "foxglove.FrameTransforms",
    "/log": "foxglove.Log",
    "/measured/sample": "twin.MeasuredSample",
    "/measured/scene": "foxglove.SceneUpdate",
}


def _schema_dir() -> Any:
    return resources.files("twin.record").joinpath("schemas")


@functools.cache
def schema_names() -> tuple[str, ...]:
    """Names of all shipped schemas, e.g. ``"foxglove.Log"``, sorted."""
    names = (p.name[: -len(".json")] for p in _schema_dir().iterdir() if p.name.endswith(".json"))
    return tuple(sorted(names))


@functools.cache
def _schema_text(name: str) -> str:
    if name not in schema_names():
        raise UnknownSchema(f"no schema named {name!r}; known: {', '.join(schema_names())}")
    return _schema_dir().joinpath(f"{name}.json").read_text(encoding="utf-8")


def load_schema(name: str) -> dict[str, Any]:
    """The schema called `name` as a fresh dict (callers may mutate it)."""
    return json.loads(_schema_text(name))


@functools.cache
def schema_data(name: str) -> bytes:
    """The bytes stored in an MCAP Schema record: compact JSON, key order as in the file."""
    return json.dumps(load_schema(name), separators=(",", ":"), ensure_ascii=False).encode()


def schema_for_topic(topic: str) -> str:
    """Default schema name of a twin topic."""
    try:
        return TOPIC_SCHEMAS[topic]
    except KeyError:
        raise UnknownSchema(
            f"topic {topic!r} has no default schema; register it with Recorder.channel(topic, "
            f"schema_name) (default topics: {', '.join(sorted(TOPIC_SCHEMAS))})"
        ) from None


def validate(message: Any, schema: str | Mapping[str, Any]) -> None:
    """Raise `jsonschema.ValidationError` unless `message` matches `schema` (name or dict).

    Needs the optional ``jsonschema`` package (a test dependency, not a runtime one).
    """
    import jsonschema

    schema_dict = load_schema(schema) if isinstance(schema, str) else schema
    jsonschema.Draft202012Validator(schema_dict).validate(message)


_FOXGLOVE_TYPES = frozenset({"boolean", "string", "number", "integer", "object", "array"})


def foxglove_problems(schema: Mapping[str, Any], path: str = "") -> list[str]:
    """Constructs Foxglove's jsonschema parser rejects, as readable strings.

    Foxglove turns a jsonschema into message definitions and refuses the whole channel if a
    field has a union type (``["number", "null"]``), an array of arrays, no ``type``, or an
    object without ``properties``; enums must be ``oneOf`` numeric ``const`` values.
    """
    where = path or "<root>"
    if schema.get("type") != "object" or not isinstance(schema.get("properties"), Mapping):
        return [f"{where}: expected an object with properties"]
    problems: list[str] = []
    for field, sub in schema["properties"].items():
        here = f"{path}.{field}" if path else field
        if "oneOf" in sub:
            if not all(isinstance(alt.get("const"), int | float) for alt in sub["oneOf"]):
                problems.append(f"{here}: oneOf alternatives must be numeric consts")
            continue
        kind = sub.get("type")
        if not isinstance(kind, str) or kind not in _FOXGLOVE_TYPES:
            problems.append(f"{here}: unsupported type {kind!r}")
        elif kind == "string" and sub.get("contentEncoding") not in (None, "base64"):
            problems.append(f"{here}: unsupported contentEncoding {sub['contentEncoding']!r}")
        elif kind == "object":
            problems += foxglove_problems(sub, here)
        elif kind == "array":
            item_kind = sub.get("items", {}).get("type")
            if item_kind == "object":
                problems += foxglove_problems(sub["items"], here + "[]")
            elif item_kind not in ("boolean", "string", "number", "integer"):
                problems.append(f"{here}[]: unsupported array item type {item_kind!r}")
    return problems
