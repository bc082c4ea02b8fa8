"""Step 1 of 3: the per-sample table (one row per scored expression).

    matched = match_predictions(preds, gt, missing_as_wrong=False)   # ids joined, warnings
    table = per_sample(preds, gt, matched, rule="paper")             # SampleTable of numpy arrays
    ious = iou_official(pred_boxes, target_boxes)                     # Talk2Car eval.py arithmetic

IoU uses Talk2Car ``eval.py``'s arithmetic exactly (corners ``x + w``, areas from the corners,
union clipped at 1e-7), vectorised; it equals ``pycocotools.mask.iou`` on boxes to rounding.
A missing prediction (with ``missing_as_wrong``) or a null box (with an ``error``) has IoU 0.

Rules: ``paper`` counts a hit when IoU >= t (the default); ``official`` reproduces ``eval.py``:
IoU > t, the ground truth truncated to integers (``int()``), thresholds ``np.arange(0.5, 1.0,
0.05)`` (as floats, exactly as eval.py builds them).

Buckets per row: ``category_group`` (:mod:`evaluators.categories`), ``distance_bucket``
(``<15m``, ``15-30m``, ``>=30m``, ``unknown``), ``size_bucket`` (COCO on the target box area:
``small`` < 32², ``medium`` < 96², ``large``), ``length_bucket`` (words: ``1-5``, ``6-10``,
``11-15``, ``16-20``, ``21+``), ``same_category_bucket`` (candidates of the target's group:
``0``, ``1``, ``2``, ``3-4``, ``5+``, ``unknown``) and the expression-type ``tags``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa

from evaluators.bootstrap import Clusters, CodesLayout, MaskLayout
from evaluators.data import GroundTruth
from evaluators.predictions import Predictions
from llmrg_data.errors import InputError

if TYPE_CHECKING:
    from collections.abc import Callable
    from concurrent.futures import Executor

RULES = ("paper", "official")
THRESHOLDS = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.50 .. 0.95, exact decimals
OFFICIAL_THRESHOLDS = tuple(np.arange(0.5, 1.0, 0.05).tolist())  # as Talk2Car's eval.py builds them
DISTANCE_BUCKETS = ("<15m", "15-30m", ">=30m", "unknown")
SIZE_BUCKETS = ("small", "medium", "large")
LENGTH_BUCKETS = ("1-5", "6-10", "11-15", "16-20", "21+")
SAME_CATEGORY_BUCKETS = ("0", "1", "2", "3-4", "5+", "unknown")


def rule_text(rule: str) -> str:
    """The rule as shown in every result."""
    return "paper: IoU >= t" if rule == "paper" else "official: IoU > t"


def iou_official(pred: np.ndarray, target: np.ndarray, block: int = 1 << 15) -> np.ndarray:
    """Row-wise IoU of (N, 4) xywh boxes with eval.py's arithmetic (``jaccard`` on corners).

    Computed in blocks of rows whose temporaries stay in cache (elementwise, so the result does
    not depend on the block size).
    """
    n = len(pred)
    out = np.empty(n, dtype=np.float64)
    size = min(block, n)
    px1, py1, tx1, ty1, ih, scratch = (np.empty(size) for _ in range(6))
    for start in range(0, n, block):
        p, t = pred[start : start + block], target[start : start + block]
        m = len(p)
        a, b, c, d, e, f = px1[:m], py1[:m], tx1[:m], ty1[:m], ih[:m], scratch[:m]
        px0, py0, tx0, ty0 = p[:, 0], p[:, 1], t[:, 0], t[:, 1]
        np.add(px0, p[:, 2], out=a)
        np.add(py0, p[:, 3], out=b)
        np.add(tx0, t[:, 2], out=c)
        np.add(ty0, t[:, 3], out=d)
        iw = out[start : start + m]
        np.minimum(a, c, out=iw)
        iw -= np.maximum(px0, tx0, out=f)
        np.clip(iw, 0.0, None, out=iw)
        np.minimum(b, d, out=e)
        e -= np.maximum(py0, ty0, out=f)
        np.clip(e, 0.0, None, out=e)
        iw *= e  # the intersection
        # union: (px1 - px0) * (py1 - py0) + (tx1 - tx0) * (ty1 - ty0) - inter, clipped at 1e-7
        np.subtract(a, px0, out=a)
        np.subtract(b, py0, out=b)
        a *= b
        np.subtract(c, tx0, out=c)
        np.subtract(d, ty0, out=d)
        c *= d
        a += c
        a -= iw
        np.clip(a, 1e-7, None, out=a)
        iw /= a
    return out


def hits_at(iou: np.ndarray, threshold: float, rule: str) -> np.ndarray:
    """Hit mask at one threshold under ``rule``."""
    return iou > threshold if rule == "official" else iou >= threshold


@dataclass
class Matched:
    """How predictions line up with the data rows."""

    pred_index: np.ndarray  # per data row: index into the predictions, -1 where missing
    missing: int
    extra: int
    warnings: list[str] = field(default_factory=list)
    identity: bool = False  # prediction i is data row i, for every row (no gather needed)


def _examples(values: list[str], total: int) -> str:
    shown = ", ".join(values[:3])
    return f"{shown}, ..." if total > 3 else shown


def _same_ids(a: pa.Array, b: pa.Array) -> bool:
    """True when two id arrays are equal element by element (same length, same order)."""
    import pyarrow.compute as pc

    if len(a) != len(b) or a.null_count or b.null_count:
        return False
    if a.type != b.type:
        b = b.cast(a.type)
    return bool(pc.all(pc.equal(a, b)).as_py() is not False)


def match_predictions(preds: Predictions, gt: GroundTruth, missing_as_wrong: bool = False) -> Matched:
    """Join predictions to data rows by sample_id; raise InputError when ids are missing (by default).

    When the predictions list exactly the data's ids in the data's order (what the method
    runner writes) the join is one comparison; otherwise it is a hash join. Predictions loaded
    with ``check_unique=False`` get their duplicate check here.
    """
    import pyarrow.compute as pc

    from evaluators.arrow import bool_array, fixed_width_index, integers
    from evaluators.predictions import ensure_unique_ids

    n = len(gt)
    if _same_ids(gt.sample_ids, preds.sample_ids):  # data ids are unique, so these are too
        preds.unique_checked = True
        return Matched(pred_index=np.arange(n, dtype=np.int64), missing=0, extra=0, identity=True)
    pred_index = fixed_width_index(gt.sample_ids, preds.sample_ids, preds.id_index)  # also proves them unique
    if pred_index is None:
        if not preds.unique_checked:
            ensure_unique_ids(preds)
        pred_index = integers(pc.index_in(gt.sample_ids, value_set=preds.sample_ids), fill=-1)
    preds.unique_checked = True
    present = pred_index >= 0
    missing = int((~present).sum())
    in_data = np.zeros(len(preds), dtype=bool)  # ids are unique on both sides
    in_data[pred_index[present]] = True
    extra = int((~in_data).sum())
    where = _where(gt)
    warnings: list[str] = []
    if missing and not missing_as_wrong:
        ids = gt.sample_ids.filter(bool_array(~present)).slice(0, 3).to_pylist()
        overlap = int(in_data.sum())
        hint = _split_hint(preds, gt, overlap) or _id_format_hint(preds, gt, overlap)
        advice = "; pass --missing-as-wrong to score them as misses" if overlap and not hint else ""
        raise InputError(
            preds.path,
            f"{missing:,} of the {n:,} sample ids in {where} have no prediction "
            f"(e.g. {_examples(ids, missing)}){hint}{advice}",
        )
    if missing:
        warnings.append(f"{missing:,} of {n:,} sample ids in {where} have no prediction: scored as misses")
    if extra:
        ids = preds.sample_ids.filter(bool_array(~in_data)).slice(0, 3).to_pylist()
        warnings.append(
            f"{extra:,} of {len(preds):,} predictions have sample ids not in {where} and are ignored "
            f"(e.g. {_examples(ids, extra)})"
        )
    return Matched(pred_index=pred_index, missing=missing, extra=extra, warnings=warnings)


def _where(gt: GroundTruth) -> str:
    parts = [p for p in (gt.dataset, gt.split) if p]
    label = " ".join(parts) if parts else gt.path.name
    return f"the data ({label}, {gt.path.name})"


def _id_format_hint(preds: Predictions, gt: GroundTruth, overlap: int) -> str:
    """Say so when more ids would match with spaces trimmed and case ignored (a formatting slip)."""
    import pyarrow.compute as pc

    def normal(ids: pa.Array) -> pa.Array:
        return pc.utf8_lower(pc.utf8_trim_whitespace(ids))

    count = int(pc.sum(pc.is_in(normal(preds.sample_ids), value_set=normal(gt.sample_ids))).as_py() or 0)
    if count <= overlap:
        return ""
    return (
        f"; {count:,} of the {len(preds):,} prediction ids would match with spaces trimmed and case "
        "ignored: sample ids must match the data's exactly"
    )


def _split_hint(preds: Predictions, gt: GroundTruth, overlap: int) -> str:
    """Say which sibling split the predictions belong to when they do not fit this one."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    from evaluators.arrow import read_parquet
    from llmrg_data.schema import provenance_in

    best: tuple[int, str, Path] | None = None
    for name, path in gt.other_splits.items():
        try:
            if provenance_in(pq.read_metadata(path).metadata).get("schema_version") is None:
                continue  # a Parquet file beside the data that is not a prepared split (predictions, ...)
            ids = read_parquet(path, columns=["sample_id"]).column("sample_id")
        except (pa.ArrowException, OSError, KeyError, ValueError):
            continue
        count = int(pc.sum(pc.is_in(preds.sample_ids, value_set=ids.combine_chunks())).as_py() or 0)
        if count > overlap and (best is None or count > best[0]):
            best = (count, name, path)
    if best is not None:
        return (
            f"; {best[0]:,} of the {len(preds):,} predictions are sample ids of split {best[1]!r} "
            f"({best[1]}.parquet beside it) and only {overlap:,} of this one: wrong split? "
            f"Score them with --data {best[2]}"
        )
    if overlap == 0:
        return f"; none of the {len(preds):,} prediction ids is in this data: predictions for another split or dataset?"
    return ""


