"""Command-line style parameter overrides: ``rate_hz=5``, ``bus.listen=[tcp/0.0.0.0:7447]``.

Values are parsed as YAML scalars or flow collections, so numbers, booleans and lists come out
typed as they would from a launch file.
"""

from __future__ import annotations

from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, ValidationError


def parse_assignment(text: str) -> tuple[list[str], Any]:
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"expected KEY=VALUE, got {text!r}")
    try:
        parsed = yaml.safe_load(value) if value.strip() else ""
    except yaml.YAMLError:
        parsed = value  # not YAML: take the text as it is
    return key.strip().split("."), parsed


def apply_assignments(target: dict[str, Any], assignments: list[str]) -> dict[str, Any]:
    for text in assignments:
        path, value = parse_assignment(text)
        node = target
        for part in path[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"{text!r}: {part!r} is not a mapping")
        node[path[-1]] = value
    return target


def format_validation_error(e: ValidationError, where: str = "") -> str:
    lines = []
    for err in e.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(root)"
        got = f" (got {err['input']!r})" if err["type"] not in ("missing",) and not isinstance(err.get("input"), dict) else ""
        lines.append(f"{where}{loc}: {err['msg']}{got}")
    return "\n".join(lines)


def validate_params(model: type[BaseModel], values: dict[str, Any], where: str = "") -> BaseModel:
    """Validate; raise ValueError with one line per bad field."""
    try:
        return model.model_validate(values)
    except ValidationError as e:
        raise ValueError(format_validation_error(e, where)) from None


class Settings(BaseModel):
    """Base of nested settings models: an unknown key (a typo) is an error, as in Params."""

    model_config = ConfigDict(extra="forbid")
