"""Access to the declared file formats in ``data_schema/`` (the single source of truth).

The JSON files live in the repository's ``data_schema/`` folder and are installed as
``spermtrack/data_schema`` inside the wheel; this module finds them in either place.
"""
from __future__ import annotations

import json
from functools import cache
from importlib import resources
from pathlib import Path


def schema_dir() -> Path:
    """Folder holding the schema JSON files (installed package data, or the source checkout)."""
    installed = resources.files("spermtrack") / "data_schema"
    if installed.is_dir():
        return Path(str(installed))
    source = Path(__file__).resolve().parents[1] / "data_schema"
    if source.is_dir():
        return source
    raise FileNotFoundError("spermtrack data_schema/ not found (broken installation?)")


@cache
def load_schema(name: str) -> dict:
    """Load ``data_schema/<name>.schema.json`` (e.g. ``"tracks"``, ``"meta"``)."""
    with open(schema_dir() / f"{name}.schema.json", encoding="utf-8") as fh:
        return json.load(fh)


def track_fields() -> list[dict]:
    """Field descriptors of the canonical track table."""
    return load_schema("tracks")["fields"]


def track_columns() -> list[str]:
    """Canonical column names in schema order."""
    return [f["name"] for f in track_fields()]


def required_columns() -> list[str]:
    return [f["name"] for f in track_fields() if f.get("constraints", {}).get("required")]


def column_groups() -> dict[str, list[str]]:
    return {k: v for k, v in load_schema("tracks")["groups"].items() if not k.startswith("$")}


def tolerances() -> dict[str, float]:
    return {k: v for k, v in load_schema("tracks")["tolerances"].items() if not k.startswith("$")}


def validate_meta(meta: dict) -> list[str]:
    """Validate a sidecar dict against ``meta.schema.json``; returns error messages (empty if valid)."""
    import jsonschema

    validator = jsonschema.Draft202012Validator(load_schema("meta"))
    return [f"{'/'.join(map(str, e.absolute_path)) or '<root>'}: {e.message}" for e in validator.iter_errors(meta)]