@dataclass
class RowScores:
    """The scores of every data row (data order), before the row features are joined to them."""

    rule: str
    frame_codes: np.ndarray
    n_frames: int
    iou: np.ndarray
    hit: np.ndarray
    thresholds_hit: np.ndarray
    hit_025: np.ndarray
    has_prediction: np.ndarray
    has_box: np.ndarray
    pred_box: np.ndarray
    outside_image: np.ndarray
    fully_outside: np.ndarray
    fields: dict[str, pa.Array] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.iou)


@dataclass
class SampleTable:
    """Step 1's output: per-sample arrays, all of length n (data order)."""

    rule: str
    sample_id: pa.Array
    frame_codes: np.ndarray
    n_frames: int
    iou: np.ndarray
    hit: np.ndarray
    thresholds_hit: np.ndarray  # int8 per row: how many of THRESHOLDS (official: OFFICIAL_THRESHOLDS) it hits
    hit_025: np.ndarray
    has_prediction: np.ndarray
    has_box: np.ndarray
    pred_box: np.ndarray
    target_box: np.ndarray
    outside_image: np.ndarray
    fully_outside: np.ndarray
    tag_codes: np.ndarray  # per row: index into tag_sets
    tag_sets: list[tuple[str, ...]]
    category_code: np.ndarray  # codes into evaluators.categories.GROUPS
    distance: np.ndarray
    distance_code: np.ndarray  # codes into DISTANCE_BUCKETS
    area: np.ndarray
    size_code: np.ndarray  # codes into SIZE_BUCKETS
    n_words: np.ndarray
    length_code: np.ndarray  # codes into LENGTH_BUCKETS
    same_category: np.ndarray
    same_category_code: np.ndarray  # codes into SAME_CATEGORY_BUCKETS
    frame_id: pa.Array | None = None
    expression: pa.Array | None = None
    target_category: pa.Array | None = None
    fields: dict[str, pa.Array] = field(default_factory=dict)
    features: RowFeatures | None = None  # the data-only features, with the bootstrap's layouts

    def __len__(self) -> int:
        return len(self.iou)

    def dimension(self, name: str) -> tuple[np.ndarray, tuple[str, ...]]:
        """(codes, labels) of a bucket dimension: category, distance, size, length, same_category_candidates."""
        from evaluators.categories import GROUPS

        return {
            "category": (self.category_code, GROUPS),
            "distance": (self.distance_code, DISTANCE_BUCKETS),
            "size": (self.size_code, SIZE_BUCKETS),
            "length": (self.length_code, LENGTH_BUCKETS),
            "same_category_candidates": (self.same_category_code, SAME_CATEGORY_BUCKETS),
        }[name]

    @property
    def tags(self) -> list[list[str]]:
        """The expression-type tags of each row."""
        lists = [list(t) for t in self.tag_sets]
        return [lists[c] for c in self.tag_codes]

    def to_arrow(self) -> pa.Table:
        """The per-sample table as pyarrow (what ``--per-sample`` writes)."""
        import pyarrow.compute as pc

        from evaluators.arrow import bool_array, box_array, float_array, int_array, string_array

        n = len(self)
        flat_tags = [tag for tags in self.tag_sets for tag in tags]
        set_offsets = np.zeros(len(self.tag_sets) + 1, dtype=np.int64)
        np.cumsum([len(t) for t in self.tag_sets], out=set_offsets[1:])
        starts, stops = set_offsets[:-1][self.tag_codes], set_offsets[1:][self.tag_codes]
        row_offsets = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(stops - starts, out=row_offsets[1:])
        # position k of row i's tags is flat tag starts[i] + k: one gather for every row
        gather = np.repeat(starts - row_offsets[:-1], stops - starts) + np.arange(row_offsets[-1])
        tag_values = pc.take(string_array(flat_tags), int_array(gather))
        tags = pa.ListArray.from_arrays(int_array(row_offsets).cast(pa.int32()), tag_values)

        def strings(dimension: str) -> pa.Array:
            codes, labels = self.dimension(dimension)
            return pc.take(string_array(list(labels)), int_array(codes))

        nulls = pa.nulls(n, pa.string())
        columns: dict[str, Any] = {
            "sample_id": self.sample_id,
            "frame_id": self.frame_id if self.frame_id is not None else nulls,
            "expression": _plain(self.expression) if self.expression is not None else nulls,
            "iou": float_array(self.iou),
            "hit": bool_array(self.hit),
            "pred_box": box_array(np.nan_to_num(self.pred_box), self.has_box),
            "target_box": box_array(self.target_box),
            "has_prediction": bool_array(self.has_prediction),
            "outside_image": bool_array(self.outside_image),
            "tags": tags,
            "target_category": _plain(self.target_category) if self.target_category is not None else nulls,
            "category_group": strings("category"),
            "distance": float_array(np.nan_to_num(self.distance), ~np.isnan(self.distance)),
            "distance_bucket": strings("distance"),
            "area": float_array(self.area),
            "size_bucket": strings("size"),
            "n_words": int_array(self.n_words),
            "length_bucket": strings("length"),
            "same_category_candidates": int_array(np.maximum(self.same_category, 0), self.same_category >= 0),
            "same_category_bucket": strings("same_category_candidates"),
        }
        for name in ("error", "fallback", "object_id", "score", "raw_output", "reasoning"):
            kind = pa.float64() if name == "score" else pa.string()
            columns[name] = self.fields.get(name, pa.nulls(n, kind))
        return pa.table(columns)


