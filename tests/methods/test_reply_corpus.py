"""The reply reader against the hand-labelled corpus (tests/fixtures/replies/, benchmarks/reply_reader.py):
per prompt at least 98 % agreement, no hedge counted as an answer, no restated task called an echo."""

from __future__ import annotations

import pytest
from benchmark_scripts import benchmark_module

import methods.parsing as parsing

reply_reader = benchmark_module("reply_reader")
CORPUS = reply_reader.load_corpus()


def test_the_corpus_is_labelled_and_large_enough():
    assert sum(len(rows) for rows in CORPUS.values()) >= 200
    for prompt_name, rows in CORPUS.items():
        styles = {row["style"] for row in rows}
        assert {"hedge", "restated_task", "echo", "two_json", "think_block", "refusal", "truncated"} <= styles
        for row in rows:
            label = row["label"]
            assert isinstance(row["reply"], str) and row["style"], row
            if prompt_name == "llm_rg_select":
                assert label in ("echo", "none", "ambiguous") or (isinstance(label, int) and 0 <= label < row["n"])
            else:
                assert label in ("echo", "none", "ambiguous") or (isinstance(label, list) and label), row


@pytest.mark.parametrize("prompt_name", sorted(CORPUS))
def test_the_reader_agrees_with_the_labels(prompt_name):
    result = reply_reader.measure(parsing, CORPUS[prompt_name], prompt_name)
    disagreements = [(row["line"], row["label"], outcome) for row, outcome in result["errors"]]
    assert result["agreement"] >= 0.98, disagreements
    assert result["hedges_as_answers"] == 0, disagreements
    assert result["restated_as_echo"] == 0, disagreements
