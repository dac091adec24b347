"""The example commands of the README and the documentation (``docs/``), as data for the tests.

An example is a ``$ `` line of a fenced ``console`` block (continued by a trailing backslash),
and the lines after it up to the next ``$ `` line or the block's end are its expected standard
output (none given: only its exit code is checked). Synopses with placeholders live in ``text``
blocks and are not examples.
"""

from __future__ import annotations

import re
import shlex
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FENCE = re.compile(r"^(```+|~~~+)\s*(\S*)")


@dataclass(frozen=True)
class Example:
    """One ``$ `` command of a console block: where it is, its words, its expected output."""

    path: Path
    line: int
    words: tuple[str, ...]
    output: tuple[str, ...]

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def doc_files() -> list[Path]:
    """The README and every Markdown page of the documentation."""
    return [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]


def fenced_blocks(path: Path) -> list[tuple[str, int, list[str]]]:
    """``(language, first line number, lines)`` of each fenced code block of ``path``."""
    blocks, lines = [], path.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i].strip())
        if m:
            fence, lang, start = m.group(1), m.group(2), i + 1
            i += 1
            body = []
            while i < len(lines) and not lines[i].strip().startswith(fence):
                body.append(lines[i])
                i += 1
            blocks.append((lang, start + 1, body))
        i += 1
    return blocks


def examples(path: Path) -> list[Example]:
    """Every console example of ``path``."""
    out = []
    for lang, first, body in fenced_blocks(path):
        if lang != "console":
            continue
        k = 0
        while k < len(body):
            if not body[k].startswith("$ "):
                raise ValueError(f"{path}:{first + k}: console block line without '$ '")
            line_no, text = first + k, body[k][2:]
            while text.endswith("\\"):
                k += 1
                text = text[:-1] + " " + body[k].strip()
            k += 1
            output = []
            while k < len(body) and not body[k].startswith("$ "):
                output.append(body[k].rstrip())
                k += 1
            out.append(Example(path, line_no, tuple(shlex.split(text)), tuple(output)))
    return out


def all_examples() -> list[Example]:
    return [ex for path in doc_files() for ex in examples(path)]
