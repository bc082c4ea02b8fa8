"""Renderers, escaping, ranks and reported rows, on boards written in the board format.

The boards here hold result files shaped like the scorer's ``report.to_dict()`` so that the
renderers are tested without scoring; tests/leaderboard/test_leaderboard.py scores real files end to end.
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path
from typing import Any

import pytest

from leaderboard import ReportedResult, add_reported, build, init_board, load_board
from leaderboard.board import dumps
from leaderboard.escape import html_text, latex_text, markdown_text, safe_url
from leaderboard.evaluator_calls import current_versions
from leaderboard.ranking import rank_groups, ranks_from_groups
from llmrg_data.errors import InputError

SCRIPT_NAME = "<script>alert(1)</script>"
IMG_NAME = "<img src=x onerror=\"document.title='pwned'\">"
LATEX_NAME = r"a_b & c % d # e $ f { g } h ~ i ^ j \ k"
PIPE_NAME = "x | y *bold* [link](http://e.com)"
BUCKETS = {"spatial": 80, "colour": 60, "action": 40, "ordinal": 12}
CATEGORIES = {"car": 120, "pedestrian": 50, "truck": 30}


def fake_report(dataset: str, split: str, acc: float, pred_sha: str, data_sha: str = "d" * 64) -> dict[str, Any]:
    """A dict with the keys of the scorer's report.to_dict() (values made up for rendering)."""
    versions = current_versions()

    def bucket(n: int, shift: float) -> dict[str, Any]:
        value = min(1.0, max(0.0, acc + shift))
        return {"n": n, "acc@0.5": value, "ci95": [max(0.0, value - 0.08), min(1.0, value + 0.08)], "small_n": n < 20}

    return {
        "n": 200,
        "acc@0.5": acc,
        "acc@0.25": min(1.0, acc + 0.1),
        "acc@0.75": max(0.0, acc - 0.2),
        "acc@[0.5:0.95]": max(0.0, acc - 0.15),
        "mean_iou": max(0.0, acc - 0.05),
        "ci95": {"acc@0.5": [acc - 0.035, acc + 0.035]},
        "rule": "paper: IoU >= 0.5",
        "taxonomy_version": versions["taxonomy_version"],
        "breakdowns": {
            "expression_type": {b: bucket(n, 0.02 * i) for i, (b, n) in enumerate(BUCKETS.items())},
            "category": {c: bucket(n, -0.03 * i) for i, (c, n) in enumerate(CATEGORIES.items())},
        },
        "bootstrap": {"metrics": {"acc@0.5": {"method": "cluster-wilson"}, "mean_iou": {"method": "profiles"}}},
        "failures": {"null_box": 2, "outside_image": 0},
        "warnings": [],
        "provenance": {
            "predictions_sha256": pred_sha,
            "data_sha256": data_sha,
            "toolkit_version": versions["toolkit_version"],
            "schema_version": "1.0",
            "scorer_version": versions["scorer_version"],
            "predictions_file": "predictions.jsonl",
            "data_file": "/nonexistent/val.parquet",
            "split": split,
            "dataset": dataset,
        },
        "run": {},
    }


def write_rescored(board: Path, entry_id: str, name: str, accs: dict[str, float], **meta: Any) -> str:
    """An entry folder as `add` writes it, with made-up results per split."""
    folder = board / "entries" / entry_id
    (folder / "results").mkdir(parents=True)
    predictions = folder / "predictions.jsonl"
    predictions.write_text(json.dumps({"sample_id": entry_id, "box": [0, 0, 1, 1]}) + "\n")
    from llmrg_data.fileio import sha256_file

    sha = sha256_file(predictions)
    payload = {
        "id": entry_id,
        "name": name,
        "kind": "rescored",
        "baseline": False,
        "models": {},
        "added": "2026-01-01",
        "predictions": {"file": "predictions.jsonl", "sha256": sha, "original_name": "run.jsonl"},
        **meta,
    }
    (folder / "entry.json").write_text(dumps(payload))
    for split, acc in accs.items():
        (folder / "results" / f"toy.{split}.json").write_text(dumps(fake_report("toy", split, acc, sha)))
    return sha


