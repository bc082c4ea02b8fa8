"""booktabs tables ready to paste into a paper, in the layout of a two-column paper or across it.

    fragments = render_latex(view, versions)       # tables only: \\input{tables.tex} (preamble: docs/leaderboard.md)
    fragments = render_latex(view, versions, ci="pm")   # values with the 95 % CI: "43.51" over "±2.04" ("brackets": [lo, hi])
    fragments = render_latex(view, versions, layout="double")   # table* floats spanning both columns
    document = latex_document(fragments)           # a standalone document that pdflatex compiles

Per dataset a "Method | val | test | Rule" table (Acc@0.5 in %, like the LLM-RG paper's results
table) and per split a breakdown by expression type, the caption above each table. Re-scored rows
come first: the best value is bold and the values not significantly worse than it (the stored paired
test) are underlined. Reported rows follow in their own block, marked with a dagger and their rule;
bold marks the best reported value among the rows counted under the same rule, and they are never
underlined (no significance test exists for them). Inside a block, rows with the same splits form a
group sorted by its last split's Acc@0.5; each column has one precision; the caption names the
interval and the test that were stored and explains only the marks the table shows.

Layouts (``layout``), both for every ``ci`` style (docs/leaderboard.md, "LaTeX tables in a paper"):

- ``single`` (default): every table fits ``\\columnwidth`` of a two-column paper (IEEEtran conference:
  252 pt). Each table is a ``tabularx`` of the column's width in ``\\small`` whose Method (and Rule)
  column wraps; an interval is set in ``\\scriptsize`` on a line under its value; a breakdown with
  more than :data:`SINGLE_BUCKETS` buckets is split into stacked parts of at most that many columns.
- ``double``: ``table*`` floats spanning both columns, each table at its natural width (intervals
  under their values too, so that seven buckets with ``[lo, hi]`` fit 516 pt).
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable

from evaluators.intervals import MIN_CLUSTERS, interval_phrase, paired_test_phrase
from leaderboard.escape import LatexError, latex_text, one_line
from leaderboard.formatting import DIMENSION_LABELS, column_digits, dataset_name, format_value, short_rule
from leaderboard.records import ENTRY_FILE
from leaderboard.tables import BoardView, Breakdown, Cell, MethodRow, MethodTable

DAGGER = r"$^\dagger$"
CI_STYLES = ("pm", "brackets")
LAYOUTS = ("single", "double")
# At most this many bucket columns per part of a breakdown in a single column, by --ci style: with
# Talk2Car's expression types that leaves the Method column about 90 pt of IEEEtran's 252 pt
# (tests/leaderboard/test_leaderboard_latex.py compiles every layout and style and fails on any overfull line).
SINGLE_BUCKETS = {None: 4, "pm": 4, "brackets": 3}
FEW_FRAMES = r"$^\ddagger$"  # a value whose interval comes from fewer than MIN_CLUSTERS frames
PREAMBLE = (
    "\\usepackage[T1]{fontenc}\n\\usepackage{lmodern}\n\\usepackage[utf8]{inputenc}\n"
    "\\usepackage{booktabs}\n\\usepackage{tabularx}\n"
)


def check_ci_style(ci: str | None) -> str | None:
    """``None``, ``"pm"`` (value ± half-width) or ``"brackets"`` (value [lo, hi]); anything else is an InputError."""
    if ci is not None and ci not in CI_STYLES:
        from llmrg_data.errors import InputError

        raise InputError(None, f"ci={ci!r} must be one of {', '.join(CI_STYLES)} (or None for no intervals)")
    return ci


def check_layout(layout: str) -> str:
    """``"single"`` (tables fit one column of a two-column paper) or ``"double"`` (``table*``); else an InputError."""
    if layout not in LAYOUTS:
        from llmrg_data.errors import InputError

        raise InputError(None, f"latex_layout={layout!r} must be one of {', '.join(LAYOUTS)}")
    return layout


def latex_rule(rule: str) -> str:
    """A rule string in LaTeX: ``official: IoU > 0.5`` -> ``IoU $>$ 0.5``, ``>=`` -> ``$\\geq$``."""
    text = short_rule(rule)
    text = text.replace(">=", "\u2265").replace("<=", "\u2264")
    return latex_text(text).replace(r"\textgreater{}", "$>$").replace(r"\textless{}", "$<$")


def check_latex_names(view: BoardView) -> None:
    """Every entry text the tables print must have a pdflatex form: else an InputError naming the entry file."""
    from llmrg_data.errors import InputError

    for entry in view.board.entries:
        texts = [("name", entry.name)] + [("rule", item.rule) for item in entry.reported]
        for field_name, text in texts:
            try:
                latex_text(text) if field_name == "name" else latex_rule(text)
            except LatexError as error:
                raise InputError(entry.path / ENTRY_FILE, f"{field_name} {text!r}: {error}", record=entry.id) from None


def _label(*parts: str) -> str:
    return "tab:" + "-".join(p.replace("_", "-").replace(".", "-") for p in parts)


def _cell(cell: Cell | None, digits: int | None = None, ci: str | None = None, star: bool = False) -> str:
    """A value with its marks; with ``ci``, its interval in small type on a line under it."""
    if cell is None or cell.value is None:
        return "--"
    text = format_value(cell.value, cell.reported, digits)
    if cell.underline:
        text = rf"\underline{{{text}}}"
    if cell.bold:
        text = rf"\textbf{{{text}}}"
    text += ("*" if star else "") + (FEW_FRAMES if cell.few_frames else "")
    if ci and cell.ci is not None:
        d = 2 if digits is None else digits
        lo, hi = cell.ci
        interval = f"$\\pm${(hi - lo) / 2:.{d}f}" if ci == "pm" else f"[{lo:.{d}f}, {hi:.{d}f}]"
        text = rf"\begin{{tabular}}[t]{{@{{}}r@{{}}}}{text}\\{{\scriptsize {interval}}}\end{{tabular}}"
    return text


_BREAK_AFTER = re.compile(r"(?<=[/)\]>_.:;|&+=-])(?=\S)")


def _name(text: str) -> str:
    """A name for a wrapping column: escaped, with a break allowed after its punctuation (a long
    ``a/b_c`` or URL-like name wraps instead of overflowing) and its first word hyphenable."""
    pieces = _BREAK_AFTER.split(one_line(text))
    return r"\hspace{0pt}" + r"\allowbreak{}".join(latex_text(piece) for piece in pieces)


def _marks(cells: list[Cell]) -> tuple[bool, bool]:
    """Whether any cell is bold, and whether any is underlined."""
    return any(c.bold for c in cells), any(c.underline for c in cells)


def _float(layout: str, caption: str, label: str, tables: list[str]) -> list[str]:
    """A ``table`` (``table*`` for ``double``) float: the caption above its tables (IEEE and CVPR style)."""
    env = "table" if layout == "single" else "table*"
    lines = [rf"\begin{{{env}}}[t]", r"\centering", rf"\caption{{{caption}}}", rf"\label{{{label}}}", r"\small"]
    if layout == "single":
        lines.append(r"\setlength{\tabcolsep}{4pt}")
    for index, table in enumerate(tables):
        if index:
            lines.append(r"\par\medskip")
        lines.append(table)
    lines.append(rf"\end{{{env}}}")
    return lines


# Column letters of _tabular: W/V the wide/narrow text columns of a method table, Y a breakdown's Method column.
_WRAPPING = {
    "W": r">{\raggedright\arraybackslash\hsize=1.4\hsize}X",
    "V": r">{\raggedright\arraybackslash\hsize=0.6\hsize}X",
    "Y": r">{\raggedright\arraybackslash}X",
}


def _tabular(layout: str, columns: str, rows: list[str]) -> str:
    """A table of ``columns`` (``W``, ``V``, ``Y``: text columns that wrap): a tabularx of the column's width
    (``single``) or a tabular at its natural width with those columns left-aligned (``double``)."""
    if layout == "single":
        spec = "".join(_WRAPPING.get(c, c) for c in columns)
        begin, end = rf"\begin{{tabularx}}{{\columnwidth}}{{@{{}}{spec}@{{}}}}", r"\end{tabularx}"
    else:
        spec = "".join("l" if c in _WRAPPING else c for c in columns)
        begin, end = rf"\begin{{tabular}}{{@{{}}{spec}@{{}}}}", r"\end{tabular}"
    return "\n".join([begin, r"\toprule", *rows, r"\bottomrule", end])


def _method_table(table: MethodTable, versions: dict[str, str], ci: str | None, layout: str) -> str:
    splits = table.splits
    ncols = len(splits) + 2
    rescored = [r for r in table.rows if not r.reported]
    reported = [r for r in table.rows if r.reported]
    digits = {s: column_digits([(r.cells[s].value, r.reported) for r in table.rows if s in r.cells]) for s in splits}
    name = latex_text(dataset_name(table.dataset))
    head = " & ".join(["Method", *(latex_text(s.capitalize()) for s in splits), "Rule"])
    rows = [head + r" \\"]

    def block(block_rows: list[MethodRow], mark: str) -> None:
        group = None
        for row in block_rows:
            if group is not None and row.group != group:
                rows.append(r"\addlinespace")  # rows with other splits: their own group, sorted apart
            group = row.group
            cells = [_cell(row.cells.get(split), digits[split], ci) for split in splits]
            rule = "; ".join(latex_rule(r) for r in row.rules)
            rows.append(" & ".join([_name(row.entry.name) + mark, *cells, rule]) + r" \\")

    if rescored:
        rows.append(r"\midrule")
        scorer = latex_text(versions.get("scorer_version", "?"))
        rows.append(rf"\multicolumn{{{ncols}}}{{@{{}}l}}{{\emph{{Re-scored (llmrg-data scorer {scorer})}}}} \\")
        block(rescored, "")
    if reported:
        rows.append(r"\midrule")
        rows.append(rf"\multicolumn{{{ncols}}}{{@{{}}l}}{{\emph{{Reported{DAGGER} (as published)}}}} \\")
        block(reported, DAGGER)
    columns = "W" + "r" * len(splits) + "V"
    lines = [f"% {name}: Acc@0.5 per split. Generated by llmrg-data leaderboard build (layout {layout})."]
    caption = _method_caption(table, name, ci)
    lines += _float(layout, caption, _label(table.dataset, "results"), [_tabular(layout, columns, rows)])
    return "\n".join(lines)


def _interval_sentence(cells: Iterable[Cell], ci: str) -> str:
    """The caption's sentence on the intervals, naming the stored method."""
    what = r"$\pm$ half the width of its" if ci == "pm" else "its"
    phrase = latex_text(interval_phrase(c.ci_method for c in cells if c.ci is not None and c.value is not None))
    return f"Small numbers under a value: {what} {phrase}."


