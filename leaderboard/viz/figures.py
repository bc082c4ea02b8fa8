"""N x M grids of samples, ready for a paper figure (PNG and PDF at a stated DPI).

    chosen = select_samples(samples.frame, "worst", n=8)
    result = render_grid(chosen, images="Talk2Car-Slim", out_dir="figs", rows=2, cols=4, dpi=300)
    result.files        # [figs/figure.png, figs/figure.pdf, figs/figure.json]
    result.missing      # MissingImages: samples skipped because their image was not found

Each panel is the image with the ground truth (red) and the prediction (green), and below it the
expression, the IoU with hit or miss (and the error kind of a miss) and, optionally, the candidate
boxes with their ids, the chosen id and the method's reasoning. Every panel has the same size and
the same fonts (DejaVu Sans, TrueType-embedded in the PDF so journals accept it); a grid holds
``rows x cols`` panels, more samples go on further pages (``figure-1``, ``figure-2``, ...).
``figure.json`` lists the samples of each panel, so a figure can be reproduced and cited.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from leaderboard.viz.drawing import FONT_FAMILY, PanelStyle, caption_lines, draw_boxes, panel_region
from leaderboard.viz.images import MissingImages, check_images_root, load_region, readable, resolve_image
from llmrg_data.errors import InputError

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.typing import RcKeyType

FORMATS = ("png", "pdf", "svg")
MARGIN_IN = 0.04
GAP_X_IN = 0.08
GAP_Y_IN = 0.06
LINE_SPACING = 1.25


@dataclass
class FigureResult:
    """What :func:`render_grid` wrote."""

    files: list[Path] = field(default_factory=list)
    pages: list[list[str]] = field(default_factory=list)  # sample ids per page, in panel order
    missing: MissingImages = field(default_factory=MissingImages)
    manifest: Path | None = None


def _letters(index: int) -> str:
    letters = ""
    index += 1
    while index:
        index, rest = divmod(index - 1, 26)
        letters = chr(ord("a") + rest) + letters
    return letters


def render_grid(
    samples: pd.DataFrame,
    images: str | Path,
    out_dir: str | Path,
    rows: int | None = None,
    cols: int = 4,
    dpi: int = 300,
    formats: tuple[str, ...] | list[str] = ("png", "pdf"),
    name: str = "figure",
    style: PanelStyle | None = None,
    panel_width: float = 1.7,
    compare: bool | None = None,
    manifest_extra: dict[str, Any] | None = None,
) -> FigureResult:
    """Draw ``samples`` (rows of a samples frame, in panel order) as grids of ``rows x cols`` panels.

    ``panel_width`` is in inches (a two-column paper's text is about 7 in wide); ``rows`` defaults
    to as many as the samples need. Samples whose image is missing are skipped and counted in
    ``result.missing``; if none is left, :class:`InputError` says where the images were looked for.
    ``compare`` (default: whether ``samples`` has B's ``pred_box_b``) draws B's box and both results.
    """
    style = style or PanelStyle()
    if compare is None:
        compare = "pred_box_b" in samples.columns
    out_dir = Path(out_dir)
    root = check_images_root(images)
    formats = list(dict.fromkeys(f.lower().lstrip(".") for f in formats))
    bad = [f for f in formats if f not in FORMATS]
    if bad or not formats:
        raise InputError(None, f"figure format(s) {bad or formats} not supported (use {', '.join(FORMATS)})")
    if cols < 1 or (rows is not None and rows < 1):
        raise InputError(None, f"a grid needs at least 1 row and 1 column, got {rows}x{cols}")
    if not 20 <= dpi <= 2400:
        raise InputError(None, f"dpi {dpi} is outside 20..2400")
    if not 0.5 <= panel_width <= 20:
        raise InputError(None, f"panel width {panel_width} in is outside 0.5..20")
    if samples.empty:
        raise InputError(None, "no samples to draw (the selection is empty)")

    result = FigureResult(missing=MissingImages(root=root))
    records = samples.to_dict("records")
    found: list[tuple[dict[str, Any], Path]] = []
    for row in records:
        path = resolve_image(root, row.get("image_path"))
        if path is None:
            result.missing.add(str(row["sample_id"]), row.get("image_path"))
        elif not readable(path):
            result.missing.add(str(row["sample_id"]), row.get("image_path"), "unreadable")
        else:
            found.append((row, path))
    if not found:
        raise InputError(root, f"none of the {len(records)} selected samples' images is here ({result.missing.line()})")

    first = found[0][0]
    aspect = float(first["image_height"]) / float(first["image_width"])
    width_pt = panel_width * 72.0 * 0.98
    captions = [
        caption_lines(row, style, width_pt, _letters(index) if style.letters else "", compare)
        for index, (row, _) in enumerate(found)
    ]
    n_lines = max(len(lines) for lines in captions)  # every panel reserves the same caption height
    per_page = (rows or math.ceil(len(found) / cols)) * cols
    pages = [found[i : i + per_page] for i in range(0, len(found), per_page)]
    max_width = max(64, math.ceil(panel_width * dpi))
    manifest_pages = []
    panel_index = 0
    for page_number, page in enumerate(pages, start=1):
        stem = name if len(pages) == 1 else f"{name}-{page_number}"
        page_rows = rows or math.ceil(len(page) / cols)
        if len(pages) == 1:
            page_rows = min(page_rows, math.ceil(len(page) / cols))
        files, panels = _render_page(
            page,
            captions[panel_index : panel_index + len(page)],
            n_lines,
            out_dir,
            stem,
            page_rows,
            cols,
            dpi,
            formats,
            style,
            panel_width,
            aspect,
            max_width,
            compare,
            panel_index,
        )
        panel_index += len(page)
        result.files.extend(files)
        result.pages.append([str(row["sample_id"]) for row, _ in page])
        manifest_pages.append({"files": [f.name for f in files], "panels": panels})

    from llmrg_data import __version__
    from llmrg_data.fileio import write_json_atomic

    manifest = {
        "toolkit_version": __version__,
        "dpi": dpi,
        "grid": [rows, cols],
        "panel_width_in": panel_width,
        "font": {"family": FONT_FAMILY, "size": style.font_size},
        "colors": {"ground_truth": "red", "prediction": "green", "second_prediction": "blue (dashed)"},
        "images": str(root),
        "missing_images": result.missing.to_dict(),
        "pages": manifest_pages,
        **(manifest_extra or {}),
    }
    result.manifest = out_dir / f"{name}.json"
    write_json_atomic(result.manifest, manifest)
    result.files.append(result.manifest)
    return result


def _panel_record(row: dict[str, Any], path: Path, letter: str) -> dict[str, Any]:
    from leaderboard.viz.kinds import as_box

    iou = row.get("iou")
    record = {
        "panel": letter,
        "sample_id": str(row["sample_id"]),
        "expression": row.get("expression"),
        "image": str(path),
        "iou": None if iou is None or (isinstance(iou, float) and math.isnan(iou)) else round(float(iou), 6),
        "hit": bool(row.get("hit")),
        "error_kind": row.get("error_kind"),
        "pred_box": as_box(row.get("pred_box")),
        "target_box": as_box(row.get("target_box")),
    }
    if row.get("group"):
        record["group"] = row["group"]
    if "hit_b" in row:
        record["iou_b"] = None if row.get("iou_b") is None else round(float(row["iou_b"]), 6)
        record["hit_b"] = bool(row.get("hit_b"))
    return record


def _render_page(
    page: list[tuple[dict[str, Any], Path]],
    captions: list[list[tuple[str, str]]],
    n_lines: int,
    out_dir: Path,
    stem: str,
    rows: int,
    cols: int,
    dpi: int,
    formats: list[str],
    style: PanelStyle,
    panel_width: float,
    aspect: float,
    max_width: int,
    compare: bool,
    first_index: int,
) -> tuple[list[Path], list[dict[str, Any]]]:
    import matplotlib
    from matplotlib.figure import Figure

    from llmrg_data.fileio import atomic_path

    line_in = style.font_size * LINE_SPACING / 72.0
    caption_in = n_lines * line_in + 0.03
    image_in = panel_width * aspect
    cell_h = image_in + caption_in
    fig_w = 2 * MARGIN_IN + cols * panel_width + (cols - 1) * GAP_X_IN
    fig_h = 2 * MARGIN_IN + rows * cell_h + (rows - 1) * GAP_Y_IN
    rc: dict[RcKeyType, Any] = {
        "font.family": "sans-serif",
        "font.sans-serif": [FONT_FAMILY],
        "font.size": style.font_size,
        "pdf.fonttype": 42,
        "ps.fonttype": 42,
        "svg.fonttype": "none",
        "figure.dpi": dpi,
        "savefig.dpi": dpi,
    }
    panels = []
    with matplotlib.rc_context(rc):
        fig = Figure(figsize=(fig_w, fig_h), dpi=dpi)  # no pyplot: no global state, no GUI backend
        try:
            for index, (row, path) in enumerate(page):
                r, c = divmod(index, cols)
                left = MARGIN_IN + c * (panel_width + GAP_X_IN)
                top = MARGIN_IN + r * (cell_h + GAP_Y_IN)
                ax = fig.add_axes((left / fig_w, 1 - (top + image_in) / fig_h, panel_width / fig_w, image_in / fig_h))
                region = panel_region(row, style.crop_margin, aspect)
                size = (int(row["image_width"]), int(row["image_height"]))
                pixels, cut = load_region(path, region, max_width, size)
                x0, y0, x1, y1 = cut
                ax.imshow(pixels, extent=(x0, x1, y1, y0), interpolation="antialiased", aspect="auto")
                ax.set_xlim(region[0], region[2])
                ax.set_ylim(region[3], region[1])
                ax.set_axis_off()
                draw_boxes(ax, row, style, compare)
                letter = _letters(first_index + index)
                text_top = top + image_in + 0.02
                for number, (text, weight) in enumerate(captions[index]):
                    y = 1 - (text_top + number * line_in) / fig_h
                    fig.text(
                        left / fig_w,
                        y,
                        text,
                        fontsize=style.font_size,
                        fontweight="bold" if weight == "bold" else "normal",
                        fontstyle="italic" if weight == "italic" else "normal",
                        va="top",
                        ha="left",
                    )
                panels.append(_panel_record(row, path, letter))
            files = []
            for fmt in formats:
                target = out_dir / f"{stem}.{fmt}"
                metadata: dict[str, Any] = {"Creator": "llmrg-data"}
                if fmt == "pdf":
                    metadata["CreationDate"] = None
                with atomic_path(target) as tmp:
                    fig.savefig(tmp, format=fmt, dpi=dpi, metadata=metadata)
                files.append(target)
        finally:
            fig.clear()
    return files, panels
