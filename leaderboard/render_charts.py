"""The page's SVG charts: Acc@0.5 with its 95 % CI per method, per split and per bucket (each title names
the interval method stored with the results, :mod:`evaluators.intervals`).

    svg = split_chart(table, colors)         # one row per method: a dot (re-scored) or a hollow diamond (reported)
    svg = breakdown_chart(item, colors)      # one group per bucket, one row per re-scored method
    html = charts(partial(split_chart, table, colors))   # both layouts, each in its box, for the page

Plain inline SVG (no script, no network); every text goes through :func:`leaderboard.escape.html_text`.
Each chart is drawn twice: ``WIDE`` (labels beside the rows, 930 units wide) and ``NARROW`` (labels on
their own line above the rows, 360 units wide), and the page's CSS shows the wide one only where it is
drawn at nearly its own size, so chart text never renders below 10 px (the browser test measures it).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from evaluators.intervals import names_of
from leaderboard.escape import html_text as h
from leaderboard.formatting import DIMENSION_LABELS, column_digits, format_value
from leaderboard.tables import Breakdown, SplitTable

PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22")


def _axis(x0: float, x1: float, y0: float, y1: float, lo: float, hi: float) -> list[str]:
    out = [f'<line class="axis" x1="{x0}" y1="{y1}" x2="{x1}" y2="{y1}"/>']
    step = 10 if hi - lo <= 60 else 20
    tick = int(lo // step * step)
    while tick <= hi + 1e-9:
        x = x0 + (tick - lo) / (hi - lo) * (x1 - x0)
        out.append(f'<line class="axis" x1="{x:.1f}" y1="{y0}" x2="{x:.1f}" y2="{y1}" stroke-dasharray="2,3"/>')
        out.append(f'<text class="tick" x="{x:.1f}" y="{y1 + 14}" text-anchor="middle">{tick}</text>')
        tick += step
    return out


def _point(x: float, y: float, color: str, reported: bool) -> str:
    if reported:  # hollow diamond: a published number, no interval
        return (
            f'<path d="M{x:.1f},{y - 5:.1f} L{x + 5:.1f},{y:.1f} L{x:.1f},{y + 5:.1f} L{x - 5:.1f},{y:.1f} Z" '
            f'fill="#fff" stroke="{color}" stroke-width="1.6"/>'
        )
    return f'<circle cx="{x:.1f}" cy="{y:.1f}" r="4.5" fill="{color}"/>'


def _ci_line(x0: float, scale: float, lo_v: float, ci: tuple[float, float], y: float, color: str) -> str:
    a, b = x0 + (ci[0] - lo_v) * scale, x0 + (ci[1] - lo_v) * scale
    return (
        f'<line x1="{a:.1f}" y1="{y:.1f}" x2="{b:.1f}" y2="{y:.1f}" stroke="{color}" stroke-width="2"/>'
        f'<line x1="{a:.1f}" y1="{y - 4:.1f}" x2="{a:.1f}" y2="{y + 4:.1f}" stroke="{color}" stroke-width="1.5"/>'
        f'<line x1="{b:.1f}" y1="{y - 4:.1f}" x2="{b:.1f}" y2="{y + 4:.1f}" stroke="{color}" stroke-width="1.5"/>'
    )


@dataclass(frozen=True)
class Layout:
    """Where a chart's labels and plot go: ``wide`` puts each label left of its row, ``narrow`` (phones) on a
    line of its own above it, so the plot spans the whole width and the text stays at its set size."""

    name: str
    width: int
    x0: float  # the plot's left and right ends (0 % and 100 %)
    x1: float
    label_x: float  # where labels end (wide: right-aligned) or start (narrow: left-aligned)
    label_h: float  # the height of a label line above a row (0: the label sits beside the row)
    max_label: int  # characters of a label before it is cut with "…"


WIDE = Layout("wide", 930, 350, 910, 340, 0, 52)
NARROW = Layout("narrow", 360, 10, 345, 4, 16, 34)
LAYOUTS = (WIDE, NARROW)


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"


def _svg_open(title: str, width: int, height: float) -> list[str]:
    return [
        f'<svg role="img" aria-label="{h(title)}" viewBox="0 0 {width} {height:.0f}" width="{width}" '
        f'height="{height:.0f}">',
        f"<title>{h(title)}</title>",
    ]


def charts(draw: Callable[[Layout], str]) -> str:
    """The chart in both layouts, each in its own box; the page's CSS shows the one that fits the window."""
    drawn = [(layout, draw(layout)) for layout in LAYOUTS]
    return "\n".join(f'<div class="chart {layout.name}">{svg}</div>' for layout, svg in drawn if svg)


