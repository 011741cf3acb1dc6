r"""MkDocs hook: a page line ``<!-- readme: HEADING -->`` becomes the README's section under
``## HEADING`` (to the next ``## ``), so the site shows the README's command and scene tables
without a second copy that could drift. Loaded by mkdocs.yml's ``hooks``; imports nothing of MkDocs,
so tests/test_docs_site.py checks every marker without it.

GitHub needs ``\|`` for a pipe inside a table cell's code span and shows ``|``; Python-Markdown
already keeps a code span's pipes in their cell and would show the backslash, so it is dropped there."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[2] / "README.md"
MARKER = re.compile(r"^<!-- readme: (.+?) -->$", re.MULTILINE)
CODE_SPAN = re.compile(r"`[^`\n]+`")


def readme_section(heading: str, readme: str | None = None) -> str:
    """The body of README.md's ``## heading`` section, without the heading line."""
    text = README.read_text() if readme is None else readme
    found = re.search(rf"^## {re.escape(heading)}\n(.*?)(?=^## |\Z)", text, re.MULTILINE | re.DOTALL)
    if found is None:
        raise ValueError(f"README.md has no section '## {heading}' (a page asks for it with <!-- readme: {heading} -->)")
    return CODE_SPAN.sub(lambda span: span.group(0).replace("\\|", "|"), found.group(1).strip()) + "\n"


def on_page_markdown(markdown: str, **_) -> str:
    return MARKER.sub(lambda match: readme_section(match.group(1)), markdown)