def _plain(array: pa.Array) -> pa.Array:
    """A dictionary-encoded string array decoded to plain strings."""
    return array.dictionary_decode() if pa.types.is_dictionary(array.type) else array


def _take_field(array: pa.Array, index: np.ndarray) -> pa.Array:
    """``array[index]`` with null where ``index`` is -1."""
    import pyarrow.compute as pc

    from evaluators.arrow import int_array

    return pc.take(array, int_array(np.maximum(index, 0), valid=index >= 0))


def distance_buckets(distance: np.ndarray) -> np.ndarray:
    """Codes into ``DISTANCE_BUCKETS``: ``<15m`` / ``15-30m`` / ``>=30m`` / ``unknown``."""
    codes = (distance >= 15.0).astype(np.int8)
    codes += distance >= 30.0
    codes[np.isnan(distance)] = 3
    return codes


def size_buckets(area: np.ndarray) -> np.ndarray:
    """Codes into ``SIZE_BUCKETS`` (COCO): ``small`` < 32², ``medium`` < 96², else ``large``."""
    codes = (area >= 32.0**2).astype(np.int8)
    codes += area >= 96.0**2
    return codes


def length_buckets(words: np.ndarray) -> np.ndarray:
    """Codes into ``LENGTH_BUCKETS``: ``1-5``, ``6-10``, ``11-15``, ``16-20``, ``21+`` words."""
    return np.digitize(words, [5.5, 10.5, 15.5, 20.5]).astype(np.int8)


