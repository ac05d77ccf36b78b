"""The figures quoted on the front pages (README.md, docs/index.rst) match the results pages they cite.

The rule
--------

*Passages.* A passage is a paragraph, a heading, a list item (with its continuation lines) or a table row (a row
of a Markdown table, or one ``* -`` row of an rst ``list-table``). Code is not prose: fenced Markdown blocks, rst
literal blocks (after ``::``) and the bodies of other rst directives (``code-block``, ``toctree``, ...) are skipped.

*Citations.* A passage cites a source when it names it:

- Markdown: a path ``docs/results/<page>.md`` (a link target or text, an ``#anchor`` allowed), or a recorded
  output under ``benchmarks/results/`` (a path with a file extension), resolved against the repository root;
- rst (and MyST): ``:doc:`results/<page>``` or ``:doc:`text <results/<page>>``` (``{doc}`` likewise), resolved
  against the rst file's folder, counting only targets under ``docs/results/``.

A figure is checked against the citation that follows it in its passage, the first one after it (figures after the
passage's last citation: against that one), as a footnote would be read. A table row that cites nothing itself is
checked against what the paragraph directly above its table (the table's caption) cites. A cited path that does not
exist is an error.

*Figures.* A figure is a number written with a decimal point (``0.72``, ``-74.1``, ``1.000``), with thousands
separators (``10,295``), or with an ``x`` or ``%`` suffix (``1.8x``, ``2x``, ``7%``); a range ``0.87-1.04x`` is
two figures. A *group* is a number followed by a bracketed list of numbers: a value with its confidence interval or
its per-seed values (``0.72 [0.51, 0.90]``, ``268 [139, 500]``). Not figures: plain integers (``N = 50``,
``3 seeds``, ``2018``); anything inside inline code or a link's target; version constraints (a number right after
``>=``, ``<=``, ``==``, ``<``, ``>``) and versions with two dots (``1.0.15``); numbers glued to letters or to ``:``
and ``/`` (``5e5``, ``3x3``, ``v1``, ``arXiv:1802.04412``).

*Matching.* Each figure must occur in the source it is checked against, either with the same value or, where
the source gives more digits, rounded to the digits quoted (the page's ``0.717`` may be quoted as ``0.72``, its
``1.43`` as ``1.4x``; a page's ``0.72`` is never quoted as ``0.717``). The suffix is not compared (the page's
``1.80`` supports ``1.8x``). A group must occur in a source as a group: a value followed by the same number of
bracketed values, each matching in the same way, so that a changed bound or a changed value of a table cell is
caught even where the changed number occurs elsewhere on the page. A passage that quotes a figure and cites no
source is an error: every figure on the front pages names where it comes from.

A check that a figure *occurs* in the cited page is not a check that the sentence around it says what the page
says; it catches the stale copy (a rerun changed the page, not the front page) and the uncited figure.

Run on any file: ``python tests/test_quoted_figures.py [--base DIR] FILE...`` (``--base``: the folder Markdown
citations resolve against, by default the file's own).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from decimal import ROUND_HALF_EVEN, ROUND_HALF_UP, Decimal
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FRONT_PAGES = [ROOT / "README.md", ROOT / "docs" / "index.rst"]

_NUMBER = r"-?(?:\d{1,3}(?:,\d{3})+|\d+)(?:\.\d+)?"
# not glued to a word, a decimal point, ':' or '/' on the left; nor to a word or a further '.digit' on the right
NUMBER_RE = re.compile(rf"(?<![\w.:/])(?P<value>{_NUMBER})(?P<suffix>x|%)?(?!\w|\.\d)")
GROUP_RE = re.compile(rf"(?<![\w.:/])(?P<head>{_NUMBER})(?:x|%)?\s*\[\s*(?P<items>{_NUMBER}(?:\s*,\s*{_NUMBER})+)\s*\](?!\()")
VERSION_CONSTRAINT_RE = re.compile(rf"(?:[<>]=?|[=!~]=)\s*{_NUMBER}(?:\.\d+)*")
_SOURCE_PATH = r"docs/results/[\w.-]+\.md|benchmarks/results/[\w./-]*\.\w+"
# a whole Markdown link to a source (so that a passage splits after it), or a bare path (in backticks or not)
MD_CITATION_RE = re.compile(
    rf"\[[^\]]*\]\(\s*(?P<link>{_SOURCE_PATH})(?:#[^)\s]*)?\s*\)|`?(?<![\w/])(?P<bare>{_SOURCE_PATH})`?"
)
RST_DOC_RE = re.compile(r"(?::doc:|\{doc\})`(?:[^`<]*<)?([^`<>]+)>?`")


@dataclass
class Passage:
    """A passage, cut after each citation: each part's figures are checked against the sources beside it."""

    line: int
    parts: list[tuple[str, list[Path]]]

    @property
    def citations(self) -> list[Path]:
        return list(dict.fromkeys(path for _, paths in self.parts for path in paths))

    @property
    def text(self) -> str:
        return " ".join(text for text, _ in self.parts)


