"""The documentation stays a door for a newcomer: a short README, links that resolve, nothing that points
outside the repository, and figures legible at full size."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
README_MAX_BYTES = 15_360
FIGURE_MIN_WIDTH = 1200

#: the pages whose relative links must resolve
LINKED_PAGES = [README, *sorted(DOCS.glob("*.md"))]
#: every page of the documentation, for what it may not mention
ALL_PAGES = [README, *sorted(DOCS.rglob("*.md"))]

_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_MD_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_HTML_LINK = re.compile(r"""<(?:a|img)\b[^>]*?\b(?:href|src)\s*=\s*["']([^"']+)["']""", re.I)
_REF_DEF = re.compile(r"^\s{0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.M)
_EXTERNAL = re.compile(r"^(?:[a-z][a-z0-9+.-]*:|//)", re.I)  # http:, https:, mailto:, ...


def _prose(text: str) -> str:
    """The page without its code: a path in a code block is an example, not a link."""
    return _INLINE_CODE.sub("", _FENCE.sub("", text))


def relative_links(page: Path) -> list[str]:
    text = _prose(page.read_text(encoding="utf-8"))
    targets = [*_MD_LINK.findall(text), *_HTML_LINK.findall(text), *_REF_DEF.findall(text)]
    return [t for t in targets if not _EXTERNAL.match(t) and not t.startswith("#")]


def png_width(path: Path) -> int:
    """The width in the IHDR chunk, which a PNG must have first, right after its 8-byte signature."""
    with path.open("rb") as f:
        head = f.read(24)
    if len(head) < 24 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise ValueError(f"{path} is not a PNG")
    width, _height = struct.unpack(">II", head[16:24])
    return width


def test_readme_is_at_most_15_kib() -> None:
    size = README.stat().st_size
    assert size <= README_MAX_BYTES, (f"README.md is {size} bytes, over {README_MAX_BYTES}: move the detail "
                                      "into a page under docs/ and link it")


@pytest.mark.parametrize("page", LINKED_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_points_to_a_file_in_the_repository(page: Path) -> None:
    broken, outside = [], []
    for target in relative_links(page):
        path = target.split("#", 1)[0].split("?", 1)[0]
        resolved = (page.parent / path).resolve()
        if not resolved.is_relative_to(ROOT):
            outside.append(target)
        elif not resolved.exists():
            broken.append(target)
    assert not outside, f"{page.name} links outside the repository: {outside}"
    assert not broken, f"{page.name} links to files that do not exist: {broken}"


@pytest.mark.parametrize("page", ALL_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_page_points_outside_the_repository(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    found = [m.group(0) for pattern in (r"DESIGN\.md", r"\bissues?\s*#?\s*\d+", r"/work/\S*")
             for m in re.finditer(pattern, text, re.I)]
    assert not found, (f"{page.relative_to(ROOT)} points outside the repository: {found} (state the fact "
                       "here; cite the report by its title)")


def test_docs_figures_are_at_least_1200_px_wide() -> None:
    figures = sorted((DOCS / "figures").glob("*.png"))
    assert figures, "docs/figures holds no PNG"
    narrow = {f.name: w for f in figures if (w := png_width(f)) < FIGURE_MIN_WIDTH}
    assert not narrow, f"figures narrower than {FIGURE_MIN_WIDTH} px (regenerate with make figures): {narrow}"


def test_the_link_and_png_readers_work() -> None:
    """The checks above check something: the readers find what they are meant to find."""
    page = ROOT / "README.md"
    assert any(t.startswith("docs/") for t in relative_links(page))
    sample = "[a](x.md) ![b](y.png) <img src=\"z.png\"> `[c](not_a_link.md)` [d](https://e.org) [f](#g)"
    assert _MD_LINK.findall(_prose(sample)) + _HTML_LINK.findall(_prose(sample)) == \
        ["x.md", "y.png", "https://e.org", "#g", "z.png"]