def same_category_buckets(counts: np.ndarray) -> np.ndarray:
    """Codes into ``SAME_CATEGORY_BUCKETS``: ``0``, ``1``, ``2``, ``3-4``, ``5+``, ``unknown`` (-1)."""
    codes = (counts >= 1).astype(np.int8)  # counts are integers: the edges are 1, 2, 3 and 5
    codes += counts >= 2
    codes += counts >= 3
    codes += counts >= 5
    codes[counts < 0] = 5
    return codes


def expression_features(gt: GroundTruth) -> tuple[np.ndarray, list[tuple[str, ...]], np.ndarray, np.ndarray]:
    """Per row: a tag-set code, the distinct tag sets, the word count and its length-bucket code.

    Tags come from the data's tags column when asked, else from the taxonomy; both the
    taxonomy and the word count run once per distinct expression text.
    """
    import pyarrow.compute as pc

    from evaluators.arrow import integers
    from evaluators.taxonomy import expression_tags

    expressions = gt.expressions
    encoded = expressions if pa.types.is_dictionary(expressions.type) else pc.dictionary_encode(expressions)
    texts = encoded.dictionary.to_pylist()
    indices = integers(encoded.indices, fill=0)
    text_words = np.array([len(t.split()) for t in texts] or [0], dtype=np.int32)
    words = text_words[indices]
    lengths = length_buckets(text_words)[indices]
    if gt.tags is not None:
        sets: dict[tuple[str, ...], int] = {}
        codes = np.array([sets.setdefault(tuple(t), len(sets)) for t in gt.tags], dtype=np.int64)
        return codes, list(sets), words, lengths
    distinct: dict[tuple[str, ...], int] = {}
    text_codes = np.array(
        [distinct.setdefault(tuple(expression_tags(t)), len(distinct)) for t in texts], dtype=np.int32
    )
    codes = text_codes[indices] if len(text_codes) else np.zeros(len(indices), dtype=np.int32)
    return codes, list(distinct), words, lengths


