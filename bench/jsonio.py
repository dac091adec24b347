"""JSON documents as the bench writes them: finite numbers or null, and files written whole."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

__all__ = ["clean", "dumps", "write_json", "write_text_atomic"]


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


def dumps(doc, indent: int | None = 2) -> str:
    """The document as strict JSON text (RFC 8259: no NaN or Infinity tokens) with a final
    newline. A number that is not finite is written ``null``: where a statistic is undefined,
    the document says why beside it (a ``reason``), the writer only keeps the file valid."""
    return json.dumps(clean(doc), indent=indent, sort_keys=False, allow_nan=False) + "\n"


def write_json(path, doc) -> Path:
    """Write ``doc`` to ``path`` as strict JSON (:func:`dumps`), atomically."""
    return write_text_atomic(path, dumps(doc))


def write_text_atomic(path, text: str) -> Path:
    """Write ``text`` to ``path`` through a ``.part`` file renamed into place (raises OSError)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path
