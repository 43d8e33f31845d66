"""YAML configuration files whose errors name the file, line, column and field.

``load_yaml`` keeps, beside the data, where every key and item was written; ``Positions`` maps a
pydantic error location (``("plugins", 0, "params", "rate_hz")``) back to that place, across
several files (launch includes). ``load_model`` does both for a file that is one pydantic model
(a world file, say).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

Loc = tuple  # a path into the document: ("plugins", 0, "params", "rate_hz")
M = TypeVar("M", bound=BaseModel)


class ConfigError(ValueError):
    """A configuration file that cannot be used; one ``file:line:col: field: reason`` per problem."""


def load_yaml(path: Path, what: str = "config") -> tuple[dict, dict[Loc, tuple[int, int]]]:
    """The document (a mapping) and the (line, column) of every key and item in it."""
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(f"{path}: cannot read {what} file: {e.strerror}") from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
        raise ConfigError(f"{where}: YAML syntax error: {e.problem or e.context}") from None
    locs: dict[Loc, tuple[int, int]] = {}
    constructor = yaml.SafeLoader("")

    def build(node: yaml.Node, loc: Loc) -> Any:
        locs.setdefault(loc, (node.start_mark.line + 1, node.start_mark.column + 1))
        if isinstance(node, yaml.MappingNode):
            out: dict[Any, Any] = {}
            for key_node, value_node in node.value:
                key = constructor.construct_object(key_node)
                if key in out:
                    raise ConfigError(f"{path}:{key_node.start_mark.line + 1}:{key_node.start_mark.column + 1}: "
                                      f"{format_loc(loc + (key,))}: duplicate key")
                # A field's position is its key's: that is where a misspelt or bad field is.
                locs[loc + (key,)] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
                out[key] = build(value_node, loc + (key,))
            return out
        if isinstance(node, yaml.SequenceNode):
            return [build(item, loc + (i,)) for i, item in enumerate(node.value)]
        return constructor.construct_object(node)

    data = build(root, ()) if root is not None else {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}:1:1: a {what} file is a mapping of field names to values")
    return data, locs


def format_loc(loc: Loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(file)"


class Positions:
    """Maps document paths back to file positions, across several files."""

    def __init__(self) -> None:
        self.entries: dict[Loc, tuple[Path, int, int]] = {}

    def add(self, path: Path, locs: dict[Loc, tuple[int, int]], remap=lambda loc: loc) -> None:
        for loc, (line, col) in locs.items():
            new = remap(loc)
            if new is not None:
                self.entries[new] = (path, line, col)

    def error(self, loc: Loc, msg: str) -> str:
        for n in range(len(loc), -1, -1):
            if loc[:n] in self.entries:
                path, line, col = self.entries[loc[:n]]
                return f"{path}:{line}:{col}: {format_loc(loc)}: {msg}"
        return f"{format_loc(loc)}: {msg}"

    def errors(self, e: ValidationError) -> str:
        return "\n".join(self.error(tuple(err["loc"]), err["msg"]) for err in e.errors())


def load_model(path: str | Path, model: type[M], what: str = "config") -> M:
    """Read a YAML file that is one pydantic model; errors name file, line and field."""
    path = Path(path)
    data, locs = load_yaml(path, what)
    positions = Positions()
    positions.add(path, locs)
    try:
        return model.model_validate(data)
    except ValidationError as e:
        raise ConfigError(positions.errors(e)) from None