def write_comparison(board: Path, split: str, shas: dict[str, str], tied: set[frozenset[str]], accs: dict[str, float]):
    pairs = []
    ids = sorted(shas)
    for i, a in enumerate(ids):
        for b in ids[i + 1 :]:
            pairs.append(
                {
                    "a": a,
                    "b": b,
                    "acc_a": accs[a],
                    "acc_b": accs[b],
                    "diff": accs[a] - accs[b],
                    "ci95": [-0.01, 0.01],
                    "p_value": 0.5 if frozenset((a, b)) in tied else 0.001,
                    "p_holm": 0.5 if frozenset((a, b)) in tied else 0.003,
                    "tied": frozenset((a, b)) in tied,
                    "n": 200,
                    "a_only": 3,
                    "b_only": 2,
                }
            )
    payload = {
        "dataset": "toy",
        "split": split,
        "scorer_version": current_versions()["scorer_version"],
        "taxonomy_version": current_versions()["taxonomy_version"],
        "n_boot": 100,
        "seed": 0,
        "data_sha256": "d" * 64,
        "entries": dict(sorted(shas.items())),
        "comparison": {
            "intervals": {
                "accuracy": "cluster-wilson",
                "difference": "cluster-agresti-min",
                "test": "exact-mcnemar-holm",
            },
            "pairs": pairs,
            "tied_groups": [],
        },
    }
    (board / "comparisons").mkdir(exist_ok=True)
    (board / "comparisons" / f"toy.{split}.json").write_text(dumps(payload))


def write_fake_board(root: Path) -> Path:
    """A board with four re-scored entries (two with hostile names) and two reported rows."""
    board = root / "board"
    init_board(board, title="Toy <board> & co", rule="paper", n_boot=100)
    accs_test = {"alpha": 0.62, "beta": 0.60, "gamma": 0.45, "evil": 0.30}
    accs_val = {"alpha": 0.58, "beta": 0.61, "gamma": 0.44, "evil": 0.31}
    shas = {
        "alpha": write_rescored(
            board, "alpha", "Alpha", {"val": 0.58, "test": 0.62}, paper_url="https://example.org/alpha.pdf"
        ),
        "beta": write_rescored(board, "beta", PIPE_NAME, {"val": 0.61, "test": 0.60}, code_url="javascript:alert(3)"),
        "gamma": write_rescored(board, "gamma", LATEX_NAME, {"val": 0.44, "test": 0.45}, description=IMG_NAME),
        "evil": write_rescored(board, "evil", SCRIPT_NAME, {"val": 0.31, "test": 0.30}, authors=SCRIPT_NAME),
    }
    tied = {frozenset(("alpha", "beta"))}
    write_comparison(board, "test", shas, tied, accs_test)
    write_comparison(board, "val", shas, tied, accs_val)
    add_reported(
        board,
        "Published & Co",
        [
            ReportedResult("toy", "test", 71.0, "official: IoU > 0.5", source="Toy leaderboard"),
            ReportedResult("toy", "val", 70.25, "official: IoU > 0.5", source="Toy leaderboard"),
        ],
    )
    add_reported(board, "Paper_method", [ReportedResult("toy", "test", 38.7, "paper: IoU >= 0.5", source="A paper")])
    return board


@pytest.fixture()
def fake_board(tmp_path: Path) -> Path:
    return write_fake_board(tmp_path)


def test_escapers() -> None:
    assert html_text(SCRIPT_NAME) == "&lt;script&gt;alert(1)&lt;/script&gt;"
    assert html_text("\"'") == "&quot;&#x27;"
    assert latex_text(LATEX_NAME) == (
        r"a\_b \& c \% d \# e \$ f \{ g \} h \textasciitilde{} i \textasciicircum{} j \textbackslash{} k"
    )
    assert latex_text("a<b>c|d") == r"a\textless{}b\textgreater{}c\textbar{}d"
    assert latex_text("IoU ≥ 0.5 – ok") == r"IoU $\geq$ 0.5 -- ok"
    assert markdown_text("x | y") == r"x \| y"
    assert markdown_text("*a* _b_ [c](d) `e` $f$ <b>") == r"\*a\* \_b\_ \[c\](d) \`e\` \$f\$ &lt;b&gt;"
    assert markdown_text("two\nlines\ttab") == "two lines tab"
    assert safe_url("https://example.org/a?b=1") == "https://example.org/a?b=1"
    for bad in ("javascript:alert(1)", "data:text/html,x", "/relative", "http://a b", 'https://x"onmouseover=1', None):
        assert safe_url(bad) is None


def test_rank_groups_share_ranks_when_tied() -> None:
    accuracy = {"a": 0.7, "b": 0.69, "c": 0.6, "d": 0.59}
    pairs = [
        {"a": "a", "b": "b", "tied": True},
        {"a": "a", "b": "c", "tied": False},
        {"a": "a", "b": "d", "tied": False},
        {"a": "b", "b": "c", "tied": False},
        {"a": "b", "b": "d", "tied": False},
        {"a": "c", "b": "d", "tied": True},
    ]
    assert rank_groups(accuracy, pairs) == {"a": 1, "b": 1, "c": 3, "d": 3}
    # A chain of ties: b is tied with a and with c, but a beats c.
    chain = [
        {"a": "a", "b": "b", "tied": True},
        {"a": "b", "b": "c", "tied": True},
        {"a": "a", "b": "c", "tied": False},
    ]
    assert rank_groups({"a": 0.7, "b": 0.65, "c": 0.6}, chain) == {"a": 1, "b": 1, "c": 2}


