"""JSON Schemas of the message types, generated from the models into ``schemas/json/``.

``sojourn schemas export`` rewrites them; ``sojourn schemas check`` (and a test) fails when a
model changed and the files were not regenerated, so the published schemas never go stale.
"""

from __future__ import annotations

import json
from pathlib import Path

from sojourn.core.message import message_types


def schema_files() -> dict[str, str]:
    """File name -> text, for every registered sojourn/* type."""
    out = {}
    for name, cls in message_types().items():
        if not name.startswith("sojourn/"):
            continue  # third-party types publish their own
        schema = {"$id": name, **cls.model_json_schema(mode="validation")}
        out[name.replace("/", ".") + ".json"] = json.dumps(schema, indent=2, sort_keys=True) + "\n"
    return out


def export(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for fname, text in schema_files().items():
        path = folder / fname
        path.write_text(text)
        written.append(path)
    return written


def check(folder: Path) -> list[str]:
    """Problems found: files missing, stale or left over."""
    want = schema_files()
    problems = []
    for fname, text in want.items():
        path = folder / fname
        if not path.exists():
            problems.append(f"missing {path}")
        elif path.read_text() != text:
            problems.append(f"stale {path}")
    for path in sorted(folder.glob("*.json")):
        if path.name not in want:
            problems.append(f"left over {path}")
    if problems:
        problems.append("run `sojourn schemas export` to regenerate")
    return problems
