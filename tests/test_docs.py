"""The user documentation stays true: the generated config page, the README's size, every link."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cell import config_docs

ROOT = Path(__file__).resolve().parents[1]
DOC_FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

# [text](target) and ![alt](target); a target ends at whitespace or ")" (an optional "title" follows)
LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
EXTERNAL = re.compile(r"^[a-zA-Z][a-zA-Z0-9+.-]*:|^//")


def _links(path: Path) -> list[str]:
    text = path.read_text()
    text = re.sub(r"```.*?```", "", text, flags=re.DOTALL)  # code blocks hold no links
    return LINK.findall(text)


def test_configuration_page_matches_init_config():
    committed = (ROOT / "docs" / "configuration.md").read_text()
    assert committed == config_docs.render(), (
        "docs/configuration.md is out of date: run `python -m cell.config_docs > docs/configuration.md`"
    )


def test_every_config_key_has_a_meaning():
    undescribed = [
        f"{section}.{key}"
        for section, keys in config_docs.sections(config_docs.init_config_toml())
        for key, _ in keys
        if key not in config_docs.MEANINGS.get(section, {})
    ]
    assert not undescribed, f"add a meaning to cell/config_docs.py MEANINGS for: {', '.join(undescribed)}"


def test_readme_is_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines; keep it to 150 and move detail into docs/"


def test_doc_files_exist():
    for name in ("getting-started", "architecture", "configuration", "simulation", "benchmarks", "real-cell"):
        assert (ROOT / "docs" / f"{name}.md").is_file(), name


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_stay_inside_the_repository_and_resolve(path: Path):
    links = _links(path)
    for target in links:
        assert not EXTERNAL.match(target), f"{path.name}: link points outside the repository: {target}"
        file_part = target.split("#", 1)[0]
        if not file_part:  # an anchor on the same page
            continue
        resolved = (path.parent / file_part).resolve()
        assert resolved.is_relative_to(ROOT), f"{path.name}: link leaves the repository: {target}"
        assert resolved.exists(), f"{path.name}: link to a missing file: {target}"


def test_link_pattern_finds_links():
    sample = 'see [a](docs/a.md), ![pic](images/p.png) and [b](b.md#part "title")'
    assert re.findall(LINK, sample) == ["docs/a.md", "images/p.png", "b.md#part"]


@pytest.mark.parametrize("path", DOC_FILES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_addresses_outside_the_repository(path: Path):
    text = path.read_text()
    for outside in ("http://", "https://", "../shared", "/work/"):
        assert outside not in text, f"{path.name} points outside the repository: {outside}"
