"""Scoring one predictions file: load -> per-sample table -> aggregate -> :class:`Report`.

report = score_predictions("runs/llm-rg.jsonl", "prepared/", split="test")
report.to_dict()["acc@0.5"]          # 0.4405...
report.per_sample                    # pandas DataFrame, one row per scored expression
report.per_sample_table()            # the same as a pyarrow Table
report.write(json_path=..., per_sample_path=...)   # both written atomically, or neither
report.warnings                      # ids not in the data, normalised-looking boxes, ...
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from evaluators.compute import SampleTable
from llmrg_data.errors import InputError

if TYPE_CHECKING:
    from collections.abc import Callable
    from concurrent.futures import Future

    import pandas as pd
    import pyarrow as pa

# Results carry it; the leaderboard flags results of another version as stale. 1.1: the binned
# mean-IoU interval (more than 20,000 frames) uses at most 256 profiles instead of 1,024, which
# moves its ends within their Monte Carlo error; everything else is computed as in 1.0.
SCORER_VERSION = "1.1"


@dataclass
class Report:
    """A scored predictions file: the summary dict, the per-sample table and the warnings."""

    summary: dict[str, Any]
    table: SampleTable
    warnings: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-ready result (what ``--json`` writes)."""
        return copy.deepcopy(self.summary)

    def per_sample_table(self) -> pa.Table:
        """Per-sample rows as a pyarrow Table (sample_id, iou, hit, tags, buckets, ...)."""
        return self.table.to_arrow()

    @property
    def per_sample(self) -> pd.DataFrame:
        """Per-sample rows as a pandas DataFrame."""
        return self.per_sample_table().to_pandas()

    def write(self, json_path: str | Path | None = None, per_sample_path: str | Path | None = None) -> None:
        """Write the JSON result and/or the per-sample Parquet, each atomically."""
        write_outputs(self.summary, self.per_sample_table if per_sample_path else None, json_path, per_sample_path)


