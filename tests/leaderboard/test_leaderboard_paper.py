"""Issue 26: tables a paper can print: the statistics named as stored, names pdflatex can set, reported
bold under one rule, expression types in one order, and the leaderboard CLI's messages."""

from __future__ import annotations

import io
import json
from pathlib import Path

import pytest
from rich.console import Console
from test_leaderboard import write_data, write_predictions
from test_leaderboard_render import write_fake_board

import leaderboard
from leaderboard import ReportedResult, add_reported, build
from leaderboard.board import dumps


def _outputs(board: Path, out: Path) -> dict[str, str]:
    files = build(board, out, ci="pm").files
    return {
        name: files[name].read_text() for name in ("tables.tex", "index.html", "leaderboard.md", "leaderboard.json")
    }


def _set_methods(board: Path, accuracy: str, test: str) -> None:
    """Rewrite every stored result's interval method and every comparison's test method."""
    for path in (board / "entries").glob("*/results/*.json"):
        payload = json.loads(path.read_text())
        payload["bootstrap"]["metrics"]["acc@0.5"]["method"] = accuracy
        path.write_text(dumps(payload))
    for path in (board / "comparisons").glob("*.json"):
        payload = json.loads(path.read_text())
        payload["comparison"]["intervals"]["test"] = test
        path.write_text(dumps(payload))


def test_every_output_names_the_interval_and_test_that_were_stored(tmp_path: Path) -> None:
    board = write_fake_board(tmp_path)
    before = _outputs(board, tmp_path / "before")
    assert "its 95 \\% confidence interval (frame-adjusted Wilson)" in before["tables.tex"]
    assert "exact McNemar test on the same samples, Holm-corrected, 5\\% level" in before["tables.tex"]
    assert 'title="95 % confidence interval (frame-adjusted Wilson) (sorts by its width)"' in before["index.html"]
    assert "(frame-adjusted Wilson), n=" in before["index.html"]  # a breakdown cell's tooltip
    assert "95 % intervals of accuracies frame-adjusted Wilson" in before["index.html"]
    assert "Intervals: the 95 % confidence interval (frame-adjusted Wilson)." in before["leaderboard.md"]
    assert "(frame-adjusted Wilson)" in json.loads(before["leaderboard.json"])["note"]
    assert "Acc@0.5 with 95 % CI (frame-adjusted Wilson), " in before["index.html"]  # the charts' titles
    assert "Acc@0.5 with 95 % CI (frame-adjusted Wilson) per " in before["index.html"]
    for text in before.values():
        assert "bootstrap confidence" not in text

    _set_methods(board, "binned-profiles", "some-new-test")
    after = _outputs(board, tmp_path / "after")
    for name, text in after.items():
        assert "frame-adjusted Wilson" not in text, name
        assert "frame bootstrap (binned)" in text, name
    assert "some-new-test, 5\\% level" in after["tables.tex"]
    assert (
        "(some-new-test, 5 % level)" in after["index.html"] and "(some-new-test, 5 % level)" in after["leaderboard.md"]
    )
    rows = json.loads(after["leaderboard.json"])["splits"][0]["rows"]
    assert rows[0]["ci_method"] == "binned-profiles"


