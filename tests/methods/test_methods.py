"""The registry, the model-free methods, the runner's outputs and its strictness with bad input."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from llmrg_data.cli.main import app
from llmrg_data.errors import InputError
from methods import Method, Prediction, available, load_method, method_infos, run_method
from methods.base import Option
from methods.registry import ENTRY_POINT_GROUP
from methods.scripted import write_test_data

REPO = Path(__file__).resolve().parents[2]
NINE = {
    "llm-rg",
    "naive-vlm",
    "crops-vlm",
    "boxes-captions-vlm",
    "llm-wrapper",
    "oracle",
    "largest",
    "center",
    "category-match",
}


@pytest.fixture()
def data(tmp_path: Path) -> Path:
    return write_test_data(tmp_path, n_rows=6, images=False)


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_pyproject_registers_the_builtins_as_entry_points():
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    table = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["entry-points"][ENTRY_POINT_GROUP]
    assert set(table) == NINE
    assert {name: available()[name] for name in NINE} == table


def test_all_nine_load_and_list():
    assert NINE <= set(available())
    infos = {info.name: info for info in method_infos()}
    assert infos["oracle"].roles == ()
    assert infos["llm-rg"].roles == ("llm", "vlm")
    assert infos["naive-vlm"].options["box_format"].required
    for name in NINE:
        assert load_method(name).name == name
        assert infos[name].description


def test_methods_command_lists_nine():
    result = CliRunner().invoke(app, ["methods"])
    assert result.exit_code == 0, result.output
    for name in NINE:
        assert name in result.output
    verbose = CliRunner().invoke(app, ["methods", "--verbose"])
    assert "box_format" in verbose.output and "required" in verbose.output


def test_unknown_method_is_an_input_error(data, tmp_path):
    with pytest.raises(InputError, match="unknown method 'nope' \\(registered: .*oracle"):
        run_method("nope", data, tmp_path / "p.jsonl")


class Leftmost(Method):
    name = "leftmost"
    description = "The leftmost candidate (a third-party plugin in the tests)."
    options = {"skip": Option(0, "skip this many candidates from the left", int)}

    def predict_batch(self, rows):
        return [
            self.choose(row, row["candidates"], sorted(row["candidates"], key=lambda c: c["box"][0])[self.opts["skip"]])
            for row in rows
        ]


def test_a_third_party_entry_point_runs(monkeypatch, data, tmp_path):
    from importlib.metadata import EntryPoint

    import methods.registry as registry

    module = type(sys)("third_party_plugin")
    module.Leftmost = Leftmost
    monkeypatch.setitem(sys.modules, "third_party_plugin", module)
    extra = EntryPoint("leftmost", "third_party_plugin:Leftmost", ENTRY_POINT_GROUP)
    real = registry.entry_points
    monkeypatch.setattr(registry, "entry_points", lambda group: [*real(group=group), extra])
    assert available()["leftmost"] == "third_party_plugin:Leftmost"
    summary = run_method("leftmost", data, tmp_path / "left.jsonl", {"options": {"skip": 1}})
    assert summary.rows == 6
    assert {r["object_id"] for r in _lines(tmp_path / "left.jsonl")} == {"c1"}  # x=140 is second from the left

    broken = EntryPoint("broken", "no_such_module_xyz:Thing", ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points", lambda group: [*real(group=group), broken])
    with pytest.raises(
        InputError, match="method 'broken' \\(no_such_module_xyz:Thing\\) failed to load: ModuleNotFoundError"
    ):
        load_method("broken")


@pytest.mark.parametrize(
    ("method", "expected"),
    [("oracle", "c2"), ("largest", "c0"), ("center", "c3")],
)
def test_model_free_methods_pick(method, expected, data, tmp_path):
    out = tmp_path / f"{method}.jsonl"
    summary = run_method(method, data, out)
    rows = _lines(out)
    assert [r["object_id"] for r in rows] == [expected] * 6
    assert summary.rows == 6 and summary.errors == {} and summary.complete
    assert all(set(r) <= {"sample_id", "box", "score", "object_id"} for r in rows)


def test_category_match_follows_the_expression(data, tmp_path):
    out = tmp_path / "cm.jsonl"
    run_method("category-match", data, out)
    # truck -> c2; car -> highest-scoring car c0 (0.9 over c3's 0.6); person -> the pedestrian c1.
    assert [r["object_id"] for r in _lines(out)] == ["c2", "c0", "c1"] * 2


def test_category_match_fallback_and_no_candidates(tmp_path):
    from llmrg_data.schema import provenance, rows_to_table, write_table

    base = {"dataset": "t", "split": "val", "frame_id": "f", "image_width": 100, "image_height": 100}
    cands = [
        {"id": "a", "category": "vehicle.car", "box": [0.0, 0.0, 10.0, 10.0], "score": 0.2},
        {"id": "b", "category": "vehicle.car", "box": [20.0, 20.0, 50.0, 50.0], "score": 0.1},
    ]
    rows = [
        {**base, "sample_id": "x1", "expression": "stop next to the dog", "candidates": cands},
        {**base, "sample_id": "x2", "expression": "follow the car", "candidates": []},
    ]
    data = write_table(rows_to_table(rows), tmp_path / "d.parquet", provenance("t", "val", []))
    for fallback, box, object_id in (
        ("highest_score", [0.0, 0.0, 10.0, 10.0], "a"),
        ("largest", [20.0, 20.0, 50.0, 50.0], "b"),
    ):
        out = tmp_path / f"{fallback}.jsonl"
        summary = run_method("category-match", data, out, {"fallback": fallback})
        first, second = _lines(out)
        assert first == {
            "sample_id": "x1",
            "box": box,
            "score": first["score"],
            "object_id": object_id,
            "error": "no_category_match",
            "fallback": fallback,
        }
        assert second == {"sample_id": "x2", "box": None, "error": "no_candidates"}
        assert summary.errors == {"no_candidates": 1, "no_category_match": 1}
        assert summary.fallbacks == {fallback: 1} and summary.null_boxes == 1
    out = tmp_path / "none.jsonl"
    run_method("category-match", data, out, {"fallback": "none"})
    assert _lines(out)[0] == {"sample_id": "x1", "box": None, "error": "no_category_match"}


def test_oracle_without_target(tmp_path):
    from llmrg_data.schema import provenance, rows_to_table, write_table

    row = {
        "sample_id": "t1",
        "dataset": "t",
        "split": "test",
        "frame_id": "f",
        "image_width": 100,
        "image_height": 100,
        "expression": "the car",
        "candidates": [{"id": "a", "box": [1.0, 1.0, 5.0, 5.0]}],
    }
    data = write_table(rows_to_table([row]), tmp_path / "d.parquet", provenance("t", "test", []))
    run_method("oracle", data, tmp_path / "o.jsonl", {"fallback": "none"})
    assert _lines(tmp_path / "o.jsonl") == [{"sample_id": "t1", "box": None, "error": "no_target"}]


def test_metadata_sidecar(data, tmp_path):
    out = tmp_path / "runs" / "largest.jsonl"
    summary = run_method("largest", data, out)
    meta = json.loads((tmp_path / "runs" / "largest.meta.json").read_text())
    for key in (
        "method",
        "method_version",
        "models",
        "config",
        "prompt_hashes",
        "date",
        "toolkit_version",
        "data_sha256",
        "summary",
    ):
        assert key in meta
    from llmrg_data.fileio import sha256_file

    assert meta["method"] == "largest" and meta["status"] == "complete"
    assert meta["data_sha256"] == sha256_file(data)
    assert meta["config"]["fallback"] == "highest_score" and meta["config"]["options"] == {}
    assert meta["summary"]["rows"] == 6 == summary.rows
    assert not (tmp_path / "runs" / ".llmrg-cache").exists()  # model-free runs leave no cache


def test_outputs_load_in_the_scorer(data, tmp_path):
    from evaluators.predictions import load_predictions

    out = tmp_path / "cm.jsonl"
    run_method("category-match", data, out)
    predictions = load_predictions(out)
    assert len(predictions.sample_ids) == 6
    assert predictions.meta["method"] == "category-match"


def test_outputs_score_on_demo_data(tmp_path):
    import evaluators
    from llmrg_data.demo.synthetic import generate_demo_talk2car
    from llmrg_data.loaders.talk2car import prepare_talk2car

    root = generate_demo_talk2car(tmp_path / "t2c", n_frames=6, seed=1)
    prepared = prepare_talk2car(root, tmp_path / "prepared", proposals=root / "talk2car_w_rpn_no_duplicates.json")
    data = prepared.paths["val"]
    scores = {}
    for method in ("oracle", "largest", "center", "category-match"):
        out = tmp_path / f"{method}.jsonl"
        run_method(method, data, out)
        scores[method] = evaluators.score_predictions(out, data).to_dict()["acc@0.5"]
    assert all(0.0 <= s <= 1.0 for s in scores.values())
    assert scores["oracle"] >= max(scores.values())


@pytest.mark.parametrize(
    ("config", "message"),
    [
        ({"fallback": "random"}, "fallback must be one of none, highest_score, largest, got 'random'"),
        ({"batch_size": 0}, "batch_size must be a positive integer, got 0"),
        ({"colour": 1}, "unknown keys \\['colour'\\]"),
        ({"options": {"use_3d": True}}, "unknown options \\['use_3d'\\] for method 'largest' \\(its options: none\\)"),
        ({"method": "oracle"}, "config is for method 'oracle', not 'largest'"),
    ],
)
def test_bad_config_is_one_line(config, message, data, tmp_path):
    with pytest.raises(InputError, match=message):
        run_method("largest", data, tmp_path / "p.jsonl", config)
    assert not (tmp_path / "p.jsonl").exists()


def test_model_methods_need_their_backends(data, tmp_path):
    with pytest.raises(
        InputError, match="method 'llm-wrapper' needs a llm backend: give a \\[llm\\] table or backends={'llm': ...}"
    ):
        run_method("llm-wrapper", data, tmp_path / "p.jsonl")
    # the command names its flags instead
    result = CliRunner().invoke(app, ["run", "llm-wrapper", "--data", str(data), "--out", str(tmp_path / "c.jsonl")])
    assert isinstance(result.exception, InputError)
    assert result.exception.message.endswith(
        "needs a llm backend: give --llm-url/--llm-model or --llm-path or a [llm] table"
    )
    with pytest.raises(
        InputError, match="method 'naive-vlm' needs options.box_format \\(one of qwen2-vl, qwen2.5-vl, gemini"
    ):
        run_method(
            "naive-vlm",
            data,
            tmp_path / "p.jsonl",
            {"vlm": {"backend": "openai", "base_url": "http://x/v1", "model": "m"}},
        )
    with pytest.raises(InputError, match="\\[llm\\] backend 'openai' needs base_url"):
        run_method("llm-wrapper", data, tmp_path / "p.jsonl", {"llm": {"backend": "openai", "model": "m"}})
    with pytest.raises(InputError, match="\\[llm\\] unknown keys \\['temperature'\\]"):
        run_method(
            "llm-wrapper",
            data,
            tmp_path / "p.jsonl",
            {"llm": {"base_url": "http://x/v1", "model": "m", "temperature": 1}},
        )


def test_output_must_be_jsonl(data, tmp_path):
    with pytest.raises(InputError, match="must end in .jsonl"):
        run_method("largest", data, tmp_path / "p.json")


def test_cli_run_and_summary(data, tmp_path):
    out = tmp_path / "runs" / "c.jsonl"
    result = CliRunner().invoke(app, ["run", "center", "--data", str(data), "--out", str(out), "--quiet"])
    assert result.exit_code == 0, result.output
    assert "rows" in result.output and "6 (complete)" in result.output and "parse failures" in result.output
    assert len(_lines(out)) == 6
    as_json = CliRunner().invoke(app, ["run", "center", "--data", str(data), "--out", str(out), "--json"])
    assert json.loads(as_json.output)["resumed_rows"] == 6


def test_cli_bad_input_exits_2_with_one_line(data, tmp_path):
    import subprocess

    config = tmp_path / "run.toml"
    config.write_text("fallback = 'sometimes'\n")
    command = [
        sys.executable,
        "-m",
        "llmrg_data.cli.main",
        "run",
        "largest",
        "--data",
        str(data),
        "--out",
        str(tmp_path / "p.jsonl"),
        "--config",
        str(config),
    ]
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 2
    assert (
        result.stderr.strip()
        == f"error: {config}: fallback must be one of none, highest_score, largest, got 'sometimes'"
    )
    config.write_text("fallback = \n")
    result = subprocess.run(command, capture_output=True, text=True)
    assert result.returncode == 2 and result.stderr.startswith(f"error: {config}: not valid TOML")
    assert "Traceback" not in result.stderr


def test_set_overrides_parse_toml_values():
    from methods.config import parse_overrides

    assert parse_overrides(["options.use_3d=true", "batch_size=8", "llm.model=gemma-3", "prompts.x='a b'"]) == {
        "options": {"use_3d": True},
        "batch_size": 8,
        "llm": {"model": "gemma-3"},
        "prompts": {"x": "a b"},
    }
    with pytest.raises(InputError, match="expected KEY=VALUE"):
        parse_overrides(["use_3d"])


def test_prediction_to_dict_drops_unset_keys():
    assert Prediction("a", [1.0, 2.0, 3.0, 4.0]).to_dict() == {"sample_id": "a", "box": [1.0, 2.0, 3.0, 4.0]}


def test_config_file_paths_are_relative_to_the_file(tmp_path):
    from methods.config import load_config

    folder = tmp_path / "configs"
    folder.mkdir()
    (folder / "run.toml").write_text(
        'images = "imgs"\ncache_dir = "auto"\n[prompts]\nllm_wrapper = "p.txt"\n'
        '[llm]\nbackend = "hf"\npath = "models/gemma"\n[vlm]\nbase_url = "http://x/v1"\nmodel = "m"\n'
    )
    config = load_config(folder / "run.toml")
    assert config["images"] == str(folder / "imgs") and config["cache_dir"] == "auto"
    assert config["prompts"] == {"llm_wrapper": str(folder / "p.txt")}
    assert config["llm"]["path"] == str(folder / "models/gemma") and "path" not in config["vlm"]


def test_custom_prompt_file_is_used_and_hashed(data, tmp_path):
    from llmrg_data.fileio import sha256_file

    template = tmp_path / "mine.txt"
    template.write_text("Command: $expression\n$objects\nImage $width x $height. Index?")
    seen = []

    class Echo:
        name = "echo"

        def chat(self, messages, *, max_tokens=512, json_schema=None):
            seen.append(messages[0]["content"])
            return "1"

        def chat_many(self, conversations, *, max_tokens=512, json_schema=None):
            return [self.chat(c) for c in conversations]

    out = tmp_path / "w.jsonl"
    config = {"prompts": {"llm_wrapper": str(template)}, "options": {"prompt": "labels"}}
    run_method("llm-wrapper", data, out, config, backends={"llm": Echo()})
    assert seen[0].startswith("Command: park behind the truck\nBox 0: car, [10, 60, 130, 150]")
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["prompt_hashes"] == {"llm_wrapper.custom": sha256_file(template)}
    with pytest.raises(InputError, match="prompt override for unknown template 'nope'"):
        run_method(
            "llm-wrapper", data, tmp_path / "x.jsonl", {"prompts": {"nope": str(template)}}, backends={"llm": Echo()}
        )


def test_merge_predictions_of_two_splits(tmp_path) -> None:
    import json

    from llmrg_data.demo import generate_demo_talk2car
    from llmrg_data.errors import InputError
    from llmrg_data.loaders.talk2car import prepare_talk2car
    from methods import merge_predictions, run_method

    root = generate_demo_talk2car(tmp_path / "t2c", n_frames=6)
    prepared = prepare_talk2car(root, tmp_path / "prepared", proposals=root / "talk2car_w_rpn_no_duplicates.json")
    parts = []
    for split, data in prepared.paths.items():
        parts.append(tmp_path / split / "largest.jsonl")
        run_method("largest", data, parts[-1])
    merged = merge_predictions(parts, tmp_path / "largest.jsonl")
    lines = merged.read_text().splitlines()
    assert len(lines) == sum(s.rows for s in prepared.summaries.values())
    meta = json.loads((tmp_path / "largest.meta.json").read_text())
    assert meta["method"] == "largest" and [p["file"] for p in meta["parts"]] == ["largest.jsonl", "largest.jsonl"]
    assert len(meta["data_sha256"]) == 2
    from evaluators import score_predictions

    for data in prepared.paths.values():  # the merged file knows both data files: no data-mismatch warning
        report = score_predictions(merged, data, n_boot=10)
        assert not [w for w in report.warnings if "run metadata" in w]
        assert any("not in the data" in w for w in report.warnings)
    with pytest.raises(InputError, match="is given twice"):
        merge_predictions([parts[0], parts[0]], tmp_path / "twice.jsonl")
    again = tmp_path / "again" / "largest.jsonl"
    run_method("largest", next(iter(prepared.paths.values())), again)  # the split of parts[0]
    with pytest.raises(InputError, match=r"sample_id '\w+' is also in .*largest.jsonl"):
        merge_predictions([parts[0], again], tmp_path / "twice.jsonl")
    with pytest.raises(InputError, match="is a folder; expected the path of a file to write"):
        merge_predictions(parts, tmp_path)
    run_method("center", prepared.paths["val"], tmp_path / "center.jsonl")
    with pytest.raises(InputError, match="differs from largest.jsonl in 'method'"):
        merge_predictions([parts[0], tmp_path / "center.jsonl"], tmp_path / "mixed.jsonl")
    assert not (tmp_path / "twice.jsonl").exists() and not (tmp_path / "mixed.jsonl").exists()
    meta_path = tmp_path / "center.meta.json"
    meta_path.write_text("{oops")
    with pytest.raises(InputError) as info:
        merge_predictions([tmp_path / "center.jsonl"], tmp_path / "broken.jsonl")
    advice = "merge only files written by llmrg-data run"
    assert info.value.line() == f"{meta_path}: run metadata is not valid JSON (line 1 column 2): {advice}"
    meta_path.write_text("[]")
    with pytest.raises(InputError) as info:
        merge_predictions([tmp_path / "center.jsonl"], tmp_path / "broken.jsonl")
    assert info.value.line() == f"{meta_path}: run metadata must be a JSON object, got list: {advice}"
    assert not (tmp_path / "broken.jsonl").exists()


def test_category_match_reads_a_capture_own_labels() -> None:
    from llmrg_data.categories import mentioned_labels

    assert mentioned_labels("hand me the red cup next to the bottles", ["bottle", "cup", "ball"]) == ["cup", "bottle"]
    assert mentioned_labels("the ball", ["box"]) == []
