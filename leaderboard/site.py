"""Build every output of a board: the HTML page, the LaTeX tables, the Markdown tables.

    index = build_site("board", "site")          # site/index.html (the page, self-contained)
    result = build("board", "site")              # BuildResult: paths of every file and the stale lines

Files written (atomically) into the output folder::

    index.html              the leaderboard page (inline CSS/JS/SVG, no network, works from file://)
    tables.tex              booktabs tables to \\input into a paper (preamble: docs/leaderboard.md)
    tables-standalone.tex   the same tables in a document that pdflatex compiles as is
    leaderboard.md          Markdown tables for a README
    leaderboard.json        the numbers of every table, for scripts
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from evaluators.intervals import interval_phrase
from leaderboard.board import load_board, make_readable
from leaderboard.records import Board
from leaderboard.render_html import render_html
from leaderboard.render_latex import check_ci_style, check_layout, latex_document, render_latex
from leaderboard.render_markdown import render_markdown
from leaderboard.tables import BoardView, board_view
from llmrg_data.errors import InputError
from llmrg_data.fileio import write_json_atomic, write_text_atomic


@dataclass
class BuildResult:
    """What :func:`build` wrote and what it found stale."""

    index: Path
    files: dict[str, Path]
    stale: list[str] = field(default_factory=list)
    entries: int = 0
    reported: int = 0


def view_of(board: Board) -> tuple[BoardView, dict[str, str]]:
    """The board's tables and the installed versions (stale results flagged)."""
    from leaderboard.evaluator_calls import current_versions
    from leaderboard.stale import find_stale

    by_entry, lines = find_stale(board)
    return board_view(board, by_entry, lines), current_versions()


def summary_json(view: BoardView, versions: dict[str, str]) -> dict[str, Any]:
    """The numbers behind every table, JSON-ready."""
    splits = []
    for (dataset, split), table in view.splits.items():
        rows = []
        for row in table.rows:
            rows.append(
                {
                    "id": row.entry.id,
                    "name": row.entry.name,
                    "kind": row.entry.kind,
                    "rank": row.rank,
                    "acc@0.5": row.value,
                    "ci95": None if row.ci is None else list(row.ci),
                    "ci_method": row.ci_method,
                    "n": row.n,
                    "rule": row.rule,
                    "best": row.bold,
                    "tied_with_best": row.underline,
                    "stale": row.stale,
                }
            )
        splits.append({"dataset": dataset, "split": split, "compared": table.compared, "rows": rows})
    methods = [row.ci_method for table in view.splits.values() for row in table.rescored if row.ci is not None]
    return {
        "title": view.board.config.title,
        "versions": versions,
        "rule": view.board.config.rule,
        "stale": view.stale,
        "splits": splits,
        "note": f"acc@0.5 and ci95 in percent; ci95: the {interval_phrase(methods)} (ci_method: as stored); "
        "reported rows are published numbers (no CI, rank or test)",
    }


def build(
    board_dir: str | Path,
    out_dir: str | Path,
    fail_on_stale: bool = False,
    extra_links: Sequence[tuple[str, str]] = (),
    gallery_images: str | Path | None = None,
    gallery_data: Sequence[str | Path] = (),
    ci: str | None = None,
    latex_layout: str = "single",
) -> BuildResult:
    """Render the board into ``out_dir``; with ``fail_on_stale`` a stale result is an :class:`InputError`.

    ``extra_links`` are (label, href relative to ``out_dir``) pairs shown in the page's nav bar.
    With ``gallery_images`` (an image root) and ``gallery_data`` (the prepared splits), an error
    gallery is built for every re-scored entry and split under ``out_dir/galleries/`` and linked.
    ``ci`` ("pm" or "brackets") adds the 95 % intervals to the LaTeX and Markdown tables;
    ``latex_layout`` "single" (default) fits every LaTeX table in one column of a two-column paper,
    "double" sets them in ``table*`` across both (:mod:`leaderboard.render_latex`). A name the LaTeX
    tables cannot print is an InputError before anything is written.
    """
    check_ci_style(ci)
    check_layout(latex_layout)
    board = load_board(board_dir)
    view, versions = view_of(board)
    if fail_on_stale and view.stale:
        raise InputError(board.path, f"{len(view.stale)} stale result(s), first: {view.stale[0]} (run rescore)")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InputError(out, "is not a folder")
    latex = render_latex(view, versions, ci, latex_layout)  # (before the galleries: a name it refuses writes nothing)
    markdown = render_markdown(view, versions, ci)
    links = list(extra_links)
    if gallery_images is not None:
        if not gallery_data:
            raise InputError(None, "galleries need the prepared splits: pass --data for each split")
        from leaderboard.viz.gallery import build_board_galleries

        names = {entry.id: entry.name for entry in board.entries}
        galleries = build_board_galleries(board_dir, list(gallery_data), gallery_images, out)
        for entry_id, dataset, split in galleries:
            links.append(
                (
                    f"gallery: {names[entry_id]} ({dataset} {split})",
                    f"galleries/{entry_id}/{dataset}.{split}/index.html",
                )
            )
    html = render_html(view, versions, links)
    files = {
        "index.html": out / "index.html",
        "tables.tex": out / "tables.tex",
        "tables-standalone.tex": out / "tables-standalone.tex",
        "leaderboard.md": out / "leaderboard.md",
        "leaderboard.json": out / "leaderboard.json",
    }
    write_text_atomic(files["tables.tex"], latex)
    write_text_atomic(files["tables-standalone.tex"], latex_document(latex))
    write_text_atomic(files["leaderboard.md"], markdown)
    write_json_atomic(files["leaderboard.json"], summary_json(view, versions))
    write_text_atomic(files["index.html"], html)
    for path in files.values():
        make_readable(path)
    return BuildResult(
        index=files["index.html"],
        files=files,
        stale=view.stale,
        entries=sum(1 for e in board.entries if not e.is_reported),
        reported=sum(1 for e in board.entries if e.is_reported),
    )


def build_site(
    board_dir: str | Path,
    out_dir: str | Path,
    extra_links: Sequence[tuple[str, str]] = (),
    ci: str | None = None,
    latex_layout: str = "single",
) -> Path:
    """Build every output of the board into ``out_dir`` and return the path of ``index.html``."""
    return build(board_dir, out_dir, extra_links=extra_links, ci=ci, latex_layout=latex_layout).index