def test_ranks_from_the_scorers_tied_groups() -> None:
    assert ranks_from_groups([["a", "b"], ["c"], ["d", "e"]], "abcde") == {"a": 1, "b": 1, "c": 3, "d": 4, "e": 4}
    assert ranks_from_groups([["a"], ["b"]], "abc") is None  # groups that do not cover the entries are not used


def test_html_escapes_every_entry_text(fake_board: Path, tmp_path: Path) -> None:
    result = build(fake_board, tmp_path / "site")
    page = result.index.read_text()
    # The only <script> element is the page's own, at the end.
    assert page.count("<script>") == 1 and page.index("<script>") > page.index("</main>")
    assert "<img" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "&lt;img src=x onerror=&quot;document.title=&#x27;pwned&#x27;&quot;&gt;" in page
    assert 'href="javascript:' not in page
    assert 'href="https://example.org/alpha.pdf"' in page
    assert "Toy &lt;board&gt; &amp; co" in page
    # Self-contained: no external resource of any kind.
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", page.replace('href="https://example.org/alpha.pdf"', ""))
    assert "Content-Security-Policy" in page and "default-src 'none'" in page


def test_split_table_ranks_flags_and_reported_rows(fake_board: Path) -> None:
    from leaderboard.tables import board_view

    view = board_view(load_board(fake_board))
    test = view.splits[("toy", "test")]
    names = [(r.entry.id, r.rank, r.bold, r.underline, r.reported) for r in test.rows]
    assert names == [
        ("alpha", 1, True, False, False),
        ("beta", 1, False, True, False),  # tied with the best: same rank, underlined
        ("gamma", 3, False, False, False),
        ("evil", 4, False, False, False),
        ("published-co", None, False, False, True),  # reported: no rank; rules differ from the other's: no bold
        ("paper-method", None, False, False, True),
    ]
    reported = test.reported[0]
    assert reported.ci is None and reported.rule == "official: IoU > 0.5" and reported.value == 71.0
    assert test.compared
    val = view.splits[("toy", "val")]
    assert [r.entry.id for r in val.rescored] == ["beta", "alpha", "gamma", "evil"]
    assert [r.rank for r in val.rescored] == [1, 1, 3, 4]
    table = view.method_tables["toy"]
    assert table.splits == ["val", "test"]
    assert [r.entry.id for r in table.rows][:4] == ["alpha", "beta", "gamma", "evil"]
    breakdown = view.breakdowns[("toy", "test", "expression_type")]
    assert breakdown.buckets == ["spatial", "ordinal", "action", "colour"]  # the taxonomy's order; unknown tags last
    assert breakdown.rows[0][1]["ordinal"].small_n


def test_markdown_marks_reported_and_escapes(fake_board: Path, tmp_path: Path) -> None:
    text = build(fake_board, tmp_path / "site").files["leaderboard.md"].read_text()
    assert r"x \| y \*bold\* \[link\](http\://e.com)" in text
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text and "<script>" not in text
    assert "| Published &amp; Co *(reported)* | 70.25 | 71.00 | IoU &gt; 0.5 |" in text  # (alone under its rule)
    assert "| – | Paper\\_method | 38.70 | – | – | IoU &gt;= 0.5 | reported (A paper) |" in text
    assert "| 1 | Alpha | **62.00** | [58.50, 65.50] | 200 | IoU &gt;= 0.5 | re-scored |" in text
    assert "| 1 | x \\| y" in text and "<ins>60.00</ins>" in text
    # Every table row has the same number of unescaped pipes as its header.
    for block in text.split("\n\n"):
        rows = [line for line in block.splitlines() if line.startswith("| ")]
        if rows:
            counts = {len(re.findall(r"(?<!\\)\|", row)) for row in rows}
            assert len(counts) == 1, block


