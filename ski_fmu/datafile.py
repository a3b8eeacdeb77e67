"""Shipped-or-path JSON data files (skis, sledges, runs): one reader, one set of error messages."""
from __future__ import annotations

import json
from importlib import resources
from pathlib import Path


def shipped_names(folder: str) -> list[str]:
    """Names of the JSON files shipped in ``ski_fmu/data/<folder>``."""
    root = resources.files("ski_fmu.data") / folder
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".json"))


def read_data_json(kind: str, folder: str, name_or_path, error: type[ValueError]):
    """Parse a shipped file by name (``ski_fmu/data/<folder>/<name>.json``) or a JSON file by
    path. Returns (parsed object, ``where`` text for messages, path or None if shipped); raises
    ``error`` with one clear line for an unknown name, an unreadable file or invalid JSON."""
    text = str(name_or_path)
    shipped = resources.files("ski_fmu.data") / folder / f"{text}.json"
    if "/" not in text and "\\" not in text and not text.endswith(".json") and shipped.is_file():
        return json.loads(shipped.read_text()), f"{kind} '{text}'", None
    path = Path(text)
    if not path.is_file():
        raise error(f"unknown {kind} '{text}': not a shipped {kind} ({', '.join(shipped_names(folder))}) "
                    f"and no such file")
    try:
        return json.loads(path.read_text()), str(path), path
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: cannot read {kind} file ({exc})") from None
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