def _count_thresholds(iou: np.ndarray, thresholds: tuple[float, ...], rule: str) -> np.ndarray:
    """int8 per row: how many of the rising ``thresholds`` the IoU reaches under ``rule``."""
    if not thresholds:
        return np.zeros(len(iou), dtype=np.int8)
    count = hits_at(iou, thresholds[0], rule).astype(np.int8)  # written before it is read
    for t in thresholds[1:]:
        count += hits_at(iou, t, rule)
    return count


@dataclass
class RowFeatures:
    """What the scorer derives from the data alone, before any prediction: bucket codes, tags and
    the frame clusters (see :func:`row_features`)."""

    tag_codes: np.ndarray
    tag_sets: list[tuple[str, ...]]
    n_words: np.ndarray
    length_code: np.ndarray
    category_code: np.ndarray
    distance_code: np.ndarray
    area: np.ndarray
    size_code: np.ndarray
    same_category_code: np.ndarray
    clusters: Clusters
    layouts: BreakdownLayout


JOINT_MAX_CELLS = 1 << 18  # above this many (bucket combination, tag set) cells, one bincount per dimension


@dataclass
class JointCodes:
    """Every row's bucket in each dimension and its tag set as one code (mixed radix), so that
    per-bucket sums of a value over all dimensions and tag sets take one bincount instead of one
    per dimension: :meth:`sums`, then :meth:`marginal` per dimension."""

    names: tuple[str, ...]  # the dimensions, then "tag_set"
    shape: tuple[int, ...]  # labels per dimension, then the number of tag sets
    codes: np.ndarray  # int64 per row
    single: np.ndarray  # the codes of the rows alone in their cluster (Clusters.single_rows)

    @classmethod
    def of(
        cls, clusters: Clusters, codes: dict[str, tuple[np.ndarray, int]], tag_codes: np.ndarray, n_sets: int
    ) -> JointCodes | None:
        """The joint codes, or None when the cells would be more than ``JOINT_MAX_CELLS``."""
        parts = [*codes.values(), (tag_codes, n_sets)]
        shape = tuple(int(n) for _, n in parts)
        if int(np.prod(shape, dtype=np.float64)) > JOINT_MAX_CELLS:
            return None
        joint = parts[0][0].astype(np.int64)  # written before it is read: no zero-page copy-on-write faults
        for values, n in parts[1:]:
            joint *= n
            joint += values
        return cls((*codes, "tag_set"), shape, joint, joint.take(clusters.single_rows))

    def sums(self, values: np.ndarray, single: bool = False) -> np.ndarray:
        """The sum of ``values`` (one per row; per one-row-cluster row when ``single``) in every cell."""
        codes = self.single if single else self.codes
        return np.bincount(codes, weights=values, minlength=int(np.prod(self.shape))).reshape(self.shape)

    def marginal(self, table: np.ndarray, name: str) -> np.ndarray:
        """A :meth:`sums` table summed over everything but ``name`` (a dimension, or "tag_set")."""
        axis = self.names.index(name)
        return table.sum(axis=tuple(i for i in range(len(self.shape)) if i != axis))