def _cut(line: int, raw: str, found: list[tuple[int, Path]], clean, inherited: list[Path]) -> Passage:
    """Cut ``raw`` after each citation (``found``: end offsets and paths); the text after the last goes with it."""
    if not found:
        return Passage(line, [(clean(raw), inherited)])
    parts, start = [], 0
    for end, path in found:
        parts.append([raw[start:end], [path]])
        start = end
    parts[-1][0] += raw[start:]
    return Passage(line, [(clean(text), paths) for text, paths in parts])


@dataclass
class Source:
    exact: set[tuple] = field(default_factory=set)
    groups: list[tuple[Decimal, ...]] = field(default_factory=list)


def _decimal(token: str) -> Decimal:
    return Decimal(token.replace(",", ""))


def _places(value: Decimal) -> int:
    return max(0, -int(value.as_tuple().exponent))


def _roundings(value: Decimal) -> Iterator[tuple]:
    """The keys under which a source's number supports a quoted one: its value, and each shorter rounding."""
    yield ("=", value.normalize())
    for places in range(_places(value)):
        step = Decimal(1).scaleb(-places)
        for rounding in (ROUND_HALF_UP, ROUND_HALF_EVEN):
            yield (places, value.quantize(step, rounding=rounding))


def supports(found: Decimal, quoted: Decimal) -> bool:
    """Whether a source's number ``found`` supports the quoted ``quoted`` (same value, or rounded to its digits)."""
    return ("=", quoted.normalize()) in set(_roundings(found)) or (_places(quoted), quoted) in set(_roundings(found))


def read_source(path: Path) -> Source:
    text = path.read_text(encoding="utf-8").replace("{,}", ",").replace("*", "")
    source = Source()
    for match in NUMBER_RE.finditer(text):
        source.exact.update(_roundings(_decimal(match["value"])))
    for match in GROUP_RE.finditer(text):
        items = re.findall(_NUMBER, match["items"])
        source.groups.append(tuple(_decimal(token) for token in [match["head"], *items]))
    return source


def quoted_figures(text: str) -> list[tuple[str, tuple[Decimal, ...]]]:
    """The figures and groups of a passage's cleaned text: (as written, values); a lone figure has one value."""
    figures = []
    spans = []
    for match in GROUP_RE.finditer(text):
        items = re.findall(_NUMBER, match["items"])
        figures.append((match[0], tuple(_decimal(token) for token in [match["head"], *items])))
        spans.append(match.span())
    for start, end in reversed(spans):
        text = text[:start] + " " * (end - start) + text[end:]
    for match in NUMBER_RE.finditer(text):
        value = match["value"]
        if "." in value or "," in value or match["suffix"]:
            figures.append((match[0], (_decimal(value),)))
    return figures


def _clean_markdown(text: str) -> str:
    text = re.sub(r"`[^`]*`", " ", text)  # inline code
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", text)  # links and images: their text only
    text = re.sub(r"https?://\S+", " ", text)
    text = text.replace("*", "")
    return VERSION_CONSTRAINT_RE.sub(" ", text)