def _underline_sentence(tests: Iterable[str | None]) -> str:
    return rf"not significantly worse ({latex_text(paired_test_phrase(tests))}, 5\% level)"


def _method_caption(table: MethodTable, name: str, ci: str | None) -> str:
    """The caption: what the numbers are, then only the marks that appear in the table."""
    rescored = [c for r in table.rows if not r.reported for c in r.cells.values()]
    reported = [c for r in table.rows if r.reported for c in r.cells.values()]
    bold, underline = _marks(rescored)
    parts = [rf"Acc@0.5 (\%) on {name}."]
    if bold or underline:
        marks = []
        if bold:
            marks.append(r"\textbf{bold} is the best value")
        if underline:
            marks.append(r"\underline{underlined} values are " + _underline_sentence(table.test_methods))
        parts.append("Re-scored rows: " + ", ".join(marks) + ".")
    if ci and any(c.ci is not None for c in rescored):
        parts.append(_interval_sentence(rescored, ci))
    if any(c.few_frames for c in rescored):
        parts.append(rf"{FEW_FRAMES}Interval from fewer than {MIN_CLUSTERS} frames: rough.")
    if reported:
        parts.append(rf"{DAGGER}Reported: numbers as published, without confidence intervals or significance tests.")
        if any(c.bold for c in reported):
            parts.append("Bold marks the best reported value among rows counted under the same rule.")
    if len({short_rule(rule) for r in table.rows for rule in r.rules}) > 1:
        parts.append("The Rule column says how a hit was counted.")
    return " ".join(parts)


