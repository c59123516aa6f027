"""Shipped data files (robot presets, arenas) or a JSON file a user wrote, read one way."""

from __future__ import annotations

import json
from collections.abc import Sequence
from importlib import resources
from pathlib import Path


def read_named_json(name_or_path: str | Path, *, package: str, folder: str,
                    shipped: Sequence[str], what: str,
                    error: type[ValueError]) -> tuple[object, str]:
    """(parsed JSON, where it came from) for a shipped `name` or a file path.

    Every failure is `error` with a message naming the file or the name: unknown name,
    unreadable file, invalid JSON.
    """
    path = Path(name_or_path)
    if str(name_or_path) in shipped:
        text = resources.files(package).joinpath(f"{folder}/{name_or_path}.json").read_text()
        source = f"{what} {name_or_path!r}"
    elif path.suffix == ".json" or path.exists():
        try:
            text = path.read_text()
        except OSError as exc:
            raise error(f"cannot read {what} file {path}: {exc}") from None
        source = str(path)
    else:
        raise error(f"unknown {what} {name_or_path!r}; shipped: {', '.join(shipped)}, "
                    "or a path to a JSON file")
    try:
        return json.loads(text), source
    except json.JSONDecodeError as exc:
        raise error(f"{source}: not valid JSON: {exc}") from None