def test_latex_escapes_and_marks(fake_board: Path, tmp_path: Path) -> None:
    source = build(fake_board, tmp_path / "site").files["tables.tex"].read_text()
    text = source.replace(r"\hspace{0pt}", "").replace(r"\allowbreak{}", "")  # (where a name may wrap)
    assert latex_text(LATEX_NAME) in text
    assert r"\textless{}script\textgreater{}alert(1)\textless{}/script\textgreater{}" in text
    assert r"\toprule" in text and r"\midrule" in text and r"\bottomrule" in text
    assert r"Alpha & \underline{58.00} & \textbf{62.00} & IoU $\geq$ 0.5 \\" in text
    assert r"x \textbar{} y *bold* [link](http://e.com) & \textbf{61.00} & \underline{60.00}" in text
    assert r"Published \& Co$^\dagger$ & 70.25 & 71.00 & IoU $>$ 0.5 \\" in text
    assert r"Paper\_method$^\dagger$ & -- & 38.70 & IoU $\geq$ 0.5 \\" in text
    assert "Acc@0.5 (\\%) by expression type" in text
    # No unescaped specials from entry text: every & outside escapes separates columns.
    for line in text.splitlines():
        if line.endswith(r"\\") and "&" in line and not line.startswith("\\multicolumn"):
            assert line.count(" & ") == len(re.findall(r"(?<!\\)&", line))


def test_stale_results_are_reported(fake_board: Path, tmp_path: Path) -> None:
    result_path = fake_board / "entries" / "gamma" / "results" / "toy.test.json"
    payload = json.loads(result_path.read_text())
    payload["provenance"]["scorer_version"] = "0.0.0-old"
    payload["taxonomy_version"] = "old-taxonomy"
    result_path.write_text(dumps(payload))
    result = build(fake_board, tmp_path / "site")
    assert any("gamma: toy test scored by scorer 0.0.0-old" in line for line in result.stale)
    assert any("gamma: toy test tagged with taxonomy old-taxonomy" in line for line in result.stale)
    assert "stale" in result.index.read_text()
    with pytest.raises(InputError, match="stale result"):
        build(fake_board, tmp_path / "site2", fail_on_stale=True)
    assert not (tmp_path / "site2").exists()


def test_stale_when_predictions_change_or_comparison_mismatch(fake_board: Path, tmp_path: Path) -> None:
    (fake_board / "entries" / "beta" / "predictions.jsonl").write_text('{"sample_id": "x", "box": [1, 1, 1, 1]}\n')
    stale = build(fake_board, tmp_path / "site").stale
    assert "beta: predictions file changed since it was added (sha256 differs from entry.json)" in stale
    (fake_board / "comparisons" / "toy.val.json").unlink()
    stale = build(fake_board, tmp_path / "site").stale
    assert "toy val: no paired comparison stored (ranks fall back to accuracy order)" in stale


def test_bad_board_files_name_the_file(fake_board: Path) -> None:
    entry = fake_board / "entries" / "alpha" / "entry.json"
    payload = json.loads(entry.read_text())
    payload["kind"] = "guess"
    entry.write_text(dumps(payload))
    with pytest.raises(InputError) as info:
        load_board(fake_board)
    assert info.value.line() == f"{entry}: kind: kind 'guess' must be 'rescored' or 'reported'"
    payload["kind"] = "rescored"
    payload["id"] = "other"
    entry.write_text(dumps(payload))
    with pytest.raises(InputError, match="id 'other' differs from the folder name 'alpha'"):
        load_board(fake_board)
    reported = fake_board / "entries" / "paper-method" / "entry.json"
    data = json.loads(reported.read_text())
    data["reported"][0]["value"] = 380
    reported.write_text(dumps(data))
    payload["id"] = "alpha"
    entry.write_text(dumps(payload))
    with pytest.raises(InputError, match=r"reported\[0\]: value 380 must be a percentage in \[0, 100\]"):
        load_board(fake_board)


def test_reported_values_keep_published_precision(tmp_path: Path) -> None:
    board = tmp_path / "b"
    add_reported(board, "Whole", [ReportedResult("toy", "test", 66.0, "official: IoU > 0.5")])
    text = build(board, tmp_path / "site").files["leaderboard.md"].read_text()
    assert "| – | Whole | 66.0 | – | – | IoU &gt; 0.5 | reported |" in text and "66.00" not in text
    page = html.unescape((tmp_path / "site" / "index.html").read_text())
    assert "Reported: published numbers, not re-scored (no CI, rank or test)" in page
    assert ">66.0<" in page and ">95 % CI<" not in page  # a reported-only table draws no CI column


def test_extra_links_are_relative_and_escaped(tmp_path) -> None:
    import pytest as _pytest

    from leaderboard.render_html import relative_href

    assert relative_href("gallery/index.html") == "gallery/index.html"
    for bad in ("javascript:alert(1)", "https://example.org/x", "/etc/passwd", "../outside.html"):
        with _pytest.raises(ValueError, match="relative path inside the site"):
            relative_href(bad)
