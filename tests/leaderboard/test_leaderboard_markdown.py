"""The board's Markdown read by GitHub's own renderer (cmarkgfm, the cmark-gfm that github.com uses).

The oracle is the rendered HTML, not the Markdown text: every pipe table must come out as a
``<table>`` whose every row has the header's number of cells, and every entry name (with ``|``,
``*``, ``_``, ``<``, backticks, ``$``, ``~``, brackets and backslashes in it) must render as
exactly its own text, with no markup made from it.
"""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import pytest
from test_leaderboard_render import IMG_NAME, LATEX_NAME, PIPE_NAME, SCRIPT_NAME, write_fake_board

from leaderboard import build
from leaderboard.escape import markdown_text

cmarkgfm = pytest.importorskip("cmarkgfm", reason="cmarkgfm (GitHub's Markdown renderer) is in the [test] extra")

BACKTICK_NAME = "`code` <b>bold</b> a_b_c *x* ~~y~~ $z$ & [l](u) \\q #1"
NAMES = {
    "alpha": BACKTICK_NAME,
    "beta": PIPE_NAME,
    "gamma": LATEX_NAME,
    "evil": SCRIPT_NAME,
}


class Tables(HTMLParser):
    """The tables of an HTML document: per table, its rows, each a list of (tag, text, inner tags)."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tables: list[list[list[tuple[str, str, list[str]]]]] = []
        self._cell: tuple[str, list[str], list[str]] | None = None
        self._row: list[tuple[str, str, list[str]]] | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self._row = []
        elif tag in ("td", "th"):
            self._cell = (tag, [], [])
        elif self._cell is not None:
            self._cell[2].append(tag)

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th") and self._cell is not None and self._row is not None:
            self._row.append((self._cell[0], "".join(self._cell[1]), self._cell[2]))
            self._cell = None
        elif tag == "tr" and self._row is not None:
            self.tables[-1].append(self._row)
            self._row = None

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell[1].append(data)


def _rendered(markdown: str) -> Tables:
    # GitHub keeps <ins> (its sanitiser allows it); cmark-gfm drops raw HTML unless told it is trusted.
    options = cmarkgfm.cmark.Options.CMARK_OPT_UNSAFE
    page = cmarkgfm.github_flavored_markdown_to_html(markdown, options=options)
    parser = Tables()
    parser.feed(page)
    return parser


def _board_markdown(tmp_path: Path, ci: str | None = None) -> str:
    board = write_fake_board(tmp_path)
    for entry_id, name in NAMES.items():
        path = board / "entries" / entry_id / "entry.json"
        payload = json.loads(path.read_text())
        payload["name"] = name
        path.write_text(json.dumps(payload))
    return build(board, tmp_path / f"site-{ci}", ci=ci).files["leaderboard.md"].read_text()


@pytest.mark.parametrize("ci", [None, "pm", "brackets"])
def test_every_table_renders_as_a_table_with_whole_rows(tmp_path: Path, ci: str | None) -> None:
    markdown = _board_markdown(tmp_path, ci)
    blocks = [b for b in markdown.split("\n\n") if b.lstrip().startswith("| ")]
    tables = _rendered(markdown).tables
    assert len(tables) == len(blocks) >= 5, (len(tables), len(blocks))
    for table in tables:
        header = table[0]
        assert all(tag == "th" for tag, _, _ in header)
        for row in table[1:]:
            assert len(row) == len(header), (header, row)


def test_names_render_as_their_own_text(tmp_path: Path) -> None:
    tables = _rendered(_board_markdown(tmp_path)).tables
    seen: set[str] = set()
    for table in tables:
        heads = [text for _, text, _ in table[0]]
        if "Method" not in heads:
            continue
        column = heads.index("Method")
        for row in table[1:]:
            _, text, tags = row[column]
            name = text.removesuffix(" (reported)")
            if name in ("Published & Co", "Paper_method"):
                continue
            assert name in NAMES.values(), (text, tags)
            assert tags == [], (text, tags)  # no <code>, <em>, <del>, <a>, <b> made from the name
            seen.add(name)
    assert seen == set(NAMES.values())


def test_escaped_text_round_trips_through_the_renderer() -> None:
    names = (*NAMES.values(), IMG_NAME, "a\\|b", "|", "``", "_x_", "<", "&lt;", "HTTPS://e.com/a_b", "see www.e.com")
    for name in names:
        page = cmarkgfm.github_flavored_markdown_to_html(f"| h |\n| --- |\n| {markdown_text(name)} |\n")
        parser = Tables()
        parser.feed(page)
        (_, text, tags) = parser.tables[0][1][0]
        assert text == name and tags == [], (name, page)
    # GitHub links e-mail addresses whatever the escaping; the text stays the name's.
    parser = Tables()
    parser.feed(cmarkgfm.github_flavored_markdown_to_html(f"| h |\n| --- |\n| {markdown_text('a_b@c.org')} |\n"))
    assert parser.tables[0][1][0][1:] == ("a_b@c.org", ["a"])


def test_real_talk2car_board_markdown(tmp_path: Path, shared_data: Path) -> None:
    from leaderboard import build_talk2car

    markdown = build_talk2car(tmp_path / "site", shared_data=shared_data, n_boot=50).files["leaderboard.md"].read_text()
    blocks = [b for b in markdown.split("\n\n") if b.lstrip().startswith("| ")]
    tables = _rendered(markdown).tables
    assert len(tables) == len(blocks) >= 5
    for table in tables:
        assert all(len(row) == len(table[0]) for row in table), table[0]
    names = {row[0][1] for table in tables if table[0][0][1] == "Method" for row in table[1:]}
    assert "C4AV baseline" in names and "LLM-RG + GT boxes from nuScenes (reported)" in names