def _clean_rst(text: str) -> str:
    text = re.sub(r"``[^`]*``", " ", text)  # inline literals
    text = re.sub(r"(?::[\w:-]+:)?`([^`<]*?)\s*<[^`>]*>`_{0,2}", r"\1", text)  # references: their text only
    text = re.sub(r":[\w:-]+:`([^`]*)`", r"\1", text)  # other roles
    text = re.sub(r"https?://\S+", " ", text)
    text = text.replace("*", "")
    return VERSION_CONSTRAINT_RE.sub(" ", text)


def _blocks(lines: list[str]) -> Iterator[tuple[int, list[str]]]:
    """Runs of non-blank lines, with the 1-based number of their first line."""
    block: list[str] = []
    start = 0
    for number, line in enumerate(lines, 1):
        if line.strip():
            if not block:
                start = number
            block.append(line)
        elif block:
            yield start, block
            block = []
    if block:
        yield start, block


LIST_ITEM_RE = re.compile(r"\s*(?:[-*+]|\d+[.)])\s")


def _items(start: int, block: list[str]) -> Iterator[tuple[int, str]]:
    """A block's paragraph and list items (each item with its continuation lines)."""
    current: list[str] = []
    first = start
    for offset, line in enumerate(block):
        if (LIST_ITEM_RE.match(line) or line.startswith("#")) and current:
            yield first, " ".join(current)
            current = []
        if not current:
            first = start + offset
        current.append(line.strip())
    if current:
        yield first, " ".join(current)


def markdown_passages(text: str, base: Path) -> list[Passage]:
    lines = text.splitlines()
    fence = False
    for index, line in enumerate(lines):  # blank out fenced code
        if line.lstrip().startswith(("```", "~~~")):
            fence = not fence
            lines[index] = ""
        elif fence:
            lines[index] = ""
    passages: list[Passage] = []
    caption: list[Path] = []
    for start, block in _blocks(lines):
        if all(line.lstrip().startswith("|") for line in block):
            for offset, row in enumerate(block):
                if re.fullmatch(r"\s*\|[\s:|-]*", row):
                    continue  # the separator row
                passages.append(_cut(start + offset, row, _md_citations(row, base), _clean_markdown, caption))
            caption = []
            continue
        for line, item in _items(start, block):
            passages.append(_cut(line, item, _md_citations(item, base), _clean_markdown, []))
        caption = passages[-1].citations
    return passages


def _md_citations(text: str, base: Path) -> list[tuple[int, Path]]:
    return [(match.end(), base / (match["link"] or match["bare"])) for match in MD_CITATION_RE.finditer(text)]


def _rst_citations(text: str, docs: Path) -> list[tuple[int, Path]]:
    citations = []
    for match in RST_DOC_RE.finditer(text):
        target = match[1].strip()
        path = docs / target.lstrip("/")
        candidates = [path.with_name(path.name + suffix) for suffix in (".md", ".rst")]
        path = next((candidate for candidate in candidates if candidate.exists()), candidates[0])
        if (docs / "results") in path.parents:
            citations.append((match.end(), path))
    return citations


def rst_passages(text: str, docs: Path) -> list[Passage]:
    lines = text.splitlines()
    kept = list(lines)
    rows: list[tuple[int, str]] = []
    index = 0
    while index < len(lines):  # directives and literal blocks: blank them out, keeping the list-table rows
        line = lines[index]
        directive = re.match(r"(\s*)\.\. ([\w:-]+)::", line)
        literal = line.rstrip().endswith("::") and not directive
        if not (directive or literal):
            index += 1
            continue
        indent = len(line) - len(line.lstrip())
        end = index + 1
        while end < len(lines) and (not lines[end].strip() or len(lines[end]) - len(lines[end].lstrip()) > indent):
            end += 1
        if directive and directive[2] == "list-table":
            row: list[str] = []
            first = 0
            for number in range(index + 1, end):
                body = lines[number]
                if re.match(r"\s*\* -", body):
                    if row:
                        rows.append((first, " ".join(row)))
                    row, first = [], number + 1
                if row or re.match(r"\s*\* -", body):
                    row.append(re.sub(r"^\s*(?:\* )?- ?", "", body).strip())
            if row:
                rows.append((first, " ".join(row)))
        for number in range(index + (0 if directive else 1), end):
            kept[number] = ""
        index = end
    for number in range(1, len(kept)):  # heading underlines
        if re.fullmatch(r"([=\-~^\"'`#*+])\1{2,}", kept[number].strip()) and kept[number - 1].strip():
            kept[number] = ""
    items = [item for start, block in _blocks(kept) for item in _items(start, block)] + rows
    passages = [_cut(line, item, _rst_citations(item, docs), _clean_rst, []) for line, item in items]
    return sorted(passages, key=lambda passage: passage.line)


