"""JSON documents as the bench writes them: finite numbers or null, and files written whole."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

__all__ = ["clean", "dumps", "write_text_atomic"]


def clean(obj):
    """JSON-safe: NaN/inf -> null, numpy scalars and arrays -> Python."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):
        obj = obj.tolist()
        if isinstance(obj, list):
            return clean(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(doc) -> str:
    """The document as indented JSON text with a final newline."""
    return json.dumps(clean(doc), indent=2, sort_keys=False) + "\n"


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a ``.part`` file renamed into place (raises OSError)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path