def _parts(buckets: list[str], layout: str, ci: str | None) -> list[list[str]]:
    """The buckets in balanced parts of at most SINGLE_BUCKETS columns (``single``), or all in one (``double``)."""
    most = SINGLE_BUCKETS[ci]
    if layout == "double" or len(buckets) <= most:
        return [buckets]
    count = math.ceil(len(buckets) / most)
    size = math.ceil(len(buckets) / count)
    return [buckets[i : i + size] for i in range(0, len(buckets), size)]


def _breakdown_table(item: Breakdown, ci: str | None, layout: str) -> str:
    label = DIMENSION_LABELS.get(item.dimension, item.dimension)
    name = latex_text(dataset_name(item.dataset))
    tables = []
    for buckets in _parts(item.buckets, layout, ci):
        rows = [
            " & ".join(["Method", *(latex_text(b) for b in buckets)]) + r" \\",
            " & ".join([r"\emph{n}", *(str(item.bucket_n[b]) for b in buckets)]) + r" \\",
            r"\midrule",
        ]
        for entry, cells in item.rows:
            values = [_cell(cells[b], 2, ci, star=cells[b].small_n and cells[b].value is not None) for b in buckets]
            rows.append(" & ".join([_name(entry.name), *values]) + r" \\")
        tables.append(_tabular(layout, "Y" + "r" * len(buckets), rows))
    cells_all = [cells[b] for _, cells in item.rows for b in item.buckets]
    bold, underline = _marks(cells_all)
    parts = [rf"Acc@0.5 (\%) by {latex_text(label)} on {name} {latex_text(item.split)} (re-scored entries)."]
    if bold:
        parts.append(r"\textbf{Bold}: best per column.")
    if underline:
        parts.append(r"\underline{Underlined}: " + _underline_sentence([item.test_method]) + ".")
    elif bold and not item.significance:
        parts.append("No per-bucket significance test was stored.")
    if ci and any(c.ci is not None and c.value is not None for c in cells_all):
        parts.append(_interval_sentence(cells_all, ci))
    if any(c.small_n and c.value is not None for c in cells_all):
        parts.append("* marks buckets with few samples.")
    if any(c.few_frames for c in cells_all):
        parts.append(rf"{FEW_FRAMES}Interval from fewer than {MIN_CLUSTERS} frames: rough.")
    lines = [f"% {name} {latex_text(item.split)}: Acc@0.5 by {latex_text(label)}."]
    lines += _float(layout, " ".join(parts), _label(item.dataset, item.split, item.dimension), tables)
    return "\n".join(lines)