def _shown(path: Path) -> str:
    for root in (ROOT, *path.parents[2:3]):
        if root in path.parents:
            return path.relative_to(root).as_posix()
    return str(path)


def check_text(text: str, name: str, kind: str, base: Path) -> list[str]:
    """Every disagreement of a front page's text with the sources it cites, one message each."""
    passages = markdown_passages(text, base) if kind == "md" else rst_passages(text, base)
    sources: dict[Path, Source] = {}
    errors = []
    for passage in passages:
        for path in passage.citations:
            if not path.is_file():
                errors.append(f"{name}:{passage.line}: cites {path}, which does not exist")
            elif path not in sources:
                sources[path] = read_source(path)
        if not passage.citations:
            figures = quoted_figures(passage.text)
            if figures:
                quoted = ", ".join(written for written, _ in figures)
                errors.append(f"{name}:{passage.line}: quotes {quoted} without citing a results page")
            continue
        for text, paths in passage.parts:
            cited = [sources[path] for path in paths if path in sources]
            if not cited:
                continue
            for written, values in quoted_figures(text):
                if len(values) == 1:
                    keys = {("=", values[0].normalize()), (_places(values[0]), values[0])}
                    found = any(keys & source.exact for source in cited)
                else:
                    found = any(
                        len(group) == len(values) and all(map(supports, group, values))
                        for source in cited
                        for group in source.groups
                    )
                if not found:
                    errors.append(f"{name}:{passage.line}: {written!r} is not in {', '.join(map(_shown, paths))}")
    return errors


def check_file(path: Path, base: Path | None = None) -> list[str]:
    kind = "rst" if path.suffix == ".rst" else "md"
    return check_text(path.read_text(encoding="utf-8"), str(path), kind, base or path.parent)


@pytest.mark.parametrize("path", FRONT_PAGES, ids=lambda path: path.name)
def test_front_page_figures_match_their_sources(path: Path) -> None:
    errors = check_file(path)
    assert not errors, "\n".join(errors)


@pytest.mark.parametrize("path", FRONT_PAGES, ids=lambda path: path.name)
def test_front_pages_cite_results(path: Path) -> None:
    """The rule has work to do: each front page has cited passages with figures."""
    kind = "rst" if path.suffix == ".rst" else "md"
    text = path.read_text(encoding="utf-8")
    passages = markdown_passages(text, path.parent) if kind == "md" else rst_passages(text, path.parent)
    assert sum(bool(passage.citations and quoted_figures(passage.text)) for passage in passages) >= 2


