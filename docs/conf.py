"""Sphinx configuration of the loes-bench documentation (MyST guides, numpydoc API reference).

Built by the test suite with warnings as errors (``tests/test_docs.py``)::

    .venv/bin/python -m sphinx -W -b html docs /tmp/loes-bench-docs

Every ``docs/*.md`` is picked up by the index's glob, so a guide dropped there needs no edit
here. The configuration tolerates what a plain Markdown page holds: one ``#`` title, ``##``
sections, tables, code blocks, and links to files of the repository outside ``docs/``.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

project = "loes-bench"
author = "loes-bench contributors"
copyright = "loes-bench contributors"  # noqa: A001 (Sphinx's name)

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "numpydoc",
]
# .rst for numpydoc's autosummary; the pages themselves are Markdown
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = ["_build", "README.md"]

# MyST: tables and code blocks as CommonMark + GFM tables; anchors for `#section` links
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3
# A page may link a report or a source file of the repository (outside docs/), start a section
# below its title at ###, or name a code block's language Pygments does not know: none of that
# breaks the page, so none of it fails the build.
# A plot of a report may be linked before its study is regenerated.
suppress_warnings = ["myst.xref_missing", "myst.header", "misc.highlighting_failure",
                    "image.not_readable"]

# API reference: numpydoc docstrings, members in source order, no per-class member tables
autodoc_member_order = "bysource"
autodoc_default_options = {"members": True}
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

html_theme = "alabaster"
html_title = "loes-bench"
html_static_path: list[str] = []
