"""The page's tables: per split, one table of re-scored rows and one of reported rows; breakdowns.

    html = split_tables(table, badges)        # <div class="scroll"><table ...> for each block of the split
    html = breakdown_table(item)

Each block of a split is its own table with its own columns, and a column empty for every row of
its block (no CI for published numbers, no AP for a re-scored run that has none) is not drawn. Each
column is printed with one precision (:func:`leaderboard.formatting.column_digits`); mean IoU is a
fraction with three decimals, as the terminal prints it. Each table sits in its own horizontally
scrolling box (``div.scroll-box > div.scroll``), so a narrow window scrolls the table, never the page;
the page's script marks a box whose table does not fit, and its CSS then shows a line saying so and
a shade at the edge that has more columns.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from evaluators.intervals import interval_name, interval_phrase
from leaderboard.escape import html_text as h
from leaderboard.formatting import METRIC_LABELS, METRICS, column_digits, format_value, short_rule
from leaderboard.tables import Breakdown, Row, SplitTable

Badges = Callable[[Row], str]


def anchor(*parts: str) -> str:
    """An HTML id from dataset/split names (already restricted to ``[a-z0-9_.-]``)."""
    return "-".join(part.replace(".", "_") for part in parts)


def _num(value: float | None) -> str:
    return "" if value is None else f"{value:.6g}"


@dataclass
class Column:
    """One drawn column: its header and, per row, ``(data-sort, html, css class)`` or ``None`` when empty."""

    head: str
    cells: list[tuple[str, str, str] | None]


def _th(label: str, kind: str = "num", title: str = "", first: str = "", css: str = "") -> str:
    attrs = f' data-type="{kind}"'
    attrs += f' data-first="{first}"' if first else ""
    attrs += f' title="{h(title)}"' if title else ""
    attrs += f' class="{css}"' if css else ""
    return f"<th{attrs}>{h(label)}</th>"


def _marked(text: str, bold: bool, underline: bool) -> str:
    classes = [c for c, on in (("best", bold), ("tied", underline)) if on]
    return f'<span class="{" ".join(classes)}">{text}</span>' if classes else text


def _columns(rows: list[Row], badges: Badges) -> list[Column]:
    """Every column a block could have, with its cells; empty columns are dropped by the caller."""
    acc_digits = column_digits([(r.value, r.reported) for r in rows])
    columns = [
        Column(
            _th("Rank", title="statistically tied methods share a rank", first="asc"),
            [None if r.rank is None else (str(r.rank), str(r.rank), "") for r in rows],
        ),
        Column(
            _th("Method", kind="text", css="text"),
            [
                (
                    h(r.entry.name.lower()),
                    f'<a href="#{anchor("e", r.entry.id)}">{h(r.entry.name)}</a>{badges(r)}',
                    "text method",
                )
                for r in rows
            ],
        ),
        Column(
            _th("Acc@0.5"),
            [
                None
                if r.value is None
                else (_num(r.value), _marked(format_value(r.value, r.reported, acc_digits), r.bold, r.underline), "")
                for r in rows
            ],
        ),
        Column(
            _th(
                "95 % CI",
                title=f"{interval_phrase(r.ci_method for r in rows if r.ci is not None)} (sorts by its width)",
                first="asc",
            ),
            [
                None
                if r.ci is None
                else (f"{r.ci[1] - r.ci[0]:.6g}", f"[{r.ci[0]:.{acc_digits}f}, {r.ci[1]:.{acc_digits}f}]", "ci")
                for r in rows
            ],
        ),
    ]
    for metric in METRICS[1:]:
        values = [r.metrics.get(metric) for r in rows]
        digits = column_digits([(v, r.reported) for v, r in zip(values, rows)], metric)
        columns.append(
            Column(
                _th(METRIC_LABELS[metric]),
                [
                    None if v is None else (_num(v), format_value(v, r.reported, digits), "")
                    for v, r in zip(values, rows)
                ],
            )
        )
    columns += [
        Column(_th("n"), [None if r.n is None else (str(r.n), f"{r.n:,}", "") for r in rows]),
        Column(
            _th(
                "No box", title="samples without a box (null with an error, or missing), scored as misses", first="asc"
            ),
            [None if r.failures is None else (str(r.failures), f"{r.failures:,}", "") for r in rows],
        ),
        Column(
            _th("Rule", kind="text", title="how a hit was counted", css="text"),
            [(h(short_rule(r.rule)), h(short_rule(r.rule)), "text rule") if r.rule else None for r in rows],
        ),
        Column(
            _th("Source", kind="text", title="where a reported number was published", css="text"),
            [_source(r) for r in rows],
        ),
    ]
    return columns


def _source(row: Row) -> tuple[str, str, str] | None:
    if not row.reported:
        return None  # the block's caption says it: re-scored from predictions
    text = "; ".join(part for part in (row.source, row.note) if part)
    return (h(text.lower()), h(text), "text kind") if text else None


BLOCKS = {
    "rescored": ("t", "Re-scored from predictions by the installed scorer"),
    "reported": ("r", "Reported: published numbers, not re-scored (no CI, rank or test)"),
}


def _block_table(table: SplitTable, block: str, rows: list[Row], badges: Badges) -> str:
    prefix, caption = BLOCKS[block]
    columns = [c for c in _columns(rows, badges) if any(cell is not None for cell in c.cells)]
    out = [  # the caption outside the scrolling box, so that it wraps to the window, not to the table
        f'<p class="block">{h(caption)}</p>',
        f'<div class="scroll-box"><div class="scroll"><table class="board sortable {block}" '
        f'id="{anchor(prefix, table.dataset, table.split)}">',
        f"<thead><tr>{''.join(c.head for c in columns)}</tr></thead>",
        f'<tbody class="{block}">',
    ]
    for index, row in enumerate(rows):
        cells = []
        for column in columns:
            cell = column.cells[index]
            if cell is None:
                cells.append('<td data-sort="">—</td>')
                continue
            sort, text, css = cell
            cells.append(f'<td{f" class={chr(34)}{css}{chr(34)}" if css else ""} data-sort="{sort}">{text}</td>')
        out.append(f'<tr data-entry="{h(row.entry.id)}">{"".join(cells)}</tr>')
    out.append("</tbody></table></div></div>")
    return "\n".join(out)


def split_tables(table: SplitTable, badges: Badges) -> str:
    """The split's re-scored table, then its reported table (each only when it has rows)."""
    parts = [
        _block_table(table, block, rows, badges)
        for block, rows in (("rescored", table.rescored), ("reported", table.reported))
        if rows
    ]
    return "\n".join(parts)