@dataclass
class BreakdownLayout:
    """The data-only half of every breakdown interval (see :meth:`Clusters.codes_layout`)."""

    dimensions: dict[str, CodesLayout]  # category, distance, size, length, same_category_candidates
    tags: dict[str, MaskLayout]  # expression type -> its rows ("(none)": rows without a tag)
    joint: JointCodes | None = None


def tag_carriers(tag_sets: list[tuple[str, ...]]) -> dict[str, np.ndarray]:
    """Every tag present (``(none)`` for rows without one) -> which tag sets carry it."""
    present = {tag for tags in tag_sets for tag in tags}
    if any(not tags for tags in tag_sets):
        present.add("(none)")
    return {
        tag: np.array([(tag in tags) or (tag == "(none)" and not tags) for tags in tag_sets], dtype=bool)
        for tag in sorted(present)
    }


def breakdown_layout(
    clusters: Clusters,
    codes: dict[str, tuple[np.ndarray, int]],
    tag_codes: np.ndarray,
    tag_sets: list,
    helper: Executor | None = None,
) -> BreakdownLayout:
    """The :class:`BreakdownLayout` of bucket codes (name -> (codes, number of labels)) and tags.

    ``helper``: an executor that builds the tags' layouts and the first dimension's meanwhile
    (about half of the work; numpy releases the GIL in much of it).
    """
    names = list(codes)

    def tag_layouts() -> dict[str, MaskLayout]:
        code_single, code_multi = clusters.split(tag_codes)  # once: each tag then looks its sets up
        return {
            tag: clusters.split_mask_layout(carries[code_single], carries[code_multi])
            for tag, carries in tag_carriers(tag_sets).items()
        }

    def first_and_tags() -> tuple[CodesLayout, dict[str, MaskLayout]]:
        return clusters.codes_layout(*codes[names[0]]), tag_layouts()

    handed = helper.submit(first_and_tags) if helper is not None and names else None
    own = {name: clusters.codes_layout(*codes[name]) for name in names[1 if handed is not None else 0 :]}
    joint = JointCodes.of(clusters, codes, tag_codes, len(tag_sets))
    if handed is not None:
        own[names[0]], tags = handed.result()
    else:
        tags = tag_layouts()
    return BreakdownLayout({name: own[name] for name in names}, tags, joint)


