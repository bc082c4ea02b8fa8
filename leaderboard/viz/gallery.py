"""The error gallery: one static HTML page of a method's misses, grouped and counted.

    index = build_gallery("runs/llm-rg.jsonl", "prepared/talk2car/val.parquet", "Talk2Car-Slim", "gallery")
    # gallery/index.html        the page (inline CSS, no script, no network; works from file://)
    # gallery/thumbs/<id>.jpg   one thumbnail per shown miss: the boxes' surroundings, GT red, prediction green
    # gallery/frames/<id>.jpg   the whole frame with the boxes, linked from the thumbnail
    index = build_gallery(..., embed=True)   # thumbnails inlined as data: URIs, one self-contained file

The page counts the misses by error kind (parse failure, wrong object chosen, no candidate matched
the target, right object with a loose box; see :mod:`leaderboard.viz.kinds`) and by expression type
(the scorer's tags), with a table of kind x type, then shows the misses of each group (at most
``max_per_group`` per group, a seeded random choice; the counts are always of all of them).
Samples whose image is missing are counted, listed (the first few) and get no card.
:func:`render_gallery` does the same from a :class:`~leaderboard.viz.samples.SampleSet` in memory.
"""

from __future__ import annotations

import base64
import hashlib
import io
import math
import re
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING, Any

from leaderboard.viz.drawing import GT_COLOR, PRED_COLOR, draw_thumbnail, panel_region
from leaderboard.viz.images import MissingImages, check_images_root, open_rgb, resolve_image
from leaderboard.viz.kinds import ERROR_KINDS, is_missing
from leaderboard.viz.selection import UNTAGGED

if TYPE_CHECKING:
    import pandas as pd

    from leaderboard.viz.samples import SampleSet

