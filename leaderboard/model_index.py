"""A board's re-scored results as Hugging Face ``model-index`` blocks and Papers-with-Code-style rows.

    result = export_model_index("boards/talk2car", "exports/")
    # exports/model-index/<entry-id>.yaml   the model card metadata of one entry (paste between the
    #                                       README's '---' fences; huggingface_hub reads it as EvalResults)
    # exports/papers-with-code.json         one row per entry, split and metric: task, dataset, split,
    #                                       metric name and value, paper and code links, rule, CI, n
    blocks = model_index(board)             # {entry_id: {"model-index": [...]}} in memory
    rows = pwc_rows(board)                  # [{"task": ..., "metric": ..., "value": ...}, ...]
    text = dump_yaml(blocks["llm-rg"])      # the YAML text (no PyYAML needed)

Only re-scored entries are exported: their numbers come from the scorer's stored results (accuracies
in percent, as on the board: the scorer's fractions x 100, two decimals; mean IoU a fraction with
three decimals, as the page and the terminal show it). Entries
of kind ``reported`` (published numbers without predictions) are skipped and counted. Every metric
carries the hit rule it was counted with (``official: IoU > 0.5`` or ``paper: IoU >= 0.5``) in its
name and arguments, with the 95 % CI, the number of samples and the sha256 of the predictions;
``verified`` is always false (only Hugging Face's evaluation service may set it).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from llmrg_data.errors import InputError

if TYPE_CHECKING:
    from leaderboard.records import Board

TASK_TYPE = "referring-expression-comprehension"
TASK_NAME = "Referring Expression Comprehension"
METRICS: dict[str, str] = {
    "acc@0.5": "Acc@0.5",
    "acc@0.25": "Acc@0.25",
    "acc@0.75": "Acc@0.75",
    "acc@[0.5:0.95]": "Acc@[0.5:0.95]",
    "mean_iou": "mIoU",
}
THRESHOLDS = {"acc@0.5": "0.5", "acc@0.25": "0.25", "acc@0.75": "0.75", "acc@[0.5:0.95]": "t, t = 0.5:0.05:0.95"}
DATASET_NAMES = {
    "talk2car": "Talk2Car",
    "talk2car-nuscenes": "Talk2Car (nuScenes)",
    "talk2car-expr": "Talk2Car-Expr",
    "robot": "Robot captures",
    "demo": "Synthetic demo",
}
MODEL_INDEX_DIR = "model-index"
PWC_FILE = "papers-with-code.json"
_RULE_RE = re.compile(r"IoU\s*(>=|>)\s*([0-9.]+|t\b)")  # the scorer writes "official: IoU > t"
_NON_PRINTABLE = re.compile("[^\x09\x0a\x0d\x20-\x7e\x85\xa0-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")


@dataclass
class ModelIndexResult:
    """What :func:`export_model_index` wrote and what it skipped."""

    files: list[Path] = field(default_factory=list)
    entries: int = 0
    rows: int = 0
    skipped_reported: list[str] = field(default_factory=list)


def _percent(value: Any, metric: str = "acc@0.5") -> float | None:
    """An accuracy in percent (two decimals); mean IoU stays a fraction (three decimals), as everywhere else."""
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        return None
    return round(float(value), 3) if metric == "mean_iou" else round(100.0 * float(value), 2)


def _metric_name(metric: str, rule: str) -> str:
    label = METRICS[metric]
    if metric == "mean_iou":
        return label
    match = _RULE_RE.search(rule or "")
    if match:
        op = match.group(1)
    else:
        op = ">" if _rule_kind(rule) == "official" else ">="
    return f"{label} (IoU {op} {THRESHOLDS[metric]})"


def _rule_kind(rule: str) -> str:
    head = (rule or "").split(":", 1)[0].strip()
    return head if head in ("official", "paper") else "custom"


def _ci(result: Mapping[str, Any], metric: str) -> list[float] | None:
    ci = (result.get("ci95") or {}).get(metric)
    if not isinstance(ci, (list, tuple)) or len(ci) != 2:
        return None
    low, high = _percent(ci[0], metric), _percent(ci[1], metric)
    return None if low is None or high is None else [low, high]


def _dataset_id(dataset: str, dataset_ids: Mapping[str, str] | None) -> str:
    return (dataset_ids or {}).get(dataset, dataset)


def _results(board: Board, metrics: Sequence[str]) -> list[tuple[Any, str, str, dict[str, Any], str, float]]:
    """(entry, dataset, split, report, metric, value) for every re-scored number of the board, in board order."""
    unknown = [m for m in metrics if m not in METRICS]
    if unknown:
        raise InputError(None, f"unknown metric(s) {', '.join(unknown)} (expected {', '.join(METRICS)})")
    out = []
    order = {pair: index for index, pair in enumerate(board.splits())}
    for entry in board.entries:
        if entry.is_reported:
            continue
        for pair in sorted(entry.results, key=lambda p: order.get(p, len(order))):
            report = entry.results[pair]
            for metric in metrics:
                value = _percent(report.get(metric), metric)
                if value is not None:
                    out.append((entry, pair[0], pair[1], report, metric, value))
    return out


def model_index(
    board: Board,
    metrics: Sequence[str] = tuple(METRICS),
    dataset_ids: Mapping[str, str] | None = None,
    task_type: str = TASK_TYPE,
    task_name: str = TASK_NAME,
    source_url: str | None = None,
) -> dict[str, dict[str, Any]]:
    """``{entry_id: {"model-index": [...]}}``: the Hugging Face model card metadata of each re-scored entry."""
    blocks: dict[str, dict[str, Any]] = {}
    grouped: dict[str, dict[tuple[str, str], list[dict[str, Any]]]] = {}
    names: dict[str, str] = {}
    for entry, dataset, split, report, metric, value in _results(board, metrics):
        rule = str(report.get("rule", ""))
        provenance = report.get("provenance") or {}
        args: dict[str, Any] = {"rule": rule, "n": report.get("n")}
        ci = _ci(report, metric)
        if ci is not None:
            args["ci95"] = ci
        for key in ("predictions_sha256", "data_sha256", "scorer_version", "toolkit_version"):
            if provenance.get(key):
                args[key] = provenance[key]
        item = {
            "type": metric,
            "value": value,
            "name": _metric_name(metric, rule),
            "config": _rule_kind(rule),
            "args": args,
            "verified": False,
        }
        grouped.setdefault(entry.id, {}).setdefault((dataset, split), []).append(item)
        names[entry.id] = entry.name
    for entry_id, splits in grouped.items():
        results = []
        for (dataset, split), items in splits.items():
            result: dict[str, Any] = {
                "task": {"type": task_type, "name": task_name},
                "dataset": {
                    "type": _dataset_id(dataset, dataset_ids),
                    "name": DATASET_NAMES.get(dataset, dataset),
                    "split": split,
                },
                "metrics": items,
            }
            if source_url:  # the Hub requires a url with a source name
                result["source"] = {"name": board.config.title, "url": source_url}
            results.append(result)
        blocks[entry_id] = {"model-index": [{"name": names[entry_id], "results": results}]}
    return blocks


def pwc_rows(
    board: Board,
    metrics: Sequence[str] = tuple(METRICS),
    task_name: str = TASK_NAME,
    source_url: str | None = None,
) -> list[dict[str, Any]]:
    """Papers-with-Code-style rows: one per re-scored entry, split and metric (values in percent)."""
    rows = []
    for entry, dataset, split, report, metric, value in _results(board, metrics):
        rule = str(report.get("rule", ""))
        provenance = report.get("provenance") or {}
        rows.append(
            {
                "task": task_name,
                "dataset": DATASET_NAMES.get(dataset, dataset),
                "dataset_id": dataset,
                "split": split,
                "model": entry.name,
                "entry_id": entry.id,
                "metric": _metric_name(metric, rule),
                "metric_id": metric,
                "value": value,
                "ci95": _ci(report, metric),
                "n": report.get("n"),
                "rule": rule,
                "paper_url": entry.meta.get("paper_url"),
                "code_url": entry.meta.get("code_url"),
                "paper_title": entry.meta.get("paper_title"),
                "date": entry.meta.get("date"),
                "models": dict(entry.meta.get("models") or {}),
                "baseline": bool(entry.meta.get("baseline", False)),
                "source": board.config.title,
                "source_url": source_url,
                "predictions_sha256": provenance.get("predictions_sha256"),
                "scorer_version": provenance.get("scorer_version"),
            }
        )
    return rows


def _yaml_scalar(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"cannot write {value!r} to a model card")
        return repr(value)
    text = str(value)
    out = []
    for char in text:
        if char == "\\":
            out.append("\\\\")
        elif char == '"':
            out.append('\\"')
        elif char == "\n":
            out.append("\\n")
        elif char == "\t":
            out.append("\\t")
        elif _NON_PRINTABLE.match(char) or char in "\u2028\u2029\ufeff\x85":
            out.append(f"\\u{ord(char):04x}" if ord(char) <= 0xFFFF else f"\\U{ord(char):08x}")
        else:
            out.append(char)
    return '"' + "".join(out) + '"'


def _is_scalar(value: Any) -> bool:
    return not isinstance(value, (dict, list, tuple))


def _emit_map(mapping: Mapping[str, Any], indent: int, lines: list[str]) -> None:
    pad = " " * indent
    for key, value in mapping.items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_-]*", key):
            raise ValueError(f"key {key!r} is not a plain YAML key")
        if _is_scalar(value) or not value:
            empty = "{}" if isinstance(value, dict) else "[]"
            lines.append(f"{pad}{key}: {_yaml_scalar(value) if _is_scalar(value) else empty}")
        elif isinstance(value, dict):
            lines.append(f"{pad}{key}:")
            _emit_map(value, indent + 2, lines)
        elif all(_is_scalar(v) for v in value):
            lines.append(f"{pad}{key}: [{', '.join(_yaml_scalar(v) for v in value)}]")
        else:
            lines.append(f"{pad}{key}:")
            _emit_list(value, indent, lines)


def _emit_list(items: Sequence[Any], indent: int, lines: list[str]) -> None:
    pad = " " * indent
    for item in items:
        if isinstance(item, dict) and item:
            block: list[str] = []
            _emit_map(item, indent + 2, block)
            block[0] = f"{pad}- {block[0][indent + 2 :]}"
            lines.extend(block)
        elif _is_scalar(item):
            lines.append(f"{pad}- {_yaml_scalar(item)}")
        else:
            raise ValueError("nested lists are not written to model cards")


def dump_yaml(payload: Mapping[str, Any]) -> str:
    """Block-style YAML of a model card metadata mapping (strings double-quoted, keys plain, stable order)."""
    lines: list[str] = []
    _emit_map(payload, 0, lines)
    return "\n".join(lines) + "\n"


def export_model_index(
    board_dir: str | Path,
    out_dir: str | Path,
    metrics: Sequence[str] = tuple(METRICS),
    dataset_ids: Mapping[str, str] | None = None,
    task_type: str = TASK_TYPE,
    task_name: str = TASK_NAME,
    source_url: str | None = None,
) -> ModelIndexResult:
    """Write ``OUT/model-index/<entry-id>.yaml`` per re-scored entry and ``OUT/papers-with-code.json``."""
    from leaderboard.board import load_board
    from llmrg_data.fileio import write_json_atomic, write_text_atomic

    if source_url is not None and not re.match(r"^https?://", source_url):
        raise InputError(None, f"--source-url {source_url!r} must be an http(s) URL")
    board = load_board(board_dir)
    result = ModelIndexResult(skipped_reported=[e.id for e in board.entries if e.is_reported])
    blocks = model_index(board, metrics, dataset_ids, task_type, task_name, source_url)
    if not blocks:
        reason = (
            f" ({len(result.skipped_reported)} reported entries have no re-scored numbers)"
            if result.skipped_reported
            else ""
        )
        raise InputError(board.path, f"the board has no re-scored results to export{reason}")
    rows = pwc_rows(board, metrics, task_name, source_url)
    out = Path(out_dir)
    texts = {entry_id: dump_yaml(block) for entry_id, block in blocks.items()}  # all rendered before any write
    for entry_id, text in texts.items():
        path = out / MODEL_INDEX_DIR / f"{entry_id}.yaml"
        write_text_atomic(path, text)
        result.files.append(path)
    pwc_path = out / PWC_FILE
    write_json_atomic(pwc_path, rows)
    result.files.append(pwc_path)
    result.entries = len(blocks)
    result.rows = len(rows)
    return result


def read_pwc_rows(path: str | Path) -> list[dict[str, Any]]:
    """Read a ``papers-with-code.json`` written by :func:`export_model_index` (a list of row objects)."""
    from llmrg_data.loaders.jsonfile import read_json

    payload = read_json(Path(path))
    if not isinstance(payload, list) or not all(isinstance(row, dict) for row in payload):
        raise InputError(path, "expected a JSON list of row objects")
    return payload