def check_output_path(path: str | Path | None, what: str) -> None:
    """Fail early (before scoring) when an output path cannot be written."""
    if path is None:
        return
    target = Path(path)
    if target.is_dir():
        raise InputError(target, f"is a directory; {what} needs a file path")
    parent = target.parent if str(target.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise InputError(parent, f"is not a folder (for {what})")


def write_outputs(
    summary: dict[str, Any], table_fn: Any, json_path: str | Path | None, per_sample_path: str | Path | None
) -> None:
    """Write outputs so that either all of them appear or none (temporary files, then renames)."""
    import contextlib

    import pyarrow.parquet as pq

    from llmrg_data.fileio import atomic_path

    with contextlib.ExitStack() as stack:
        if per_sample_path is not None and table_fn is not None:
            tmp = stack.enter_context(atomic_path(per_sample_path))
            pq.write_table(table_fn(), tmp, compression="zstd")
        if json_path is not None:
            import json

            tmp_json = stack.enter_context(atomic_path(json_path))
            tmp_json.write_text(json.dumps(summary, indent=2, ensure_ascii=False, allow_nan=False) + "\n", "utf-8")


def _looks_normalised(preds: Any) -> bool:
    boxes = preds.boxes if preds.has_box.all() else preds.boxes[preds.has_box]
    return bool(len(boxes) >= 5 and np.nanmax(boxes) <= 1.5 and np.nanmin(boxes) >= -1.5)


def _xyxy_reading(preds: Any, table: SampleTable) -> tuple[float, float] | None:
    """(mean IoU as given, mean IoU read as [x1, y1, x2, y2]) when xywh boxes look like corners:
    every box has w > x and h > y and the corner reading fits the targets far better. Only a
    warning: the score is always the box format the user gave."""
    if preds.box_format != "xywh":
        return None
    every = bool(table.has_box.all())
    rows = None if every else np.flatnonzero(table.has_box)
    if (len(table.iou) if every else len(rows)) < 20:
        return None
    boxes = table.pred_box if every else table.pred_box.take(rows, axis=0)
    if not (np.all(boxes[:, 2] > boxes[:, 0]) and np.all(boxes[:, 3] > boxes[:, 1])):
        return None  # (a real xywh file fails here: some box lies right of or below its own size)
    from evaluators.compute import iou_official

    corners = boxes.copy()
    corners[:, 2:] -= boxes[:, :2]
    targets = table.target_box if every else table.target_box.take(rows, axis=0)
    as_given = float((table.iou if every else table.iou.take(rows)).mean())
    as_corners = float(iou_official(corners, targets).mean())
    return (as_given, as_corners) if as_corners > 2 * as_given and as_corners - as_given > 0.1 else None


def score_predictions(
    pred_path: str | Path,
    data_path: str | Path,
    rule: str = "paper",
    box_format: str = "xywh",
    missing_as_wrong: bool = False,
    n_boot: int = 1000,
    seed: int = 0,
    tags_column: str | None = None,
    split: str | None = None,
    dataset: str | None = None,
    while_reading: Callable[[], object] | None = None,
) -> Report:
    """Score a predictions file against a prepared split (a file, or a prepare folder + ``split``).

    ``rule="paper"``: hit when IoU >= 0.5; ``rule="official"``: Talk2Car eval.py (IoU > t).
    ``while_reading()`` runs on the calling thread once the predictions are loaded, while the data
    is still being read (the CLI imports its table renderer there, off the critical path).
    Raises :class:`~llmrg_data.errors.InputError` for any problem in either file.
    """
    from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait

    from evaluators.data import resolve_data_path
    from llmrg_data.fileio import sha256_file

    check_bootstrap_options(n_boot, seed)
    data_file = resolve_data_path(data_path, split, dataset)
    pred_file = Path(pred_path)
    preloaded = None
    if not pred_file.is_file():  # missing: fail before any thread starts reading the data; a pipe: read it once, here
        from evaluators.predictions import load_predictions

        preloaded = load_predictions(pred_file, box_format=box_format)
    # pyarrow and hashlib release the GIL: read and check the data, hash both files and tag the
    # distinct expressions while the predictions parse here. A problem in the predictions is
    # reported first, then one in the data. Each thread starts as soon as what it needs is
    # imported: the hashes at once, the data once pyarrow.parquet is; the rest of the imports
    # (pyarrow.compute alone takes ~25 ms) run here while the data is read.
    with ThreadPoolExecutor(max_workers=4) as pool:
        data_sha = pool.submit(sha256_file, data_file) if data_file.is_file() else None
        pred_sha = pool.submit(sha256_file, pred_file) if pred_file.is_file() else None
        import pyarrow.parquet  # noqa: F401  (imported once here, not raced for by the threads below)

        published: Future[Any] = Future()
        future_gt = pool.submit(_load_data, data_file, tags_column, data_sha, published)
        import pyarrow.compute  # noqa: F401

        import evaluators.aggregate  # noqa: F401
        from evaluators.data import warm_expression_tags
        from evaluators.predictions import load_predictions

        if tags_column is None and data_file.is_file():
            pool.submit(warm_expression_tags, data_file)
        try:
            preds = (
                preloaded
                if preloaded is not None
                else load_predictions(pred_file, box_format=box_format, check_unique=False, hash_bytes=False)
            )
        except BaseException:
            for future in (future_gt, data_sha, pred_sha):
                if future is not None:
                    future.cancel()
            raise
        if not published.done() and not _data_starts_with(data_file, preds):
            # the data thread is still busy and the predictions are in another order: index their
            # ids for a hash-free join (in the data's order the join is one comparison)
            from evaluators.arrow import id_index

            preds.id_index = id_index(preds.sample_ids)
        if while_reading is not None:
            while_reading()
        wait([published, future_gt], return_when=FIRST_COMPLETED)
        if not published.done():
            future_gt.result()  # the data's error
        gt = published.result()
        if pred_sha is not None:
            preds.sha256 = pred_sha.result()
        # scored here while the data thread builds the row features (future_gt)
        return score_loaded(
            preds, gt, rule=rule, missing_as_wrong=missing_as_wrong, n_boot=n_boot, seed=seed, features=future_gt
        )


def _data_starts_with(data_file: Path, preds: Any) -> bool:
    """True when the data's first sample ids are the predictions' first ones, in order (a guess
    that they are in the data's order: a wrong guess costs time, never a wrong join)."""
    from evaluators.data import first_sample_ids

    head = first_sample_ids(data_file)
    return bool(head) and preds.sample_ids.slice(0, len(head)).to_pylist() == head


def _load_data(data_file: Path, tags_column: str | None, data_sha: Any, published: Future[Any]) -> Any:
    """The ground truth, handed to ``published`` as soon as it is read and checked, then its
    data-only row features (bucket codes, tags, breakdown layouts)."""
    from evaluators.compute import row_features
    from evaluators.data import load_ground_truth

    gt = load_ground_truth(data_file, None, None, tags_column, data_sha)
    published.set_result(gt)
    row_features(gt)
    return gt


def check_bootstrap_options(n_boot: int, seed: int) -> None:
    """Raise InputError unless ``n_boot`` and ``seed`` are non-negative (before any file is read)."""
    if n_boot < 0:
        raise InputError(None, f"n_boot must be >= 0, got {n_boot}")
    if seed < 0:
        raise InputError(None, f"seed must be >= 0, got {seed}")


def score_loaded(
    preds: Any,
    gt: Any,
    rule: str = "paper",
    missing_as_wrong: bool = False,
    n_boot: int = 1000,
    seed: int = 0,
    features: Future[Any] | None = None,
) -> Report:
    """Score already loaded :class:`Predictions` against a :class:`GroundTruth`.

    ``features``: a future that completes when another thread has built ``gt``'s row features
    (:func:`~evaluators.compute.row_features`); the IoUs, hits, headline intervals and the
    mean-IoU interval are computed meanwhile. Without it the features are built here.
    """
    from concurrent.futures import ThreadPoolExecutor

    from evaluators.aggregate import accuracy_intervals, aggregate, mean_iou_ci
    from evaluators.bootstrap import BootstrapResult
    from evaluators.compute import match_predictions, sample_table, score_rows

    check_bootstrap_options(n_boot, seed)
    matched = match_predictions(preds, gt, missing_as_wrong=missing_as_wrong)
    with ThreadPoolExecutor(max_workers=2) as pool:  # the mean-IoU interval from the moment IoUs exist
        started: list[Future[BootstrapResult]] = []

        def mean_iou(iou: np.ndarray) -> BootstrapResult:
            return mean_iou_ci(iou, n_boot, seed, gt.frame_clusters())

        def start_mean_iou(iou: np.ndarray) -> None:
            started.append(pool.submit(mean_iou, iou))

        # the frames' clusters are asked for after the IoUs: the data thread builds them meanwhile
        scores = score_rows(preds, gt, matched, rule=rule, iou_ready=start_mean_iou)
        clusters = gt.frame_clusters()
        accuracy = accuracy_intervals(scores, n_boot, seed, clusters, pool)  # drawn there, beside the breakdowns
        if features is not None:
            features.result()
        table = sample_table(scores, gt)
        warnings, run = _run_warnings(preds, gt, table, matched)
        summary = aggregate(table, n_boot=n_boot, seed=seed, mean_iou=started[0], accuracy=accuracy)
    return _report(preds, gt, table, matched, summary, warnings, run, rule)


def _run_warnings(preds: Any, gt: Any, table: SampleTable, matched: Any) -> tuple[list[str], dict[str, Any]]:
    """The report's warnings (data, join, box formats, data hash) and the run metadata."""
    warnings = [*gt.warnings, *matched.warnings]
    if _looks_normalised(preds):
        warnings.append(
            "every predicted box lies within [0, 1.5]: normalised coordinates? The scorer never rescales; "
            "boxes must be pixels [x, y, w, h]"
        )
    corners = _xyxy_reading(preds, table)
    if corners is not None:
        warnings.append(
            f"every predicted box has w > x and h > y, and read as [x1, y1, x2, y2] the boxes would have "
            f"mean IoU {corners[1]:.3f} instead of {corners[0]:.3f}: were they written as xyxy? Pass "
            "--box-format xyxy if so (this score reads them as [x, y, w, h], as given)"
        )
    run = preds.meta or {}
    data_sha = gt.sha256
    recorded = run.get("data_sha256") if isinstance(run, dict) else None
    recorded_list = recorded if isinstance(recorded, list) else [recorded]  # merged runs list every part's data
    if recorded and data_sha not in recorded_list:
        shown = ", ".join(f"{str(sha)[:12]}..." for sha in recorded_list)
        warnings.append(
            f"the run metadata says the predictions were made on data sha256 {shown} "
            f"but {gt.path.name} has sha256 {data_sha[:12]}..."
        )
    return warnings, run


def _report(
    preds: Any,
    gt: Any,
    table: SampleTable,
    matched: Any,
    summary: dict[str, Any],
    warnings: list[str],
    run: dict[str, Any],
    rule: str,
) -> Report:
    """The :class:`Report`: the summary's keys in their documented order, with provenance."""
    from evaluators.compute import rule_text
    from evaluators.taxonomy import TAXONOMY_VERSION
    from llmrg_data import __version__
    from llmrg_data.fileio import sha256_file
    from llmrg_data.schema import SCHEMA_VERSION

    data_sha = gt.sha256
    ordered: dict[str, Any] = {
        key: summary[key] for key in ("n", "hits", "acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
    }
    ordered["ci95"] = summary["ci95"]
    ordered["rule"] = rule_text(rule)
    if "official" in summary:
        ordered["official"] = summary["official"]
    ordered["taxonomy_version"] = f"column:{gt.tags_column}" if getattr(gt, "tags_column", None) else TAXONOMY_VERSION
    ordered["breakdowns"] = summary["breakdowns"]
    ordered["failures"] = {**summary["failures"], "ignored_not_in_data": matched.extra}
    ordered["failures"]["data_rows_without_target"] = gt.dropped_null_targets
    ordered["warnings"] = warnings
    ordered["bootstrap"] = summary["bootstrap"]
    ordered["provenance"] = {
        "predictions_file": str(preds.path),
        "predictions_format": preds.format,
        "predictions_sha256": preds.sha256 or sha256_file(preds.path),
        "box_format": preds.box_format,
        "data_file": str(gt.path),
        "data_sha256": data_sha,
        "dataset": gt.dataset,
        "split": gt.split,
        "schema_version": gt.meta.get("schema_version", SCHEMA_VERSION),
        "toolkit_version": __version__,
        "scorer_version": SCORER_VERSION,
        "run_metadata": preds.meta_source,
    }
    ordered["run"] = run
    return Report(summary=_json_clean(ordered), table=table, warnings=warnings)


def _json_clean(value: Any) -> Any:
    """NaN/inf -> None, numpy scalars -> Python (so the dict is strict JSON)."""
    if isinstance(value, dict):
        return {k: _json_clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
