"""The JSON Schema of ``summary.json``, made from the typed results (:mod:`pipeline.summary`).

:func:`summary_schema` walks :class:`~pipeline.summary.TrialSummary` as
:func:`~pipeline.summary.to_json` writes it: each block an object with exactly its keys, each
:class:`~pipeline.summary.Estimate` two numbers (the value's key and its sd's, named after its
unit), optional blocks ``null``. The package ships it as ``pipeline/data/summary.schema.json``
(``python -m pipeline.schema`` prints it; a test checks the two agree and validates written
summaries against it).
"""

from __future__ import annotations

import dataclasses
import json
import types
import typing
from importlib import resources
from typing import Any

from . import summary as sm

__all__ = ["summary_schema", "flight_schema", "shipped_schema", "SCHEMA_FILE",
           "FLIGHT_SCHEMA_FILE"]

SCHEMA_FILE = "summary.schema.json"
FLIGHT_SCHEMA_FILE = "flight.schema.json"
UNIT_WORDS = {"": "a ratio", "s": "seconds", "deg": "degrees", "mps": "m/s", "mps2": "m/s²",
              "m": "metres", "J": "joules", "Nm_per_rad": "N m/rad", "Nms_per_rad": "N m s/rad",
              "rad": "radians", "N_per_m": "N/m", "Ns_per_m": "N s/m"}


def summary_schema() -> dict:
    """The schema of a ``summary.json`` (JSON Schema, draft 2020-12)."""
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "summary.json: one trial's take-off, as analyse writes it",
            **_object(sm.TrialSummary), "allOf": _kind_rules()}


KIND_FIELDS = {"rhomboid": ("charged_knee_angle", "knee_angle"),
               "prismatic": ("charged_spring_length", "spring_length"),
               "baton": ("charged_rod_angle", "rod_angle")}
"""Each robot kind's own estimates: at the top level, and in ``takeoff`` (their keys are
required of a summary of that kind, ``robot.kind``)."""


def _kind_rules() -> list[dict]:
    """For each kind (:data:`KIND_FIELDS`), the keys its summaries must have."""
    def keys(cls, name: str) -> list[str]:
        f = next(f for f in dataclasses.fields(cls) if f.name == name)
        return list(sm._keys(f))

    rules = []
    for kind, (top, takeoff) in KIND_FIELDS.items():
        rules.append({
            "if": {"properties": {"robot": {"properties": {"kind": {"const": kind}}}}},
            "then": {"required": keys(sm.TrialSummary, top),
                     "properties": {"takeoff": {"anyOf": [
                         NULL, {"required": keys(sm.Takeoff, takeoff)}]}}}})
    return rules


def flight_schema() -> dict:
    """The schema of a flight clip's ``summary.json`` (``analyse flight``)."""
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "summary.json: one flight clip's flight, as analyse flight writes it",
            **_object(sm.FlightClipSummary)}


def shipped_schema(name: str = SCHEMA_FILE) -> dict:
    """The schema as shipped in the package (``pipeline/data/summary.schema.json``, or
    :data:`FLIGHT_SCHEMA_FILE`)."""
    return json.loads((resources.files("pipeline") / "data" / name).read_text("utf-8"))


NULL = {"type": "null"}


def _nullable(schema: dict) -> dict:
    return {"anyOf": [schema, NULL]}


def _number(nullable: bool, description: str) -> dict:
    kind: Any = ["number", "null"] if nullable else "number"
    return {"type": kind, "description": description}


def _optional(kind) -> tuple[Any, bool]:
    """``kind`` without ``None``, and whether it allowed ``None``."""
    args = typing.get_args(kind)
    if typing.get_origin(kind) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True
    return kind, False


def _type(kind) -> dict:
    kind, nullable = _optional(kind)
    origin, args = typing.get_origin(kind), typing.get_args(kind)
    if dataclasses.is_dataclass(kind):
        schema = _object(kind)
    elif kind is bool:
        schema = {"type": "boolean"}
    elif kind is int:
        schema = {"type": "integer"}
    elif kind is float:                         # null: not measured (NaN inside)
        schema = {"type": ["number", "null"]}
    elif kind is str:
        schema = {"type": "string"}
    elif kind is list or origin is list:
        schema = {"type": "array", **({"items": _type(args[0])} if args else {})}
    elif kind is dict or origin is dict:
        schema = {"type": "object",
                  **({"additionalProperties": _type(args[1])} if len(args) == 2 else {})}
    else:
        schema = {}
    return _nullable(schema) if nullable else schema


def _object(cls, *, own: bool = True) -> dict:
    """The schema of a block written by :func:`~pipeline.summary.to_json` (``own``: by the
    block's own ``json()`` where it has one: :data:`CUSTOM`)."""
    if own and cls in CUSTOM:
        return CUSTOM[cls]()
    hints = typing.get_type_hints(cls)
    properties: dict[str, dict] = {}
    required: list[str] = []
    for f in dataclasses.fields(cls):
        if "unit" in f.metadata:
            value_key, sd_key = sm._keys(f)
            words = UNIT_WORDS.get(f.metadata["unit"], f.metadata["unit"])
            # (a value not measured is null: a cross-check that found nothing)
            properties[value_key] = _number(True, f"{f.name.replace('_', ' ')}, {words}")
            properties[sd_key] = _number(True, f"its standard deviation, {words}")
            if not f.metadata.get("omit_if_none"):      # else only some robot kinds have it
                required += [value_key, sd_key]
            continue
        properties[f.name] = _type(hints[f.name])
        if not f.metadata.get("omit_if_none"):
            required.append(f.name)
    return {"type": "object", "properties": properties, "required": required,
            "additionalProperties": False}


def _nominal_model() -> dict:
    """:class:`~pipeline.summary.NominalModel`: without a take-off of the spec's model only
    its four headline keys (``null``) and the reason."""
    schema = _object(sm.NominalModel, own=False)
    schema["required"] = ["takeoff_knee_angle_deg", "com_vertical_velocity_mps", "efficiency",
                          "energy_fractions"]
    return schema


def _budget_line() -> dict:
    """:class:`~pipeline.summary.BudgetLine`: nominal, measured, and each part with its sd."""
    from .budget import FACTORS

    parts = (*FACTORS, "residual")
    properties = {"nominal": {"type": "number"}, "measured": {"type": "number"}}
    for part in parts:
        properties[part] = {"type": "number", "description": f"the {part}'s part"}
        properties[f"{part}_sd"] = {"type": "number", "description": "its sd"}
    return {"type": "object", "properties": properties, "required": list(properties),
            "additionalProperties": False}


def _loss_budget() -> dict:
    """:class:`~pipeline.summary.LossBudget`: a line per budgeted value, and whether the
    spec gave the nominal charge."""
    from .budget import BUDGET_QUANTITIES

    strokes = ("takeoff_spring_length_m", "takeoff_rod_angle_deg")   # the other kinds'
    properties = {q: _budget_line() for q in (*BUDGET_QUANTITIES, *strokes)}
    properties["nominal_charge_given"] = {"type": "boolean"}
    required = [q for q in properties if q not in (*strokes, BUDGET_QUANTITIES[2])]
    return {"type": "object", "properties": properties, "required": required,
            "additionalProperties": False}


CUSTOM = {sm.NominalModel: _nominal_model, sm.BudgetLine: _budget_line,
          sm.LossBudget: _loss_budget}
"""Blocks written by their own ``json()``, with their own schemas."""


if __name__ == "__main__":       # python -m pipeline.schema [flight]
    import sys

    made = flight_schema() if sys.argv[1:] == ["flight"] else summary_schema()
    print(json.dumps(made, indent=2))