def render_latex(view: BoardView, versions: dict[str, str], ci: str | None = None, layout: str = "single") -> str:
    """Every table of the board as LaTeX fragments (one float each); ``ci``: None, "pm" or "brackets";
    ``layout``: "single" (each fits a column of a two-column paper) or "double" (``table*``).
    A name without a pdflatex form is an InputError naming its entry (:func:`check_latex_names`)."""
    check_ci_style(ci)
    check_layout(layout)
    check_latex_names(view)
    parts = [
        "% Tables generated by `llmrg-data leaderboard build`. In your preamble (docs/leaderboard.md):",
        *(f"%   {line}" for line in PREAMBLE.splitlines()),
        f"% Board: {latex_comment(view.board.config.title)}; toolkit {latex_text(versions.get('toolkit_version', '?'))}, "
        f"scorer {latex_text(versions.get('scorer_version', '?'))}, "
        f"taxonomy {latex_text(versions.get('taxonomy_version', '?'))}.",
    ]
    for dataset in view.board.datasets():
        parts.append(_method_table(view.method_tables[dataset], versions, ci, layout))
    for (_dataset, _split, dimension), item in view.breakdowns.items():
        if dimension == "expression_type" and item.rows:
            parts.append(_breakdown_table(item, ci, layout))
    return "\n\n".join(parts) + "\n"


def latex_comment(text: object) -> str:
    """``text`` for a LaTeX comment line: one line (a comment ends at the line's end; any character may follow)."""
    return one_line(text)


def latex_document(fragments: str) -> str:
    """A standalone document around ``fragments`` (compiles with pdflatex; needs booktabs, tabularx and lmodern).

    T1 encoding needs ``lmodern``: without it pdflatex falls back to bitmap (Type 3) EC fonts, which
    paper submission checkers reject; with it every font is an embedded Type 1 font.
    """
    return (
        "\\documentclass{article}\n" + PREAMBLE + "\\usepackage[margin=2cm]{geometry}\n"
        "\\begin{document}\n" + fragments + "\\end{document}\n"
    )
