"""export model-index: a board's re-scored results as HF model-index YAML and Papers-with-Code rows."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from leaderboard.model_index import dump_yaml, export_model_index, read_pwc_rows
from llmrg_data.errors import InputError
from llmrg_data.fileio import sha256_file, write_json_atomic


def _report(dataset: str, split: str, acc: float, n: int, rule: str = "official: IoU > t") -> dict:
    return {
        "n": n,
        "acc@0.5": acc,
        "acc@0.25": acc + 0.1,
        "acc@0.75": acc - 0.2,
        "acc@[0.5:0.95]": acc - 0.25,
        "mean_iou": acc - 0.05,
        "ci95": {"acc@0.5": [acc - 0.03, acc + 0.03]},
        "rule": rule,
        "provenance": {
            "dataset": dataset,
            "split": split,
            "predictions_sha256": "ab" * 32,
            "data_sha256": "cd" * 32,
            "scorer_version": "1.0",
            "toolkit_version": "0.1.0",
        },
    }


def _rescored(board: Path, entry_id: str, name: str, reports: list[dict], **meta: object) -> None:
    entry = board / "entries" / entry_id
    (entry / "results").mkdir(parents=True)
    predictions = entry / "predictions.jsonl"
    predictions.write_text('{"sample_id": "a", "box": [1, 2, 3, 4]}\n')
    payload = {
        "id": entry_id,
        "name": name,
        "kind": "rescored",
        "predictions": {"file": predictions.name, "sha256": sha256_file(predictions)},
        **meta,
    }
    write_json_atomic(entry / "entry.json", payload)
    for report in reports:
        prov = report["provenance"]
        write_json_atomic(entry / "results" / f"{prov['dataset']}.{prov['split']}.json", report)


@pytest.fixture
def board(tmp_path: Path) -> Path:
    from leaderboard.records import ReportedResult
    from leaderboard.registry import init_board
    from leaderboard.reported import add_reported

    root = tmp_path / "board"
    init_board(root, title="Talk2Car \u2014 re-scored", rule="official")
    _rescored(
        root,
        "llm-rg",
        'LLM-RG "zero-shot" \u00e9t\u00e9 \U0001f697',
        [_report("talk2car", "test", 0.591, 2447), _report("talk2car", "val", 0.6, 1163)],
        paper_url="https://arxiv.org/abs/2501.00001",
        code_url="https://github.com/example/llm-rg",
        date="2025-01-10",
        models={"vlm": "Qwen2-VL-7B"},
    )
    _rescored(root, "c4av", "C4AV baseline", [_report("talk2car", "test", 0.4405, 2447)], baseline=True)
    add_reported(root, "MAC", [ReportedResult("talk2car", "test", 50.51, "official: IoU > 0.5")])
    return root


def test_yaml_round_trips_through_pyyaml_and_huggingface_hub(board: Path, tmp_path: Path) -> None:
    from huggingface_hub import ModelCard
    from huggingface_hub.repocard_data import model_index_to_eval_results

    result = export_model_index(board, tmp_path / "out")
    assert result.entries == 2 and result.skipped_reported == ["mac"]
    text = (tmp_path / "out" / "model-index" / "llm-rg.yaml").read_text(encoding="utf-8")
    payload = yaml.safe_load(text)
    name, results = model_index_to_eval_results(payload["model-index"])
    assert name == 'LLM-RG "zero-shot" \u00e9t\u00e9 \U0001f697'
    by_key = {(r.dataset_split, r.metric_type): r for r in results}
    assert len(by_key) == 10  # 2 splits x 5 metrics
    test_acc = by_key[("test", "acc@0.5")]
    assert test_acc.metric_value == 59.1
    assert test_acc.metric_name == "Acc@0.5 (IoU > 0.5)"
    assert test_acc.metric_config == "official"
    assert test_acc.metric_args["rule"] == "official: IoU > t"
    assert test_acc.metric_args["ci95"] == [56.1, 62.1]
    assert test_acc.metric_args["n"] == 2447
    assert test_acc.verified is False
    assert test_acc.task_type == "referring-expression-comprehension"
    assert test_acc.dataset_type == "talk2car" and test_acc.dataset_name == "Talk2Car"
    assert test_acc.source_name is None  # no --source-url: the Hub wants a url with a source name
    assert by_key[("val", "mean_iou")].metric_value == 0.55  # a fraction, as the terminal and the page show it
    assert by_key[("test", "acc@[0.5:0.95]")].metric_name == "Acc@[0.5:0.95] (IoU > t, t = 0.5:0.05:0.95)"
    # The real reader of a model card: README front matter -> ModelCardData.eval_results.
    readme = tmp_path / "README.md"
    readme.write_text(f"---\n{text}---\n\n# LLM-RG\n", encoding="utf-8")
    card = ModelCard.load(readme)
    assert card.data.model_name == name
    assert {(r.dataset_split, r.metric_type, r.metric_value) for r in card.data.eval_results} == {
        (r.dataset_split, r.metric_type, r.metric_value) for r in results
    }


def test_pwc_rows_have_links_rule_and_values(board: Path, tmp_path: Path) -> None:
    export_model_index(board, tmp_path / "out", metrics=["acc@0.5"])
    rows = read_pwc_rows(tmp_path / "out" / "papers-with-code.json")
    assert [(r["entry_id"], r["split"], r["value"]) for r in rows] == [
        ("c4av", "test", 44.05),
        ("llm-rg", "val", 60.0),
        ("llm-rg", "test", 59.1),
    ]
    row = rows[2]
    assert row["task"] == "Referring Expression Comprehension"
    assert row["dataset"] == "Talk2Car" and row["metric"] == "Acc@0.5 (IoU > 0.5)"
    assert row["paper_url"] == "https://arxiv.org/abs/2501.00001"
    assert row["code_url"] == "https://github.com/example/llm-rg"
    assert row["rule"] == "official: IoU > t" and row["n"] == 2447 and row["ci95"] == [56.1, 62.1]
    assert row["models"] == {"vlm": "Qwen2-VL-7B"}
    assert rows[0]["baseline"] is True and rows[0]["paper_url"] is None
    assert "MAC" not in {r["model"] for r in rows}


def test_dataset_ids_source_url_and_paper_rule(tmp_path: Path) -> None:
    from leaderboard.registry import init_board

    root = tmp_path / "board"
    init_board(root, rule="paper")
    _rescored(root, "m", "M", [_report("talk2car", "val", 0.5, 10, rule="paper: IoU >= t")])
    export_model_index(
        root, tmp_path / "out", dataset_ids={"talk2car": "me/talk2car"}, source_url="https://example.org/board/"
    )
    payload = yaml.safe_load((tmp_path / "out" / "model-index" / "m.yaml").read_text())
    result = payload["model-index"][0]["results"][0]
    assert result["dataset"] == {"type": "me/talk2car", "name": "Talk2Car", "split": "val"}
    assert result["source"] == {"name": "Leaderboard", "url": "https://example.org/board/"}
    assert result["metrics"][0]["name"] == "Acc@0.5 (IoU >= 0.5)"
    assert result["metrics"][0]["config"] == "paper"


def test_dump_yaml_quotes_every_string_safely() -> None:
    tricky = ["yes", "no", "null", "1e3", "- dash", "a: b", "#hash", 'quote"back\\slash', "tab\tnew\nline", "\x07bell"]
    payload = {"list": [{"value": t} for t in tricky], "plain": tricky, "empty": [], "nothing": None}
    assert yaml.safe_load(dump_yaml(payload)) == payload


def test_board_without_rescored_entries_is_one_clear_error(tmp_path: Path) -> None:
    from leaderboard.records import ReportedResult
    from leaderboard.reported import add_reported

    root = tmp_path / "board"
    add_reported(root, "MAC", [ReportedResult("talk2car", "test", 50.51, "official: IoU > 0.5")])
    with pytest.raises(InputError, match="no re-scored results to export .1 reported entries"):
        export_model_index(root, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_cli_writes_files_and_rejects_bad_input(cli, board: Path, tmp_path: Path) -> None:
    result = cli("export", "model-index", "--board", board, "--out", tmp_path / "out", "--dataset-id", "talk2car=a/b")
    assert result.code == 0, result
    assert "wrote 2 model-index block(s) and 15 Papers-with-Code row(s)" in result.stdout
    assert "1 reported entries skipped" in result.stderr
    rows = json.loads((tmp_path / "out" / "papers-with-code.json").read_text())
    assert len(rows) == 15
    bad = cli("export", "model-index", "--board", board, "--out", tmp_path / "x", "--dataset-id", "talk2car")
    assert bad.code == 2 and "--dataset-id 'talk2car' must be DATASET=ORG/NAME" in bad.stderr
    bad = cli("export", "model-index", "--board", board, "--out", tmp_path / "x", "--metric", "f1")
    assert bad.code == 2 and "unknown metric(s) f1" in bad.stderr
    missing = cli("export", "model-index", "--board", tmp_path / "nope", "--out", tmp_path / "x")
    assert missing.code == 2 and "board folder not found" in missing.stderr
    assert "Traceback" not in bad.stderr + missing.stderr
    assert not (tmp_path / "x").exists()


def test_export_of_a_board_built_by_the_leaderboard_and_the_scorer(tmp_path: Path) -> None:
    from huggingface_hub.repocard_data import model_index_to_eval_results

    import leaderboard
    from llmrg_data.demo import generate_demo_talk2car
    from llmrg_data.loaders.talk2car import prepare_talk2car

    root = generate_demo_talk2car(tmp_path / "t2c", n_frames=6, seed=1)
    data = prepare_talk2car(root, tmp_path / "prepared").paths["val"]
    import pandas as pd

    frame = pd.read_parquet(data)
    preds = tmp_path / "half.jsonl"
    lines = []
    for index, row in enumerate(frame.itertuples()):
        x, y, w, h = (float(v) for v in row.target_box)
        box = [x, y, w, h] if index % 2 == 0 else [x + 3 * w, y, w, h]
        lines.append(json.dumps({"sample_id": row.sample_id, "box": box}))
    preds.write_text("\n".join(lines) + "\n")
    board = tmp_path / "board"
    leaderboard.init_board(board, rule="official")
    leaderboard.add(board, preds, [data], name="Half right", code_url="https://example.org/code")
    stored = json.loads((board / "entries" / "half-right" / "results" / "talk2car.val.json").read_text())
    result = export_model_index(board, tmp_path / "out", metrics=["acc@0.5"])
    assert result.entries == 1 and result.rows == 1
    payload = yaml.safe_load((tmp_path / "out" / "model-index" / "half-right.yaml").read_text())
    _, results = model_index_to_eval_results(payload["model-index"])
    assert results[0].metric_value == round(100 * stored["acc@0.5"], 2)
    assert results[0].metric_value == round(100 * ((len(frame) + 1) // 2) / len(frame), 2)
    assert results[0].metric_args["rule"] == stored["rule"] and results[0].metric_config == "official"
    row = read_pwc_rows(tmp_path / "out" / "papers-with-code.json")[0]
    assert row["code_url"] == "https://example.org/code" and row["value"] == results[0].metric_value