def test_terminal_report_and_comparison_name_their_stored_methods() -> None:
    from llmrg_data.cli.render import print_comparison, print_report

    def text(printer, result) -> str:  # type: ignore[no-untyped-def]
        out = io.StringIO()
        printer(Console(file=out, width=200, color_system=None), result)
        return out.getvalue()

    metrics = {"acc@0.5": "cluster-wilson", "acc@[0.5:0.95]": "profiles", "mean_iou": "profiles"}
    result = {
        "n": 10,
        "hits": 5,
        "rule": "paper: IoU >= 0.5",
        **{k: 0.5 for k in ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")},
        "ci95": {"acc@0.5": [0.4, 0.6]},
        "bootstrap": {"metrics": {k: {"method": v} for k, v in metrics.items()}},
    }
    shown = " ".join(text(print_report, result).split())
    assert "frame-adjusted Wilson (accuracies), frame bootstrap (acc@[0.5:0.95], mean IoU)" in shown
    result["bootstrap"]["metrics"]["acc@0.5"]["method"] = "binned-profiles"
    assert "frame bootstrap (binned) (accuracies)" in " ".join(text(print_report, result).split())
    comparison = {
        "n": 10,
        "rule": "paper",
        "alpha": 0.05,
        "intervals": {"accuracy": "cluster-wilson", "difference": "cluster-agresti-min", "test": "exact-mcnemar-holm"},
        "methods": [{"name": "a", "acc@0.5": 0.5, "ci95": [0.4, 0.6], "group": 1}],
        "pairs": [],
    }
    shown = " ".join(text(print_comparison, comparison).split())
    assert "95 % CI frame-adjusted Wilson" in shown
    assert "95 % CI frame-adjusted Agresti–Min; exact McNemar test on the same samples, Holm-corrected" in shown
    comparison["intervals"]["difference"] = "other-diff"
    assert "95 % CI other-diff;" in " ".join(text(print_comparison, comparison).split())


def test_compare_stores_its_interval_and_test_methods(tmp_path: Path) -> None:
    from evaluators import compare_predictions

    data = write_data(tmp_path, "val")
    a, b = write_predictions(tmp_path, "a", {"val": 50}), write_predictions(tmp_path, "b", {"val": 40})
    summary = compare_predictions([a, b], data, n_boot=0).to_dict()
    assert summary["intervals"] == {
        "accuracy": "cluster-wilson",
        "difference": "cluster-agresti-min",
        "test": "exact-mcnemar-holm",
    }


def test_names_without_a_pdflatex_form_are_refused(tmp_path: Path, cli) -> None:
    data = write_data(tmp_path, "val")
    run = write_predictions(tmp_path, "run", {"val": 50})
    board = tmp_path / "board"
    refused = cli("leaderboard", "add", run, "--board", board, "--data", data, "--name", "定位网络")
    assert refused.code == 2 and "Traceback" not in refused.stderr
    line = " ".join(refused.stderr.split())
    assert "the name '定位网络' cannot be printed in the LaTeX tables: character '定' (U+5B9A)" in line
    assert not (board / "entries").exists()
    reported = cli(
        "leaderboard", "add-reported", "--board", board, "--name", "X", "--dataset", "toy", "--result", "val=50",
        "--rule", "IoU ≥ 0.5 по-русски",
    )  # fmt: skip
    assert reported.code == 2 and "cannot be printed in the LaTeX tables" in reported.stderr
    # Greek letters, accents and TeX's specials are converted.
    ok = cli("leaderboard", "add", run, "--board", board, "--data", data, "--name", "α-Net é &%$#_{}~^\\")
    assert ok.code == 0, ok
    # A board written by hand (or by an older toolkit) with such a name: build exits 2, writes nothing.
    entry_file = next((board / "entries").glob("*/entry.json"))
    payload = json.loads(entry_file.read_text())
    payload["name"] = "한국어 모델"
    entry_file.write_text(dumps(payload))
    built = cli("leaderboard", "build", "--board", board, "--out", tmp_path / "site")
    assert built.code == 2 and "Traceback" not in built.stderr
    line = " ".join(built.stderr.split())
    assert str(entry_file) in line and "name '한국어 모델'" in line and "U+D55C" in line
    assert not (tmp_path / "site").exists()


def test_reported_bold_compares_only_rows_under_the_same_rule(tmp_path: Path) -> None:
    board = write_fake_board(tmp_path)  # Published & Co (IoU > 0.5, 71.0 on test), Paper_method (IoU >= 0.5, 38.7)
    view = leaderboard.site.view_of(leaderboard.load_board(board))[0]
    assert not [r.entry.id for r in view.splits[("toy", "test")].reported if r.bold]
    add_reported(board, "Other official", [ReportedResult("toy", "test", 65.0, "official: IoU > 0.5")])
    view = leaderboard.site.view_of(leaderboard.load_board(board))[0]
    assert [r.entry.id for r in view.splits[("toy", "test")].reported if r.bold] == ["published-co"]
    files = build(board, tmp_path / "site").files
    assert (
        "Bold marks the best reported value among rows counted under the same rule." in files["tables.tex"].read_text()
    )
    assert "best reported value among rows counted under the same rule" in files["index.html"].read_text()


def test_expression_type_columns_in_the_vocabularys_order_in_every_split(tmp_path: Path) -> None:
    board = write_fake_board(tmp_path)
    # The val results count more ordinal than spatial expressions: the columns must not follow the counts.
    for path in (board / "entries").glob("*/results/toy.val.json"):
        payload = json.loads(path.read_text())
        payload["breakdowns"]["expression_type"]["ordinal"]["n"] = 500
        path.write_text(dumps(payload))
    view = leaderboard.site.view_of(leaderboard.load_board(board))[0]
    val = view.breakdowns[("toy", "val", "expression_type")].buckets
    test = view.breakdowns[("toy", "test", "expression_type")].buckets
    assert val == test == ["spatial", "ordinal", "action", "colour"]  # llmrg_data.taxonomy.TAGS, then the rest


@pytest.mark.parametrize("command", ["build", "talk2car"])
def test_help_shows_the_brackets_of_the_ci_option(cli, command: str) -> None:
    result = cli("leaderboard", command, "--help")
    assert result.code == 0
    assert "brackets (value [lo, hi])" in " ".join(result.stdout.replace("│", " ").split())


def test_add_replace_says_what_it_replaced(tmp_path: Path, cli) -> None:
    data = write_data(tmp_path, "val")
    board = tmp_path / "board"
    first, second = (
        write_predictions(tmp_path, "first", {"val": 40}),
        write_predictions(tmp_path, "second", {"val": 70}),
    )
    assert cli("leaderboard", "add", first, "--board", board, "--data", data, "--name", "Method A").code == 0
    result = cli("leaderboard", "add", second, "--board", board, "--data", data, "--name", "Method A", "--replace")
    assert result.code == 0, result
    assert "replaced 'method-a' (Method A, added " in result.stdout and "; toy val 50.00)" in result.stdout


def test_remove_by_display_name_says_which_id_to_use(tmp_path: Path, cli) -> None:
    data = write_data(tmp_path, "val")
    board = tmp_path / "board"
    run = write_predictions(tmp_path, "run", {"val": 40})
    assert cli("leaderboard", "add", run, "--board", board, "--data", data, "--name", "Category Match").code == 0
    result = cli("leaderboard", "remove", "Category Match", "--board", board)
    assert result.code == 2
    line = " ".join(result.stderr.split())
    assert "no entry with id 'Category Match': 'Category Match' is the name of entry 'category-match'" in line


def test_add_on_a_split_the_file_does_not_cover_names_the_flag_and_the_fix(tmp_path: Path, cli) -> None:
    val, test = write_data(tmp_path, "val"), write_data(tmp_path, "test")
    run = write_predictions(tmp_path, "val-only", {"val": 40})
    board = tmp_path / "board"
    result = cli("leaderboard", "add", run, "--board", board, "--data", val, "--data", test, "--name", "V")
    assert result.code == 2 and "Traceback" not in result.stderr
    line = " ".join(result.stderr.split())
    assert "data_path=" not in line and "wrong split?" in line
    assert f"{val} is in --data already" in line and f"leave {test} out of --data" in line
    alone = cli("leaderboard", "add", run, "--board", board, "--data", test, "--name", "V")
    assert f"pass {val} as --data instead of {test}" in " ".join(alone.stderr.split())
