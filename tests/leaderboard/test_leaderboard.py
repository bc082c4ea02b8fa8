"""add, add-reported, rescore and build end to end with the real scorer, through the CLI and the API."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import leaderboard
from leaderboard import ReportedResult, load_board
from llmrg_data.errors import InputError
from llmrg_data.schema import provenance, rows_to_table, write_table

N = 80
EXPRESSIONS = (
    "park behind the red car on the left",
    "follow the white truck",
    "stop next to the walking pedestrian",
    "pull up beside the second car from the left",
)


def _box(i: int) -> list[float]:
    return [float(40 + 15 * (i % 60)), float(300 + (i % 7) * 10), 60.0, 40.0]


def write_data(root: Path, split: str, nudge_first: bool = False) -> Path:
    """A prepared split of N toy rows (``nudge_first``: the first target box moved by one pixel)."""
    rows = []
    for i in range(N):
        rows.append(
            {
                "sample_id": f"{split}-{i:03d}",
                "dataset": "toy",
                "split": split,
                "expression": EXPRESSIONS[i % len(EXPRESSIONS)],
                "frame_id": f"{split}-frame-{i // 2}",
                "image_width": 1600,
                "image_height": 900,
                "target_box": [_box(i)[0] + 1, *_box(i)[1:]] if nudge_first and i == 0 else _box(i),
                "target_category": "vehicle.car" if i % 3 else "human.pedestrian.adult",
            }
        )
    path = root / "data" / f"{split}.parquet"
    write_table(rows_to_table(rows), path, provenance("toy", split, []))
    return path


def write_predictions(root: Path, name: str, split_hits: dict[str, int], extra: dict | None = None) -> Path:
    """JSONL predictions hitting the first ``hits`` samples of each split exactly and missing the rest."""
    lines = []
    for split, hits in split_hits.items():
        for i in range(N):
            box = _box(i) if i < hits else [1500.0, 10.0, 20.0, 20.0]
            lines.append(json.dumps({"sample_id": f"{split}-{i:03d}", "box": box}))
    path = root / "runs" / f"{name}.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    if extra is not None:
        path.with_suffix(".meta.json").write_text(json.dumps(extra))
    return path


def snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture()
def data(tmp_path: Path) -> dict[str, Path]:
    return {split: write_data(tmp_path, split) for split in ("val", "test")}


@pytest.fixture()
def board(tmp_path: Path) -> Path:
    path = tmp_path / "board"
    leaderboard.init_board(path, title="Toy", rule="paper", n_boot=200)
    return path


def test_add_scores_copies_and_compares(tmp_path: Path, data: dict[str, Path], board: Path) -> None:
    run_meta = {
        "method": "llm-rg",
        "method_version": "1.2",
        "models": {"llm": "toy-llm"},
        "date": "2026-02-03T10:00:00",
    }
    strong = write_predictions(tmp_path, "strong", {"val": 64, "test": 60}, extra=run_meta)
    entry = leaderboard.add(
        board, strong, [data["val"], data["test"]], name="Strong", paper_url="https://e.org/p", copy_predictions=True
    )
    assert entry.id == "strong" and entry.kind == "rescored"
    assert entry.results[("toy", "val")]["acc@0.5"] == pytest.approx(64 / N)
    assert entry.results[("toy", "test")]["acc@0.5"] == pytest.approx(60 / N)
    assert entry.meta["models"] == {"llm": "toy-llm"} and entry.meta["date"] == "2026-02-03"
    assert entry.meta["method_version"] == "1.2"
    copied = board / "entries" / "strong" / "predictions.jsonl"
    assert copied.read_bytes() == strong.read_bytes()
    assert (board / "entries" / "strong" / "predictions.meta.json").is_file()
    assert not (board / "comparisons").exists() or not any((board / "comparisons").iterdir())

    twin = write_predictions(tmp_path, "twin", {"val": 63, "test": 60})
    weak = write_predictions(tmp_path, "weak", {"val": 20, "test": 16})
    leaderboard.add(board, twin, [data["val"], data["test"]], name="Twin")
    leaderboard.add(board, weak, [data["val"], data["test"]], name="Weak", baseline=True)
    loaded = load_board(board)
    assert set(loaded.comparisons) == {("toy", "val"), ("toy", "test")}
    assert set(loaded.comparisons[("toy", "test")]["entries"]) == {"strong", "twin", "weak"}

    # Per-bucket comparisons, from the scorer on each bucket's rows, give the breakdown's underline.
    buckets = loaded.comparisons[("toy", "val")]["breakdowns"]["expression_type"]
    assert buckets and all(len(b["pairs"]) == 3 for b in buckets.values())
    from leaderboard.tables import board_view

    view = board_view(loaded)
    breakdown = view.breakdowns[("toy", "val", "expression_type")]
    assert breakdown.significance
    cells = {entry.id: cells for entry, cells in breakdown.rows}
    # twin misses one sample strong hits (val-063): in that sample's buckets twin is tied, not best.
    from evaluators import expression_tags

    underlined = {b for b in breakdown.buckets if cells["twin"][b].underline}
    assert underlined == set(expression_tags(EXPRESSIONS[63 % len(EXPRESSIONS)])) == {"spatial", "ordinal"}
    assert all(cells["strong"][b].bold for b in underlined)
    assert not any(cells["weak"][b].underline or cells["weak"][b].bold for b in breakdown.buckets)

    result = leaderboard.build(board, tmp_path / "site")
    assert result.stale == []
    summary = json.loads(result.files["leaderboard.json"].read_text())
    test_rows = {r["id"]: r for s in summary["splits"] if s["split"] == "test" for r in s["rows"]}
    # strong and twin hit the same 60 samples: statistically tied, same rank; weak is clearly worse.
    assert test_rows["strong"]["rank"] == test_rows["twin"]["rank"] == 1
    assert test_rows["weak"]["rank"] == 3
    assert test_rows["strong"]["acc@0.5"] == pytest.approx(75.0)
    lo, hi = test_rows["strong"]["ci95"]
    assert lo < 75.0 < hi


def test_bad_predictions_are_refused_and_board_unchanged(
    tmp_path: Path, data: dict[str, Path], board: Path, cli
) -> None:
    good = write_predictions(tmp_path, "good", {"val": 50})
    leaderboard.add(board, good, [data["val"]], name="Good")
    before = snapshot(board)
    bad = tmp_path / "runs" / "bad.jsonl"
    lines = good.read_text().splitlines()
    lines[3] = json.dumps({"sample_id": "val-003", "box": None})  # a null box needs an error
    bad.write_text("\n".join(lines) + "\n")
    result = cli("leaderboard", "add", bad, "--board", board, "--data", data["val"], "--name", "Bad")
    assert result.code == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("error: ")]
    assert len(errors) == 1 and "Traceback" not in result.stderr
    assert errors[0] == f"error: {bad}: line 4 (sample_id val-003): box is null without an 'error' " + (
        '(a null box must say why, e.g. "error": "parse_failure")'
    )
    assert snapshot(board) == before
    fresh = tmp_path / "fresh-board"
    assert cli("leaderboard", "add", bad, "--board", fresh, "--data", data["val"], "--name", "Bad").code == 2
    assert not fresh.exists()  # a refused first entry does not even create the board
    unsafe = cli(
        "leaderboard",
        "add",
        good,
        "--board",
        fresh,
        "--data",
        data["val"],
        "--name",
        "G",
        "--paper-url",
        "javascript:alert(1)",
    )
    assert unsafe.code == 2 and "--paper-url 'javascript:alert(1)' must be an absolute http(s) URL" in unsafe.stderr
    assert not fresh.exists()
    for date in ("2026-13-01", "2026-02-30", "26-01-01"):
        wrong = cli("leaderboard", "add", good, "--board", fresh, "--data", data["val"], "--name", "G", "--date", date)
        assert wrong.code == 2 and f"--date {date!r} must be a date: YYYY, YYYY-MM or YYYY-MM-DD" in wrong.stderr
    assert not fresh.exists()


def test_partial_predictions_are_refused_with_the_boards_advice(
    tmp_path: Path, data: dict[str, Path], board: Path, cli
) -> None:
    """A board has no missing_as_wrong: its refusal of a partial file says what it takes, not an option it lacks."""
    partial = write_predictions(tmp_path, "partial", {"val": 50})
    partial.write_text("\n".join(partial.read_text().splitlines()[:70]) + "\n")
    result = cli("leaderboard", "add", partial, "--board", board, "--data", data["val"], "--name", "Partial")
    assert result.code == 2 and "Traceback" not in result.stderr
    assert "10 of the 80 sample ids in the data (toy val, val.parquet) have no prediction" in result.stderr
    assert "a board ranks complete predictions only" in result.stderr and "missing_as_wrong" not in result.stderr
    with pytest.raises(InputError, match="a board ranks complete predictions only"):
        leaderboard.add(board, partial, [data["val"]], name="Partial")


def test_duplicate_id_refused_and_replace(tmp_path: Path, data: dict[str, Path], board: Path) -> None:
    first = write_predictions(tmp_path, "first", {"val": 40})
    leaderboard.add(board, first, [data["val"]], name="Method A")
    second = write_predictions(tmp_path, "second", {"val": 70})
    with pytest.raises(InputError, match="an entry with id 'method-a' exists"):
        leaderboard.add(board, second, [data["val"]], name="Method A")
    entry = leaderboard.add(board, second, [data["val"]], name="Method A", replace=True)
    assert entry.results[("toy", "val")]["acc@0.5"] == pytest.approx(70 / N)
    assert [p.name for p in (board / "entries").iterdir()] == ["method-a"]


def test_add_reported_cli_and_output_marks(tmp_path: Path, data: dict[str, Path], board: Path, cli) -> None:
    pred = write_predictions(tmp_path, "mine", {"test": 44})
    assert cli("leaderboard", "add", pred, "--board", board, "--data", data["test"], "--name", "Mine").code == 0
    result = cli(
        "leaderboard", "add-reported", "--board", board, "--name", "Old <b>net</b>", "--dataset", "toy",
        "--result", "test=63.1", "--rule", "official", "--source", "A leaderboard", "--note", "published as AP50",
    )  # fmt: skip
    assert result.code == 0, result
    entry = load_board(board).entry("old-b-net-b")
    assert entry is not None and entry.reported == [
        ReportedResult("toy", "test", 63.1, "official: IoU > 0.5", "acc@0.5", "A leaderboard", "published as AP50")
    ]
    bad = cli(
        "leaderboard", "add-reported", "--board", board, "--name", "X", "--dataset", "toy",
        "--result", "test=163", "--rule", "paper",
    )  # fmt: skip
    assert bad.code == 2 and "--result 'test=163': 163 is not a percentage in [0, 100]" in bad.stderr
    built = cli("leaderboard", "build", "--board", board, "--out", tmp_path / "site")
    assert built.code == 0, built
    page = (tmp_path / "site" / "index.html").read_text()
    assert "Old &lt;b&gt;net&lt;/b&gt;" in page and "<b>net</b>" not in page
    assert 'tbody class="reported"' in page
    markdown = (tmp_path / "site" / "leaderboard.md").read_text()
    assert "| – | Old &lt;b&gt;net&lt;/b&gt; | 63.10 | – | – | IoU &gt; 0.5 | reported (A leaderboard) |" in markdown


def test_rescore_clears_stale_results(tmp_path: Path, data: dict[str, Path], board: Path, cli) -> None:
    for name, hits in (("one", 30), ("two", 50)):
        leaderboard.add(board, write_predictions(tmp_path, name, {"val": hits}), [data["val"]], name=name)
    result_path = board / "entries" / "one" / "results" / "toy.val.json"
    stored = json.loads(result_path.read_text())
    stored["provenance"]["scorer_version"] = "0.0.1-old"
    stored["acc@0.5"] = 0.99
    result_path.write_text(json.dumps(stored))
    built = cli("leaderboard", "build", "--board", board, "--out", tmp_path / "site")
    assert built.code == 0 and "stale: one: toy val scored by scorer 0.0.1-old" in built.stderr
    strict = cli("leaderboard", "build", "--board", board, "--out", tmp_path / "site", "--fail-on-stale")
    assert strict.code == 2 and "stale result" in strict.stderr
    rescored = cli("leaderboard", "rescore", "--board", board, "--data", data["val"])
    assert rescored.code == 0, rescored
    assert "changed: one toy val: Acc@0.5 99.00 -> 37.50" in rescored.stdout
    assert leaderboard.build(board, tmp_path / "site").stale == []


def test_rescore_without_data_names_the_split(tmp_path: Path, data: dict[str, Path], board: Path) -> None:
    leaderboard.add(board, write_predictions(tmp_path, "solo", {"val": 30}), [data["val"]], name="Solo")
    moved = data["val"].rename(data["val"].with_name("elsewhere.parquet"))
    with pytest.raises(InputError, match="no data for toy val: pass data="):
        leaderboard.rescore(board)
    assert leaderboard.rescore(board, data=[moved]).scored == [("solo", "toy", "val")]


def test_add_refuses_other_data_for_the_same_split(tmp_path: Path, data: dict[str, Path], board: Path) -> None:
    leaderboard.add(board, write_predictions(tmp_path, "a", {"val": 30}), [data["val"]], name="A")
    other = write_data(tmp_path / "other", "val", nudge_first=True)
    with pytest.raises(InputError, match="differs from the toy val data the board's entries were scored on"):
        leaderboard.add(board, write_predictions(tmp_path, "b", {"val": 30}), [other], name="B")


def test_remove_recompares_the_split(tmp_path: Path, data: dict[str, Path], board: Path, cli) -> None:
    for name, hits in (("one", 30), ("two", 50), ("three", 70)):
        leaderboard.add(board, write_predictions(tmp_path, name, {"val": hits}), [data["val"]], name=name)
    assert set(load_board(board).comparisons[("toy", "val")]["entries"]) == {"one", "two", "three"}
    assert cli("leaderboard", "remove", "two", "--board", board).code == 0
    loaded = load_board(board)
    assert [e.id for e in loaded.entries] == ["one", "three"]
    assert set(loaded.comparisons[("toy", "val")]["entries"]) == {"one", "three"}
    assert leaderboard.build(board, tmp_path / "site").stale == []
    missing = cli("leaderboard", "remove", "two", "--board", board)
    assert missing.code == 2 and "no entry with id 'two'" in missing.stderr


def test_cli_help_lists_leaderboard(cli) -> None:
    result = cli("leaderboard", "--help")
    assert result.code == 0
    for command in ("add", "add-reported", "rescore", "build", "talk2car"):
        assert command in result.stdout


def test_page_legend_explains_only_the_marks_it_shows(tmp_path: Path, data: dict[str, Path], board: Path) -> None:
    leaderboard.add(board, write_predictions(tmp_path, "solo", {"val": 30}), [data["val"]], name="Solo")
    page = leaderboard.build(board, tmp_path / "site").index.read_text()
    legend = page.split('<p class="legend">', 1)[1].split("</p>", 1)[0] if '<p class="legend">' in page else ""
    assert "Underlined" not in legend and "reported" not in legend and "Bold" not in legend
    leaderboard.add(board, write_predictions(tmp_path, "two", {"val": 70}), [data["val"]], name="Two")
    leaderboard.add_reported(board, "Paper", [ReportedResult("toy", "val", 50.0, "paper: IoU >= 0.5")])
    page = leaderboard.build(board, tmp_path / "site").index.read_text()
    legend = page.split('<p class="legend">', 1)[1].split("</p>", 1)[0]
    assert "<b>Bold</b>: best re-scored value." in legend and "<b>reported</b>" in legend
    assert "Bold in their block" not in legend  # a lone reported value is not "best" of anything
