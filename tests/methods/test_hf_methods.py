"""Every model method runs on the demo data with tiny random-weight transformers models, and scores.

The run configs select backend "hf" with local folders, so the factory, the loaders, batching,
images, crops, the disk cache and the runner all run for real; the random models answer noise, so
the rows end in parse failures resolved by the declared fallback, which the summary must count.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest

pytest.importorskip("torch", reason="the [models] extra (torch) is not installed")
pytest.importorskip("transformers", reason="the [models] extra (transformers) is not installed")


def _torchvision_works() -> bool:
    try:
        import torchvision  # noqa: F401
    except Exception:  # noqa: BLE001 - a CUDA torchvision beside a CPU torch raises RuntimeError
        return False
    return True


TORCHVISION = _torchvision_works()

from methods.records import BACKEND_ERROR  # noqa: E402

pytestmark = pytest.mark.models
ROWS = 4


@pytest.fixture(scope="module")
def setup(tmp_path_factory) -> dict[str, Path]:
    from llmrg_data.demo import generate_demo_talk2car
    from llmrg_data.loaders.talk2car import prepare_talk2car
    from methods.backends.hf_tiny import build_tiny_causal_lm, build_tiny_grounding_dino, build_tiny_qwen2_vl

    root = tmp_path_factory.mktemp("hf-methods")
    source = generate_demo_talk2car(root / "talk2car", n_frames=3, seed=1)
    prepared = prepare_talk2car(source, root / "prepared", proposals=source / "talk2car_w_rpn_no_duplicates.json")
    return {
        "root": root,
        "source": source,
        "val": prepared.paths["val"],
        "llm": build_tiny_causal_lm(root / "models" / "tiny-llm"),
        "vlm": build_tiny_qwen2_vl(root / "models" / "tiny-vlm") if TORCHVISION else None,
        "detector": build_tiny_grounding_dino(root / "models" / "tiny-gdino"),
    }


# case -> (method, options, roles the config gives, roles that must be called)
CASES = {
    "naive-vlm": ("naive-vlm", {"box_format": "qwen2-vl", "max_tokens": 12}, ("vlm",), ("vlm",)),
    "crops-vlm": ("crops-vlm", {"max_tokens": 8}, ("vlm",), ("vlm",)),
    "boxes-captions-vlm": (
        "boxes-captions-vlm",
        {"max_tokens": 8, "caption_max_tokens": 6},
        ("vlm", "captioner"),
        ("vlm", "captioner"),
    ),
    "llm-rg-data": (
        "llm-rg",
        {"candidates": "data", "captions": "vlm", "caption_max_tokens": 6, "max_tokens": 8},
        ("llm", "vlm"),
        ("llm", "vlm"),
    ),
    # The random LLM's extraction is noise, so the detector and captioner run only when it names something.
    "llm-rg-detector": (
        "llm-rg",
        {
            "candidates": "detector",
            "captions": "vlm",
            "caption_max_tokens": 6,
            "extract_max_tokens": 8,
            "max_tokens": 8,
        },
        ("llm", "vlm", "detector"),
        ("llm",),
    ),
    "llm-wrapper": ("llm-wrapper", {"max_tokens": 8}, ("llm",), ("llm",)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_model_method_runs_on_demo_data_and_scores(case, setup):
    from evaluators import score_predictions
    from methods import load_method, run_method

    name, options, roles, called = CASES[case]
    if "vlm" in roles and not TORCHVISION:
        pytest.skip("transformers 5's Qwen2-VL processor needs torchvision (not installed)")
    options = {k: v for k, v in options.items() if k in load_method(name).options}
    models = {role: setup["vlm" if role == "captioner" else role] for role in roles}  # the tiny VLM captions too
    config = {role: {"backend": "hf", "path": str(models[role])} for role in roles}
    if "detector" in roles:
        config["detector"]["box_threshold"] = 0.2
    config.update(
        options=options, images=str(setup["source"]), cache_dir=str(setup["root"] / f"cache-{case}"), limit=ROWS
    )
    out = setup["root"] / "runs" / f"{case}.jsonl"
    summary = run_method(name, setup["val"], out, config=config)
    assert summary.rows == ROWS and summary.complete
    assert set(called) <= set(summary.calls) <= set(roles)
    assert summary.call_failures == {}
    records = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(records) == ROWS
    errors = Counter(r["error"] for r in records if r.get("error"))
    assert summary.errors == dict(errors) and BACKEND_ERROR not in errors
    for record in records:
        assert record["box"] is not None or record.get("error")
        if record.get("error"):
            assert record.get("fallback") in (None, "highest_score")
    meta = json.loads(out.with_suffix(".meta.json").read_text())
    assert meta["models"] == {role: models[role].name for role in roles}  # every configured backend was loaded
    assert all(meta["config"][role]["backend"] == "hf" for role in roles)
    report = score_predictions(out, setup["val"], missing_as_wrong=True)
    assert report.to_dict()["n"] > 0
    if summary.cache.get("captions", {}).get("misses"):  # a rerun reads every caption from the cache
        rerun = run_method(name, setup["val"], setup["root"] / "runs" / f"{case}-again.jsonl", config=config)
        assert rerun.cache["captions"]["misses"] == 0 and rerun.cache["captions"]["hits"] > 0


def test_cli_runs_a_local_model_and_reports_a_missing_one_in_one_line(setup, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "wrapper.jsonl"
    base = [sys.executable, "-m", "llmrg_data.cli.main", "run", "llm-wrapper", "--data", str(setup["val"])]
    done = subprocess.run(
        [
            *base,
            "--out",
            str(out),
            "--llm-path",
            str(setup["llm"]),
            "--limit",
            "2",
            "--set",
            "options.max_tokens=4",
            "-q",
        ],
        capture_output=True,
        text=True,
    )
    # A random tiny model answers nothing readable in 4 tokens: every row failed, said and exit 1.
    rows = [json.loads(line) for line in out.read_text().splitlines()]
    assert len(rows) == 2
    if all(row.get("error") for row in rows):
        assert done.returncode == 1 and "attention: every row failed (2 of 2)" in done.stderr
    else:
        assert done.returncode == 0, done.stderr
    missing = tmp_path / "no-such-model"
    failed = subprocess.run(
        [*base, "--out", str(tmp_path / "x.jsonl"), "--llm-path", str(missing), "-q"], capture_output=True, text=True
    )
    assert failed.returncode == 2
    assert failed.stderr.strip() == (
        f"error: {missing}: model folder not found (models are never downloaded: point at a local folder)"
    )
    assert not (tmp_path / "x.jsonl").exists() or (tmp_path / "x.jsonl").read_text() == ""
