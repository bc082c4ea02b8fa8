"""GitHub-flavoured Markdown tables for READMEs.

    text = render_markdown(view, versions)
    text = render_markdown(view, versions, ci="brackets")   # method x split cells with their 95 % CI ("pm": ±)

Per dataset a method x split table, then per split the full table (rank, Acc@0.5 with its 95 % CI,
n, rule) and the breakdown by expression type. **Bold** is the best re-scored value, <ins>underlined</ins>
values are not significantly worse; reported rows follow in their own block, marked "reported" and
with their rule, never with a CI or a rank. Every entry text goes through :func:`markdown_text`.
"""

from __future__ import annotations

from evaluators.intervals import MIN_CLUSTERS, interval_phrase, paired_test_phrase
from leaderboard.escape import markdown_text as md
from leaderboard.formatting import DIMENSION_LABELS, column_digits, dataset_name, format_value, short_rule
from leaderboard.render_latex import check_ci_style
from leaderboard.tables import BoardView, Cell


def _cell(cell: Cell | None, digits: int | None = None, ci: str | None = None) -> str:
    if cell is None or cell.value is None:
        return "–"
    text = format_value(cell.value, cell.reported, digits)
    if cell.underline:
        text = f"<ins>{text}</ins>"
    if cell.bold:
        text = f"**{text}**"
    if ci and cell.ci is not None:
        d = 2 if digits is None else digits
        lo, hi = cell.ci
        text += f" ±{(hi - lo) / 2:.{d}f}" if ci == "pm" else f" [{lo:.{d}f}, {hi:.{d}f}]"
    return text


def _table(header: list[str], rows: list[list[str]], align: list[str]) -> list[str]:
    marks = {"l": ":---", "r": "---:", "c": ":---:"}
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join(marks[a] for a in align) + " |"]
    out.extend("| " + " | ".join(row) + " |" for row in rows)
    return out


def render_markdown(view: BoardView, versions: dict[str, str], ci: str | None = None) -> str:
    """Every table of the board as one Markdown document; ``ci``: None, "pm" or "brackets" for the method tables."""
    check_ci_style(ci)
    board = view.board
    lines = [f"# {md(board.config.title)}", ""]
    tests = [t.test_method for t in view.splits.values() if t.compared]
    methods = [row.ci_method for t in view.splits.values() for row in t.rescored if row.ci is not None]
    intervals = f"Intervals: the {interval_phrase(methods)}. " if methods else ""
    if board.config.description:
        lines += [md(board.config.description), ""]
    lines += [
        f"Re-scored with llmrg-data {md(versions.get('toolkit_version', '?'))} (scorer "
        f"{md(versions.get('scorer_version', '?'))}, taxonomy {md(versions.get('taxonomy_version', '?'))}). "
        "Acc@0.5 in %. **Bold**: best re-scored value; <ins>underlined</ins>: not significantly worse "
        f"({paired_test_phrase(tests) if tests else 'the stored paired test'}, 5 % level); equal ranks are "
        f"statistically tied. {intervals}"
        "*Reported* rows are published numbers, not re-scored: no CI, rank or test, and their rule may differ.",
        "",
    ]
    if view.stale:
        lines += ["> **Stale results** (run `llmrg-data leaderboard rescore`):", ">"]
        lines += [f"> - {md(line)}" for line in view.stale]
        lines.append("")
    for dataset in board.datasets():
        table = view.method_tables[dataset]
        lines += [f"## {md(dataset_name(dataset))}", ""]
        rows = []
        digits = {
            s: column_digits([(r.cells[s].value, r.reported) for r in table.rows if s in r.cells]) for s in table.splits
        }
        for method_row in table.rows:
            name = md(method_row.entry.name) + (" *(reported)*" if method_row.reported else "")
            rule = "; ".join(md(short_rule(r)) for r in method_row.rules)
            rows.append([name, *(_cell(method_row.cells.get(s), digits[s], ci) for s in table.splits), rule])
        lines += _table(["Method", *(md(s) for s in table.splits), "Rule"], rows, ["l", *"r" * len(table.splits), "l"])
        lines.append("")
        for (ds, split), split_table in view.splits.items():
            if ds != dataset:
                continue
            lines += [f"### {md(dataset_name(ds))} {md(split)}", ""]
            rows = []
            digits_here = column_digits([(r.value, r.reported) for r in split_table.rows])
            for row in split_table.rows:
                cell = Cell(row.value, row.ci, row.n, bold=row.bold, underline=row.underline, reported=row.reported)
                kind = "reported" + (f" ({md(row.source)})" if row.source else "") if row.reported else "re-scored"
                if row.stale:
                    kind += " (stale)"
                rank = str(row.rank) if row.rank is not None else "–"
                rows.append(
                    [
                        rank,
                        md(row.entry.name),
                        _cell(cell, digits_here),
                        "–" if row.ci is None else f"[{row.ci[0]:.2f}, {row.ci[1]:.2f}]",
                        "–" if row.n is None else str(row.n),
                        md(short_rule(row.rule)),
                        kind,
                    ]
                )
            lines += _table(
                ["Rank", "Method", "Acc@0.5", "95 % CI", "n", "Rule", "Kind"], rows, ["r", "l", "r", "r", "r", "l", "l"]
            )
            lines.append("")
            lines += [*(f"Note: {md(note)}" for note in split_table.notes), *([""] if split_table.notes else [])]
            item = view.breakdowns.get((ds, split, "expression_type"))
            if item is not None and item.rows:
                label = DIMENSION_LABELS["expression_type"]
                lines += [f"Acc@0.5 by {label} ({md(dataset_name(ds))} {md(split)}, re-scored entries):", ""]
                rows = []
                for entry, cells in item.rows:
                    rows.append(
                        [md(entry.name)]
                        + [
                            _cell(cells[b])
                            + ("\\*" if cells[b].small_n and cells[b].value is not None else "")
                            + ("†" if cells[b].few_frames else "")
                            for b in item.buckets
                        ]
                    )
                header = ["Method", *(f"{md(b)} (n={item.bucket_n[b]})" for b in item.buckets)]
                lines += _table(header, rows, ["l", *"r" * len(item.buckets)])
                if any(cells[b].few_frames for _, cells in item.rows for b in item.buckets):
                    lines += ["", f"† interval from fewer than {MIN_CLUSTERS} frames: rough."]
                lines.append("")
    return "\n".join(lines).rstrip() + "\n"