def test_a_changed_table_cell_of_the_readme_is_caught() -> None:
    """Bumping the last digit of the value of the README's first group (a table cell) breaks the check there."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    passage, written = next(
        (passage, written)
        for passage in markdown_passages(text, ROOT)
        if passage.citations
        for written, values in quoted_figures(passage.text)
        if len(values) > 1
    )
    head = re.match(_NUMBER, written)[0]
    lines = text.splitlines()
    lines[passage.line - 1] = lines[passage.line - 1].replace(head, head[:-1] + str((int(head[-1]) + 1) % 10), 1)
    assert not [error for error in check_text(text, "README", "md", ROOT) if f"README:{passage.line}:" in error]
    assert [error for error in check_text("\n".join(lines), "README", "md", ROOT) if f"README:{passage.line}:" in error]


@pytest.fixture
def page(tmp_path: Path) -> Path:
    results = tmp_path / "docs" / "results"
    results.mkdir(parents=True)
    (results / "page.md").write_text(
        "| game | score |\n|---|---|\n| A | **0.717** [0.507, 0.899] |\n| B | 0.73 [0.2, 0.9] |\n"
        "Step time 1.43 and 1.80; 10,295 episodes; $10{,}000$ steps; within 7%.\n"
    )
    (results / "other.md").write_text("Deep Sea score 0.921.\n")
    return tmp_path


@pytest.mark.parametrize(
    ("text", "errors"),
    [
        ("Scores 0.72 [0.51, 0.90], 1.4x and 1.8x, 10,295 and 10,000 episodes, 7% ([r](docs/results/page.md)).", []),
        ("Score 0.73 [0.51, 0.90] ([r](docs/results/page.md)).", ["'0.73 [0.51, 0.90]' is not in"]),
        ("Score 0.72 [0.51, 0.91] ([r](docs/results/page.md)).", ["'0.72 [0.51, 0.91]' is not in"]),
        ("Score 0.7170 and 0.7172 ([r](docs/results/page.md)).", ["'0.7172' is not in"]),
        ("Step time 1.5x ([r](docs/results/page.md)).", ["'1.5x' is not in"]),
        ("Step time 1.4x and 0.95x.", ["quotes 1.4x, 0.95x without citing"]),
        ("N = 50, 3 seeds, 2018, 5e5 steps, 3x3 filters, Python >= 3.10, MinAtar 1.0.15, arXiv:1802.04412, `lr=0.5`.", []),
        ("Scores ([r](docs/results/missing.md)).", ["which does not exist"]),
        ("Cost 1.4x ([a](docs/results/page.md)), score 0.921 ([b](docs/results/other.md)).", []),
        ("Cost 1.4x and score 0.921 ([a](docs/results/page.md), [b](docs/results/other.md)).", ["'0.921' is not in"]),
        ("Cost 1.4x ([a](docs/results/page.md)), score 0.921.", ["'0.921' is not in docs/results/page.md"]),
        ("Scores (IQM):\n\n| a | b |\n|---|---|\n| A | 0.72 [0.51, 0.90] |", ["quotes 0.72 [0.51, 0.90] without"]),
        ("Scores ([r](docs/results/page.md)):\n\n| a | b |\n|---|---|\n| A | 0.72 [0.51, 0.90] |", []),
        ("Scores ([r](docs/results/page.md)):\n\n| a | b |\n|---|---|\n| A | 0.72 [0.52, 0.90] |", ["is not in"]),
    ],
)
def test_markdown_rule(page: Path, text: str, errors: list[str]) -> None:
    found = check_text(text, "front.md", "md", page)
    assert len(found) == len(errors), found
    for error, expected in zip(found, errors, strict=True):
        assert expected in error


@pytest.mark.parametrize(
    ("text", "errors"),
    [
        (
            ".. list-table::\n   :header-rows: 1\n\n   * - a\n     - b\n   * - A\n"
            "     - 1.4x (:doc:`step time <results/page>`)\n   * - B\n     - 1.5x (:doc:`results/page`)\n",
            ["front.rst:8: '1.5x' is not in"],
        ),
        ("Cost 1.4x (:doc:`the guide <guide/page>`).\n", ["quotes 1.4x without citing"]),
        (".. code-block:: python\n\n  x = 1.5\n\nTitle 2.0\n---------\n", ["front.rst:5: quotes 2.0 without"]),
    ],
)
def test_rst_rule(page: Path, text: str, errors: list[str]) -> None:
    (page / "docs" / "guide").mkdir()
    (page / "docs" / "guide" / "page.md").write_text("Cost 1.4x.\n")
    found = check_text(text, "front.rst", "rst", page / "docs")
    assert len(found) == len(errors), found
    for error, expected in zip(found, errors, strict=True):
        assert expected in error


def main() -> int:
    parser = argparse.ArgumentParser(description="Check the figures a front page quotes against the pages it cites.")
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--base", type=Path, default=None, help="folder the Markdown citations resolve against")
    args = parser.parse_args()
    errors = [error for path in args.files for error in check_file(path, args.base)]
    print("\n".join(errors) if errors else "ok: every quoted figure is in the page it cites")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