def row_features(gt: GroundTruth) -> RowFeatures:
    """The data-only features of every row, computed once per :class:`GroundTruth` (cached on it).

    The scorer computes them on the thread that reads the data, while the predictions parse.
    """
    from concurrent.futures import ThreadPoolExecutor

    from evaluators.categories import GROUPS, group_codes

    if gt.features is not None:
        return gt.features
    with ThreadPoolExecutor(max_workers=1) as helper:  # half of the work on a second thread
        clusters_future = helper.submit(gt.frame_clusters)
        tag_codes, tag_sets, words, length_code = expression_features(gt)
        area = gt.boxes[:, 2] * gt.boxes[:, 3]
        codes = {
            "category": (group_codes(gt.categories), len(GROUPS)),
            "distance": (distance_buckets(gt.distance), len(DISTANCE_BUCKETS)),
            "size": (size_buckets(area), len(SIZE_BUCKETS)),
            "length": (length_code, len(LENGTH_BUCKETS)),
            "same_category_candidates": (same_category_buckets(gt.same_category), len(SAME_CATEGORY_BUCKETS)),
        }
        clusters = clusters_future.result()
        layouts = breakdown_layout(clusters, codes, tag_codes, tag_sets, helper)
    gt.features = RowFeatures(
        tag_codes=tag_codes,
        tag_sets=tag_sets,
        n_words=words,
        length_code=length_code,
        category_code=codes["category"][0],
        distance_code=codes["distance"][0],
        area=area,
        size_code=codes["size"][0],
        same_category_code=codes["same_category_candidates"][0],
        clusters=clusters,
        layouts=layouts,
    )
    return gt.features