def breakdown_table(item: Breakdown) -> str:
    """Acc@0.5 per bucket (columns) and re-scored method (rows), the bucket sizes under the headers."""
    heads = ['<th data-type="text" class="text">Method</th>']
    for bucket in item.buckets:
        heads.append(
            f'<th data-type="num" title="n = {item.bucket_n[bucket]}">{h(bucket)}<br>'
            f'<span class="ci">n={item.bucket_n[bucket]}</span></th>'
        )
    out = [
        f'<div class="scroll-box"><div class="scroll"><table class="breakdown sortable" '
        f'id="{anchor("b", item.dataset, item.split, item.dimension)}">',
        f"<thead><tr>{''.join(heads)}</tr></thead><tbody>",
    ]
    for entry, cells in item.rows:
        parts = [f'<td class="text method" data-sort="{h(entry.name.lower())}">{h(entry.name)}</td>']
        for bucket in item.buckets:
            cell = cells[bucket]
            text = _marked(format_value(cell.value, digits=2), cell.bold, cell.underline)
            if cell.small_n and cell.value is not None:
                text += '<span class="small" title="few samples: read with care">*</span>'
            if cell.few_frames:
                text += f'<span class="small" title="interval from only {cell.frames} frames: rough">†</span>'
            title = ""
            if cell.ci is not None:
                method = h(interval_name(cell.ci_method))
                title = f' title="95 % CI [{cell.ci[0]:.2f}, {cell.ci[1]:.2f}] ({method}), n={cell.n}"'
            parts.append(f'<td data-sort="{_num(cell.value)}"{title}>{text}</td>')
        out.append(f"<tr>{''.join(parts)}</tr>")
    out.append("</tbody></table></div></div>")
    return "\n".join(out)