def split_chart(table: SplitTable, colors: dict[str, str], layout: Layout = WIDE) -> str:
    """Acc@0.5 of every row of a split, with the 95 % CI of the re-scored ones."""
    rows = [r for r in table.rows if r.value is not None]
    if not rows:
        return ""
    row_h, top = 24 + layout.label_h, 10
    x0, x1 = layout.x0, layout.x1
    height = top + row_h * len(rows) + 30
    scale = (x1 - x0) / 100.0
    digits = column_digits([(r.value, r.reported) for r in rows])  # one precision, as in the split's table
    method = names_of(r.ci_method for r in rows if r.ci is not None)  # as stored with the results
    title = f"Acc@0.5 with 95 % CI ({method}), {table.dataset} {table.split}"
    out = _svg_open(title, layout.width, height)
    out += _axis(x0, x1, top, top + row_h * len(rows), 0, 100)
    for index, row in enumerate(rows):
        y = top + row_h * index + layout.label_h + (row_h - layout.label_h) / 2
        color = colors.get(row.entry.id, PALETTE[0])
        label = _cut(row.entry.name + (" (reported)" if row.reported else ""), layout.max_label)
        value_text = format_value(row.value, row.reported, digits)
        detail = value_text if row.ci is None else f"{value_text} [{row.ci[0]:.2f}, {row.ci[1]:.2f}]"
        out.append(f"<g><title>{h(row.entry.name)}: {h(detail)}</title>")
        if layout.label_h:
            label_y = top + row_h * index + layout.label_h - 2
            out.append(f'<text x="{layout.label_x}" y="{label_y:.1f}">{h(label)}</text>')
            out.append(f'<text x="{x1}" y="{label_y:.1f}" text-anchor="end">{h(value_text)}</text>')
        else:
            out.append(f'<text x="{layout.label_x}" y="{y + 4:.1f}" text-anchor="end">{h(label)}</text>')
        if row.ci is not None:
            out.append(_ci_line(x0, scale, 0, row.ci, y, color))
        out.append(_point(x0 + (row.value or 0) * scale, y, color, row.reported))
        out.append("</g>")
    out.append("</svg>")
    return "\n".join(out)


def breakdown_chart(item: Breakdown, colors: dict[str, str], layout: Layout = WIDE) -> str:
    """Acc@0.5 with its 95 % CI per bucket and re-scored method, with a legend."""
    if not item.rows:
        return ""
    row_h, group_gap, top = 14, 12, 10
    x0, x1 = layout.x0, layout.x1
    methods = len(item.rows)
    group_h = layout.label_h + methods * row_h + group_gap
    height = top + group_h * len(item.buckets) + 30 + 18 * methods
    scale = (x1 - x0) / 100.0
    method = names_of(c.ci_method for _, cells in item.rows for c in cells.values() if c.ci is not None)
    dimension = DIMENSION_LABELS.get(item.dimension, item.dimension)
    title = f"Acc@0.5 with 95 % CI ({method}) per {dimension}, {item.dataset} {item.split}"
    out = _svg_open(title, layout.width, height)
    plot_bottom = top + group_h * len(item.buckets)
    out += _axis(x0, x1, top, plot_bottom, 0, 100)
    for g, bucket in enumerate(item.buckets):
        y_group = top + g * group_h + layout.label_h
        label = h(_cut(f"{bucket} (n={item.bucket_n[bucket]})", layout.max_label))
        if layout.label_h:
            out.append(f'<text x="{layout.label_x}" y="{y_group - 3:.1f}">{label}</text>')
        else:
            centre = y_group + methods * row_h / 2
            out.append(f'<text x="{layout.label_x}" y="{centre + 4:.1f}" text-anchor="end">{label}</text>')
        for m, (entry, cells) in enumerate(item.rows):
            cell = cells[bucket]
            if cell.value is None:
                continue
            y = y_group + m * row_h + row_h / 2
            color = colors.get(entry.id, PALETTE[0])
            ci = "" if cell.ci is None else f" [{cell.ci[0]:.2f}, {cell.ci[1]:.2f}]"
            out.append(f"<g><title>{h(entry.name)}, {h(bucket)}: {format_value(cell.value)}{ci}</title>")
            if cell.ci is not None:
                out.append(_ci_line(x0, scale, 0, cell.ci, y, color))
            out.append(_point(x0 + cell.value * scale, y, color, False))
            out.append("</g>")
    for m, (entry, _) in enumerate(item.rows):  # legend
        y = plot_bottom + 34 + 18 * m
        color = colors.get(entry.id, PALETTE[0])
        out.append(f'<circle cx="{x0 + 6}" cy="{y - 4}" r="4.5" fill="{color}"/>')
        out.append(f'<text x="{x0 + 16}" y="{y}">{h(_cut(entry.name, layout.max_label + 10))}</text>')
    out.append("</svg>")
    return "\n".join(out)
