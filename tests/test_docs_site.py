"""The documentation site's sources, without MkDocs: every docs/*.md page is in mkdocs.yml's nav or
declared out of it, every nav entry is a page, every picture a page shows exists and is small, and
every README section a page pulls in exists. CI builds the site itself (.ci/run, mkdocs --strict)."""

from __future__ import annotations

import fnmatch
import importlib.util
import re
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
IMAGE = re.compile(r"!\[[^\]]*\]\(\s*(?:<([^>]+)>|([^)\s]+))(?:\s+\"[^\"]*\")?\s*\)|<img\b[^>]*\bsrc=\"([^\"]+)\"")


def _config() -> dict:
    return yaml.safe_load((ROOT / "mkdocs.yml").read_text())


def _nav_pages(entries) -> list[str]:
    pages = []
    for entry in entries:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        pages.extend(_nav_pages(value) if isinstance(value, list) else [value])
    return pages


def _excluded(name: str, config: dict) -> bool:
    patterns = [line.strip().lstrip("/") for key in ("not_in_nav", "exclude_docs")
                for line in (config.get(key) or "").splitlines() if line.strip() and not line.startswith("#")]
    return any(fnmatch.fnmatch(name, pattern) or name.startswith(pattern) for pattern in patterns)


def _images(markdown: str) -> list[str]:
    return ["".join(groups) for groups in IMAGE.findall(markdown)]


def test_the_image_pattern_finds_markdown_and_html_images():
    page = '![a](assets/a.png){ width="3" } text ![b](<assets/b c.png> "t") <img alt="c" src="assets/c.png">'
    assert _images(page) == ["assets/a.png", "assets/b c.png", "assets/c.png"]


def test_every_page_is_in_the_nav_or_declared_out_of_it_and_every_nav_entry_is_a_page():
    config = _config()
    nav = _nav_pages(config["nav"])
    assert len(nav) == len(set(nav)), "a page is in the nav twice"
    pages = sorted(p.name for p in DOCS.glob("*.md"))
    missing = [p for p in pages if p not in nav and not _excluded(p, config)]
    assert missing == [], f"docs pages neither in mkdocs.yml's nav nor under not_in_nav: {missing}"
    assert [p for p in nav if not (DOCS / p).is_file()] == []
    assert config["docs_dir"] == "docs" and config["strict"] is True


def test_the_exclusions_are_read_as_mkdocs_reads_them():
    config = {"not_in_nav": "drafts.md\n/old/*.md\n", "exclude_docs": "hooks/\n"}
    assert _excluded("drafts.md", config) and _excluded("old/a.md", config) and _excluded("hooks/x.py", config)
    assert not _excluded("index.md", config)


@pytest.mark.parametrize("page", sorted(p.name for p in DOCS.glob("*.md")))
def test_every_picture_a_page_shows_exists_under_docs_and_is_small(page):
    for src in _images((DOCS / page).read_text()):
        assert "://" not in src, f"{page}: {src}: pictures are copied into docs/assets/, not linked"
        path = (DOCS / page).parent / src
        assert path.resolve().is_relative_to(DOCS.resolve()), f"{page}: {src} lies outside docs/"
        assert path.is_file(), f"{page}: {src} does not exist"
        assert path.stat().st_size < 400_000, f"{page}: {src} is {path.stat().st_size} bytes (downscale it)"


def test_every_picture_in_docs_assets_is_shown_by_a_page():
    shown = {((DOCS / p.name).parent / src).resolve() for p in DOCS.glob("*.md") for src in _images(p.read_text())}
    assert sorted(p.name for p in (DOCS / "assets").iterdir() if p.resolve() not in shown) == []


def _hook():
    spec = importlib.util.spec_from_file_location("readme_sections", DOCS / "hooks" / "readme_sections.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_readme_section_a_page_pulls_in_exists():
    hook = _hook()
    asked = [m.group(1) for p in DOCS.glob("*.md") for m in hook.MARKER.finditer(p.read_text())]
    assert asked, "no page pulls in a README section (the hook is then unused)"
    for heading in asked:
        assert hook.readme_section(heading).strip()
    assert _config()["hooks"] == ["docs/hooks/readme_sections.py"]


def test_the_readme_hook_takes_one_section_and_refuses_a_missing_one():
    hook = _hook()
    readme = "# t\n\n## A\none\n\n### A.1\ntwo\n\n## B\nthree\n\n## C D\n| `a [b\\|c]` | d \\| e |\n"
    assert hook.readme_section("A", readme) == "one\n\n### A.1\ntwo\n"
    assert hook.readme_section("C D", readme) == "| `a [b|c]` | d \\| e |\n"     # GitHub's escape, in code only
    assert hook.readme_section("B", readme) == "three\n"
    assert hook.MARKER.sub(lambda m: hook.readme_section(m.group(1), readme), "x\n<!-- readme: B -->\ny") == \
        "x\nthree\n\ny"
    with pytest.raises(ValueError, match="no section '## E'"):
        hook.readme_section("E", readme)
