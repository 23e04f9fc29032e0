"""Every relative link in README.md, CHANGELOG.md and docs/ resolves to a file in the repository.

A newcomer follows the links of the README into docs/ and from there to images,
results and source files; a link to a file that is not in the repository (or
that moved) is a dead end.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
"""Markdown links and images: [text](target) and ![alt](target "title")."""


def documents() -> list[Path]:
    return [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]


def relative_links(text: str) -> list[str]:
    """Link targets that are paths in the repository (no URL, no pure anchor), anchors cut."""
    found = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        found.append(target.split("#", 1)[0])
    return found


def test_the_link_finder_sees_links_and_images_and_skips_urls():
    text = "see [a](docs/a.md#part), ![b](img/b.png \"B\"), [c](https://example.org) and [d](#top)"
    assert relative_links(text) == ["docs/a.md", "img/b.png"]


def test_every_relative_link_resolves_to_a_file_in_the_repository():
    dead = []
    for doc in documents():
        assert doc.is_file(), f"{doc.relative_to(ROOT)} is missing"
        for target in relative_links(doc.read_text()):
            path = (doc.parent / target).resolve()
            if not path.exists() or ROOT not in path.parents:
                dead.append(f"{doc.relative_to(ROOT)} -> {target}")
    assert not dead, "dead links:\n" + "\n".join(dead)


OUTSIDE_DESIGN = "DESIGN" + ".md"
"""The design document the project was first built from, which is not in the repository."""
DOCS_MENTION = re.compile(r"\bdocs/[\w./-]+\.(?:md|png|gif|mp4)")


def code_files() -> list[Path]:
    return sorted(p for top in ("src", "tests", "bench") for p in (ROOT / top).rglob("*")
                  if p.suffix in (".py", ".yaml", ".xml", ".cfg") and p.is_file() and p != Path(__file__).resolve())


def test_nothing_points_outside_the_repository_for_its_design():
    for path in documents() + code_files():
        assert OUTSIDE_DESIGN not in path.read_text(), f"{path.relative_to(ROOT)} refers to a file outside it"


def test_every_docs_page_the_code_names_exists():
    missing = [f"{path.relative_to(ROOT)} -> {name}" for path in code_files()
               for name in DOCS_MENTION.findall(path.read_text()) if not (ROOT / name).exists()]
    assert not missing, "code names docs that do not exist:\n" + "\n".join(missing)