def score_rows(
    preds: Predictions,
    gt: GroundTruth,
    matched: Matched,
    rule: str = "paper",
    iou_ready: Callable[[np.ndarray], object] | None = None,
) -> RowScores:
    """IoU and hits of every data row (the part of :func:`per_sample` that needs no row features).

    ``iou_ready(iou)`` is called as soon as the IoUs are final, before the hits are counted (the
    scorer starts the mean-IoU interval on another thread there).
    """
    from llmrg_data.boxes import outside_image_xywh

    if rule not in RULES:
        raise InputError(None, f"unknown rule {rule!r} (expected paper or official)")
    n = len(gt)
    index = matched.pred_index
    if matched.identity:
        has_prediction = np.ones(n, dtype=bool)
        has_box = preds.has_box
        pred_box = preds.boxes  # NaN rows where the box is null
    else:  # gathered with take (several times faster than fancy indexing and np.where here)
        has_prediction = index >= 0
        every_row = bool(has_prediction.all())
        safe = index if every_row else np.where(has_prediction, index, 0)
        has_box = preds.has_box.take(safe)
        if not every_row:
            has_box &= has_prediction
        pred_box = preds.boxes.take(safe, axis=0)
        if not has_box.all():
            pred_box[~has_box] = np.nan
    every_box = bool(has_box.all())
    target = np.trunc(gt.boxes) if rule == "official" else gt.boxes
    if every_box:
        iou = iou_official(pred_box, target)
    else:
        scored = pred_box.copy()
        scored[~has_box] = (-2.0, -2.0, 1.0, 1.0)  # any finite box; its IoU is set to 0 below
        iou = iou_official(scored, target)
        iou[~has_box] = 0.0
    if iou_ready is not None:
        iou_ready(iou)
    thresholds = OFFICIAL_THRESHOLDS if rule == "official" else THRESHOLDS
    thresholds_hit = _count_thresholds(iou, thresholds, rule)
    outside = np.zeros(n, dtype=bool)
    fully = np.zeros(n, dtype=bool)
    if has_box.any():
        boxes = pred_box if every_box else pred_box[has_box]
        w, h = (gt.width, gt.height) if every_box else (gt.width[has_box], gt.height[has_box])
        x0, y0 = boxes[:, 0], boxes[:, 1]
        far = (x0 >= w) | (y0 >= h) | (x0 + boxes[:, 2] <= 0) | (y0 + boxes[:, 3] <= 0)
        if every_box:
            outside, fully = outside_image_xywh(boxes, w, h), far
        else:
            outside[has_box] = outside_image_xywh(boxes, w, h)
            fully[has_box] = far
    if matched.identity:
        fields = dict(preds.fields)
    else:
        fields = {name: _take_field(array, index) for name, array in preds.fields.items()}
    return RowScores(
        rule=rule,
        frame_codes=gt.frame_codes,
        n_frames=gt.n_frames,
        iou=iou,
        hit=thresholds_hit > 0,
        thresholds_hit=thresholds_hit,
        hit_025=hits_at(iou, 0.25, rule),
        has_prediction=has_prediction,
        has_box=has_box,
        pred_box=pred_box,
        outside_image=outside,
        fully_outside=fully,
        fields=fields,
    )


def per_sample(
    preds: Predictions,
    gt: GroundTruth,
    matched: Matched,
    rule: str = "paper",
    iou_ready: Callable[[np.ndarray], object] | None = None,
) -> SampleTable:
    """Compute IoU, hits and buckets for every data row (see the module docstring):
    :func:`score_rows`, then :func:`sample_table`."""
    return sample_table(score_rows(preds, gt, matched, rule=rule, iou_ready=iou_ready), gt)


def sample_table(scores: RowScores, gt: GroundTruth) -> SampleTable:
    """The :class:`SampleTable` of :func:`score_rows`' scores and the data's row features."""
    features = row_features(gt)
    return SampleTable(
        rule=scores.rule,
        sample_id=gt.sample_ids,
        frame_codes=gt.frame_codes,
        n_frames=gt.n_frames,
        iou=scores.iou,
        hit=scores.hit,
        thresholds_hit=scores.thresholds_hit,
        hit_025=scores.hit_025,
        has_prediction=scores.has_prediction,
        has_box=scores.has_box,
        pred_box=scores.pred_box,
        target_box=gt.boxes,
        outside_image=scores.outside_image,
        fully_outside=scores.fully_outside,
        tag_codes=features.tag_codes,
        tag_sets=features.tag_sets,
        category_code=features.category_code,
        distance=gt.distance,
        distance_code=features.distance_code,
        area=features.area,
        size_code=features.size_code,
        n_words=features.n_words,
        length_code=features.length_code,
        same_category=gt.same_category,
        same_category_code=features.same_category_code,
        frame_id=gt.frame_ids,
        expression=gt.expressions,
        target_category=gt.categories,
        fields=scores.fields,
        features=features,
    )