INDEX = "index.html"
FRAME_WIDTH = 960
_SAFE_ID = re.compile(r"^[A-Za-z0-9_.-]{1,100}$")

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,"DejaVu Sans",sans-serif;margin:1.5rem auto;max-width:1400px;
padding:0 1rem;color:#1b1b1b;background:#fff}
h1{font-size:1.5rem;margin:.2rem 0}h2{font-size:1.15rem;margin:1.6rem 0 .4rem;border-bottom:1px solid #ddd}
.meta{color:#555;font-size:.85rem}.warn{background:#fff4e5;border-left:4px solid #f0a000;padding:.4rem .7rem}
table{border-collapse:collapse;font-size:.85rem;margin:.4rem 0}td,th{border:1px solid #ddd;padding:.2rem .5rem;
text-align:right}th:first-child,td:first-child{text-align:left}thead th{background:#f4f4f4}
.grid{display:grid;grid-template-columns:repeat(auto-fill,minmax(250px,1fr));gap:.7rem}
figure{margin:0;border:1px solid #ddd;border-radius:4px;overflow:hidden;background:#fafafa}
figure img{display:block;width:100%;height:auto}figcaption{padding:.35rem .5rem;font-size:.8rem;line-height:1.3}
figcaption q{font-style:italic}code{font-size:.72rem;color:#666;word-break:break-all}
.kind{display:inline-block;padding:0 .35rem;border-radius:3px;color:#fff;font-size:.72rem}
.k-parse_failure{background:#7b1fa2}.k-wrong_object{background:#c62828}.k-no_candidate_matched{background:#ef6c00}
.k-loose_box{background:#2e7d32}.legend span{font-weight:600}nav a{margin-right:.8rem}
details{margin-top:.2rem}summary{cursor:pointer;color:#444}pre{white-space:pre-wrap;font-size:.72rem;margin:.2rem 0}
"""


def _e(value: Any) -> str:
    from leaderboard.escape import html_text

    return html_text("" if value is None else value)


def file_stem(sample_id: str) -> str:
    """A file name for a sample's pictures: the id itself when it is plain, else its sha1."""
    return sample_id if _SAFE_ID.match(sample_id) else hashlib.sha1(sample_id.encode()).hexdigest()


def _anchor(prefix: str, name: str) -> str:
    return f"{prefix}-" + re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")


def _pct(part: int, whole: int) -> str:
    return "–" if whole == 0 else f"{100.0 * part / whole:.1f}"


def build_gallery(
    pred: str | Path,
    data: str | Path,
    images: str | Path,
    out_dir: str | Path,
    rule: str = "paper",
    name: str | None = None,
    embed: bool = False,
    max_per_group: int = 60,
    thumb_width: int = 320,
    seed: int = 0,
    tags_column: str | None = None,
    home: str | None = None,
) -> Path:
    """Score ``pred`` on ``data`` and write the error gallery into ``out_dir``; returns ``out_dir/index.html``.

    ``images`` is the Talk2Car-Slim root (or its ``images/``) or a nuScenes root; ``home`` is an
    optional relative link shown at the top (e.g. ``"../index.html"`` back to a leaderboard page).
    """
    from leaderboard.viz.samples import load_samples

    samples = load_samples(pred, data, rule=rule, tags_column=tags_column, name=name)
    return render_gallery(samples, images, out_dir, embed, max_per_group, thumb_width, seed, home).index


class GalleryResult:
    """What :func:`render_gallery` wrote: the page, the pictures and the samples whose image was missing."""

    def __init__(self, index: Path, pictures: list[Path], missing: MissingImages, counts: dict[str, int]) -> None:
        self.index = index
        self.pictures = pictures
        self.missing = missing
        self.counts = counts


def _choose(frame: pd.DataFrame, limit: int, seed: int) -> list[int]:
    import numpy as np

    positions = list(range(len(frame)))
    if len(positions) <= limit:
        return positions
    chosen = np.random.default_rng(seed).choice(len(positions), size=limit, replace=False)
    return sorted(int(c) for c in chosen)


def render_gallery(
    samples: SampleSet,
    images: str | Path,
    out_dir: str | Path,
    embed: bool = False,
    max_per_group: int = 60,
    thumb_width: int = 320,
    seed: int = 0,
    home: str | None = None,
) -> GalleryResult:
    """Write the gallery of ``samples`` (a joined samples frame and its report) into ``out_dir``."""
    from llmrg_data.errors import InputError
    from llmrg_data.fileio import atomic_path, write_text_atomic

    if max_per_group < 1:
        raise InputError(None, f"max_per_group must be at least 1, got {max_per_group}")
    if not 64 <= thumb_width <= 2048:
        raise InputError(None, f"thumbnail width {thumb_width} is outside 64..2048")
    root = check_images_root(images)
    out_dir = Path(out_dir)
    frame = samples.frame
    misses = frame[~frame["hit"] & frame["error_kind"].notna()].reset_index(drop=True)
    type_lists = [list(t) or [UNTAGGED] for t in misses["tags"]]

    # Which misses get a card: up to max_per_group per kind and per type.
    by_kind: dict[str, list[int]] = {kind: [] for kind in ERROR_KINDS}
    by_type: dict[str, list[int]] = {}
    for position, (kind, types) in enumerate(zip(misses["error_kind"], type_lists)):
        by_kind[kind].append(position)
        for tag in types:
            by_type.setdefault(tag, []).append(position)
    shown_kind = {k: [v[i] for i in _choose(misses.iloc[v], max_per_group, seed)] for k, v in by_kind.items() if v}
    shown_type = {t: [v[i] for i in _choose(misses.iloc[v], max_per_group, seed)] for t, v in by_type.items()}
    wanted = sorted({p for group in (*shown_kind.values(), *shown_type.values()) for p in group})

    missing = MissingImages(root=root)
    pictures: list[Path] = []
    thumbs: dict[int, str] = {}
    frames: dict[int, str] = {}
    records = misses.to_dict("records")
    for position in wanted:
        row = records[position]
        path = resolve_image(root, row.get("image_path"))
        if path is None:
            missing.add(str(row["sample_id"]), row.get("image_path"))
            continue
        try:
            image = open_rgb(path)
        except InputError:
            missing.add(str(row["sample_id"]), row.get("image_path"), "unreadable")
            continue
        size = (int(row["image_width"]), int(row["image_height"]))
        if image.size != size:
            image = image.resize(size)
        region = panel_region(row, 1.0, size[1] / size[0])
        thumb = draw_thumbnail(image, row, region, thumb_width)
        stem = file_stem(str(row["sample_id"]))
        if embed:
            buffer = io.BytesIO()
            thumb.save(buffer, format="JPEG", quality=85)
            thumbs[position] = "data:image/jpeg;base64," + base64.b64encode(buffer.getvalue()).decode()
            continue
        whole = draw_thumbnail(image, row, (0.0, 0.0, float(size[0]), float(size[1])), min(FRAME_WIDTH, size[0]))
        for folder, picture, store in (("thumbs", thumb, thumbs), ("frames", whole, frames)):
            target = out_dir / folder / f"{stem}.jpg"
            with atomic_path(target) as tmp:
                picture.save(tmp, format="JPEG", quality=85)
            pictures.append(target)
            store[position] = f"{folder}/{stem}.jpg"

    counts = Counter(misses["error_kind"])
    page = _page(samples, frame, misses, by_kind, by_type, shown_kind, shown_type, thumbs, frames, missing, home)
    index = out_dir / INDEX
    write_text_atomic(index, page)
    return GalleryResult(index, pictures, missing, {k: int(counts.get(k, 0)) for k in ERROR_KINDS})


def _card(row: dict[str, Any], thumb: str | None, frame: str | None) -> str:
    kind = row["error_kind"]
    iou = row.get("iou")
    iou_text = "n/a" if iou is None or (isinstance(iou, float) and math.isnan(iou)) else f"{float(iou):.2f}"
    image = f'<img src="{_e(thumb)}" alt="{_e(row.get("expression"))}" loading="lazy">'
    if frame:
        image = f'<a href="{_e(frame)}">{image}</a>'
    lines = [
        f"<q>{_e(row.get('expression'))}</q>",
        f'<br><span class="kind k-{_e(kind)}">{_e(ERROR_KINDS[kind])}</span> <b>IoU {iou_text}</b>',
    ]
    category = row.get("target_category")
    tags = ", ".join(row.get("tags") or []) or UNTAGGED
    lines.append(f"<br>{_e(category or 'unknown category')} · {_e(tags)}")
    if not is_missing(row.get("object_id")):
        lines.append(f"<br>chosen: <b>{_e(row['object_id'])}</b>")
    if not is_missing(row.get("error")):
        fallback = "" if is_missing(row.get("fallback")) else f" (fallback: {_e(row['fallback'])})"
        lines.append(f"<br>error: <b>{_e(row['error'])}</b>{fallback}")
    for key, label in (("reasoning", "reasoning"), ("raw_output", "raw output")):
        if not is_missing(row.get(key)):
            lines.append(f"<details><summary>{label}</summary><pre>{_e(row[key])}</pre></details>")
    lines.append(f"<br><code>{_e(row['sample_id'])}</code>")
    return f'<figure class="card k-{_e(kind)}">{image}<figcaption>{"".join(lines)}</figcaption></figure>'


def _section(
    anchor: str,
    title: str,
    total: int,
    positions: list[int],
    records: list[dict[str, Any]],
    thumbs: dict[int, str],
    frames: dict[int, str],
) -> str:
    cards = [_card(records[p], thumbs[p], frames.get(p)) for p in positions if p in thumbs]
    skipped = sum(1 for p in positions if p not in thumbs)
    note = f"showing {len(cards)} of {total}"
    if skipped:
        note += f" ({skipped} without image)"
    return (
        f'<section id="{anchor}"><h2>{_e(title)} — {total}</h2><p class="meta">{note}</p>'
        f'<div class="grid">{"".join(cards)}</div></section>'
    )


def _page(
    samples: SampleSet,
    frame: pd.DataFrame,
    misses: pd.DataFrame,
    by_kind: dict[str, list[int]],
    by_type: dict[str, list[int]],
    shown_kind: dict[str, list[int]],
    shown_type: dict[str, list[int]],
    thumbs: dict[int, str],
    frames: dict[int, str],
    missing: MissingImages,
    home: str | None,
) -> str:
    report = samples.report
    provenance = report.get("provenance") or {}
    n = len(frame)
    n_scored = int(frame["error_kind"].notna().sum() + frame["hit"].sum())
    hits = int(frame["hit"].sum())
    title = f"Error gallery: {samples.name}" if samples.name else "Error gallery"
    out = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{_e(title)}</title><style>{CSS}</style></head><body>",
    ]
    if home:
        out.append(f'<p><a href="{_e(home)}">&larr; back</a></p>')
    out.append(f"<h1>{_e(title)}</h1>")
    facts = []
    if samples.predictions_path is not None:
        sha = provenance.get("predictions_sha256")
        facts.append(
            f"predictions <code>{_e(samples.predictions_path.name)}</code>"
            + (f" (sha256 {_e(sha[:12])})" if sha else "")
        )
    if samples.data_path is not None:
        facts.append(f"data <code>{_e(samples.data_path.name)}</code>")
    rule_at_half = re.sub(r"\bt$", "0.5", samples.rule)  # the hits counted here are Acc@0.5 hits
    facts.append(f"rule <b>{_e(rule_at_half)}</b>")
    facts.append(f"{n} samples, {hits} hits ({_pct(hits, n)} %), {len(misses)} misses")
    out.append(f'<p class="meta">{" · ".join(facts)}</p>')
    out.append(
        f'<p class="legend meta"><span style="color:{GT_COLOR}">red</span>: ground truth · '
        f'<span style="color:{PRED_COLOR}">green</span>: prediction · click a thumbnail for the whole frame</p>'
    )
    if n_scored < n:
        out.append(f'<p class="meta">{n - n_scored} samples without a target box are not counted.</p>')
    if missing.count:
        out.append(f'<p class="warn">{_e(missing.line())}</p>')

    out.append("<h2>Misses by error kind</h2><table><thead><tr><th>error kind</th><th>misses</th>")
    out.append("<th>% of misses</th><th>% of samples</th></tr></thead><tbody>")
    for kind, label in ERROR_KINDS.items():
        count = len(by_kind[kind])
        cell = f'<a href="#{_anchor("kind", kind)}">{_e(label)}</a>' if count else _e(label)
        out.append(
            f"<tr><td>{cell}</td><td>{count}</td><td>{_pct(count, len(misses))}</td><td>{_pct(count, n)}</td></tr>"
        )
    out.append("</tbody></table>")
    if by_kind["parse_failure"]:
        errors = Counter(str(misses.iloc[p]["error"]) for p in by_kind["parse_failure"])
        listed = ", ".join(f"{_e(name)}: {count}" for name, count in errors.most_common())
        out.append(f'<p class="meta">parse failures by error: {listed}</p>')

    all_types: dict[str, list[bool]] = {}
    for hit, tags in zip(frame["hit"], frame["tags"]):
        for tag in list(tags) or [UNTAGGED]:
            all_types.setdefault(tag, []).append(bool(hit))
    out.append("<h2>Misses by expression type</h2><table><thead><tr><th>expression type</th><th>samples</th>")
    out.append("<th>accuracy %</th><th>misses</th>")
    out.extend(f"<th>{_e(label)}</th>" for label in ERROR_KINDS.values())
    out.append("</tr></thead><tbody>")
    for tag in sorted(all_types, key=lambda t: (-len(all_types[t]), t)):
        outcomes = all_types[tag]
        positions = by_type.get(tag, [])
        kinds = Counter(misses.iloc[p]["error_kind"] for p in positions)
        cell = f'<a href="#{_anchor("type", tag)}">{_e(tag)}</a>' if positions else _e(tag)
        out.append(
            f"<tr><td>{cell}</td><td>{len(outcomes)}</td><td>{_pct(sum(outcomes), len(outcomes))}</td>"
            f"<td>{len(positions)}</td>" + "".join(f"<td>{kinds.get(k, 0)}</td>" for k in ERROR_KINDS) + "</tr>"
        )
    out.append("</tbody></table>")
    out.append('<p class="meta">A sample with several expression types is counted under each.</p>')

    records = misses.to_dict("records")
    for kind, label in ERROR_KINDS.items():
        if kind in shown_kind:
            out.append(
                _section(_anchor("kind", kind), label, len(by_kind[kind]), shown_kind[kind], records, thumbs, frames)
            )
    for tag in sorted(shown_type, key=lambda t: (-len(by_type[t]), t)):
        title_text = f"Expression type: {tag}"
        out.append(
            _section(_anchor("type", tag), title_text, len(by_type[tag]), shown_type[tag], records, thumbs, frames)
        )
    from llmrg_data import __version__

    out.append(f'<p class="meta">Made by llmrg-data {_e(__version__)}.</p></body></html>')
    return "\n".join(out) + "\n"


def build_board_galleries(
    board_dir: str | Path,
    data: list[str | Path],
    images: str | Path,
    site_dir: str | Path,
    max_per_group: int = 60,
    embed: bool = False,
) -> dict[tuple[str, str, str], Path]:
    """A gallery per re-scored board entry and split, under ``SITE/galleries/<entry-id>/<dataset>.<split>/``.

    For linking from a leaderboard page built into ``SITE``: each page links back to
    ``../../../index.html``; the returned ``{(entry_id, dataset, split): index.html}`` gives the
    links (relative to ``SITE``: ``galleries/<entry-id>/<dataset>.<split>/index.html``). Entries are
    scored with the board's rule; splits without a ``data`` file are skipped.
    """
    from leaderboard.board import load_board
    from leaderboard.rescore import data_by_split
    from leaderboard.viz.samples import load_samples

    board = load_board(board_dir)
    files = data_by_split(data)
    out: dict[tuple[str, str, str], Path] = {}
    for entry in board.entries:
        if entry.is_reported or entry.predictions_path is None:
            continue
        for dataset, split in entry.splits():
            if (dataset, split) not in files:
                continue
            samples = load_samples(
                entry.predictions_path, files[(dataset, split)], rule=board.config.rule, name=entry.name
            )
            folder = Path(site_dir) / "galleries" / entry.id / f"{dataset}.{split}"
            result = render_gallery(samples, images, folder, embed, max_per_group, home="../../../index.html")
            out[(entry.id, dataset, split)] = result.index
    return out
