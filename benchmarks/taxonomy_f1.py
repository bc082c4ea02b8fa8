"""Benchmark: the expression-type tagger against hand labels of real Talk2Car commands.

    python benchmarks/taxonomy_f1.py [--taxonomy driving-v2] [--errors TYPE] [--markdown]

The labels (``tests/fixtures/talk2car_expression_labels.json``: command token, split, stratum,
tags; written by reading each command, guide in docs/scoring.md) are joined by token with the
commands in ``../shared/data/talk2car/{val,test}_commands.json``. Printed per type: support,
precision and recall on all labels, and F1 on three groups: ``dev`` (the 575 commands driving-v2's
rules were written against: 400 drawn at random, 175 from patterns rich in relational and ordinal
phrases or naming two objects, so that the rare types have support), ``held-out`` (140 commands,
100 at random and 40 naming two objects, labelled after driving-v2 was final and never used to
change it) and ``all``. Macro-F1 is the mean F1 over the six types; exact match is the share of
commands whose whole tag set is right. ``--errors TYPE`` lists the disagreements of one type (the
command text is printed, never stored). The baseline, measured in the same run, is ``driving-v1``
(taxonomy 1.0) unless ``--baseline`` names another.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
LABELS = REPO / "tests" / "fixtures" / "talk2car_expression_labels.json"
SHARED = REPO.parent / "shared" / "data" / "talk2car"


def load_labelled(shared: Path = SHARED, labels: Path = LABELS) -> list[dict[str, object]]:
    """The labelled rows with their command text: ``{command_token, split, stratum, tags, text}``."""
    payload = json.loads(labels.read_text(encoding="utf-8"))
    texts: dict[str, str] = {}
    for split in ("val", "test"):
        commands = json.loads((shared / f"{split}_commands.json").read_text(encoding="utf-8"))["commands"]
        texts.update({c["command_token"]: c["command"] for c in commands})
    rows = []
    for row in payload["labels"]:
        token = row["command_token"]
        if token not in texts:
            raise SystemExit(f"error: {labels}: labelled token {token} is not in {shared}")
        rows.append({**row, "text": texts[token]})
    return rows


def per_type_scores(
    gold: Sequence[Sequence[str]], predicted: Sequence[Sequence[str]], types: Sequence[str]
) -> dict[str, dict[str, float]]:
    """Per type: support, tp, fp, fn, precision, recall, F1 (multi-label: each type on its own)."""
    out: dict[str, dict[str, float]] = {}
    for tag in types:
        tp = sum(tag in g and tag in p for g, p in zip(gold, predicted))
        fp = sum(tag not in g and tag in p for g, p in zip(gold, predicted))
        fn = sum(tag in g and tag not in p for g, p in zip(gold, predicted))
        precision = tp / (tp + fp) if tp + fp else 0.0
        recall = tp / (tp + fn) if tp + fn else 0.0
        f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
        out[tag] = {
            "support": tp + fn,
            "tp": tp,
            "fp": fp,
            "fn": fn,
            "precision": precision,
            "recall": recall,
            "f1": f1,
        }
    return out


def summary(scores: Mapping[str, Mapping[str, float]], gold: Sequence, predicted: Sequence) -> dict[str, float]:
    """Macro-F1 over the types, the lowest type F1 and the exact-match share."""
    f1s = [s["f1"] for s in scores.values()]
    exact = sum(set(g) == set(p) for g, p in zip(gold, predicted)) / max(len(gold), 1)
    return {"macro_f1": sum(f1s) / len(f1s), "min_f1": min(f1s), "exact_match": exact}


GROUPS = {
    "dev": ("random", "relational-pattern", "ordinal-pattern", "two-objects", "second-random", "second-two-objects"),
    "held-out": ("held-out-random", "held-out-two-objects"),
}


def measure(rows: Sequence[Mapping[str, object]], vocabulary: str) -> dict[str, object]:
    """Scores of one vocabulary on the dev rows, the held-out rows and all rows."""
    from llmrg_data.taxonomy import TAGS, expression_tags

    result: dict[str, object] = {"vocabulary": vocabulary}
    groups = {name: [r for r in rows if r["stratum"] in strata] for name, strata in GROUPS.items()}
    for name, subset in (*groups.items(), ("all", list(rows))):
        gold = [r["tags"] for r in subset]
        predicted = [expression_tags(str(r["text"]), vocabulary=vocabulary) for r in subset]
        scores = per_type_scores(gold, predicted, TAGS)
        result[name] = {"n": len(subset), "types": scores, **summary(scores, gold, predicted)}
    return result


def _table(result: Mapping[str, object], markdown: bool) -> list[str]:
    from llmrg_data.taxonomy import TAGS

    dev, held, every = result["dev"], result["held-out"], result["all"]
    head = ["type", "support dev/held-out", "precision", "recall", "F1 dev", "F1 held-out", "F1 all"]
    rows = []
    for tag in TAGS:
        d, h, a = dev["types"][tag], held["types"][tag], every["types"][tag]
        rows.append(
            [tag, f"{d['support']}/{h['support']}", f"{a['precision']:.3f}", f"{a['recall']:.3f}"]
            + [f"{x['f1']:.3f}" for x in (d, h, a)]
        )
    rows.append(["macro-F1", f"{dev['n']}/{held['n']}", "", ""] + [f"{x['macro_f1']:.3f}" for x in (dev, held, every)])
    rows.append(["exact match", "", "", ""] + [f"{x['exact_match']:.3f}" for x in (dev, held, every)])
    if markdown:
        return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]
    widths = [14, 21, 10, 7, 7, 12, 7]
    return ["".join(c.rjust(w) if k else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths))) for r in [head, *rows]]


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--taxonomy", default=None, help="vocabulary to measure (default: the driving default)")
    parser.add_argument("--baseline", default="driving-v1", help="vocabulary measured first, for comparison")
    parser.add_argument("--errors", default=None, help="list the disagreements of this type")
    parser.add_argument("--markdown", action="store_true", help="print the tables as Markdown")
    args = parser.parse_args(argv)
    if not SHARED.is_dir():
        print(f"skipped: {SHARED} is absent (the real Talk2Car commands live in ../shared/data)")
        return 0
    sys.path.insert(0, str(REPO))
    from llmrg_data.taxonomy import DEFAULT_VOCABULARIES, expression_tags

    target = args.taxonomy or DEFAULT_VOCABULARIES["driving"]
    rows = load_labelled()
    results = [measure(rows, args.baseline)] if args.baseline != target else []
    results.append(measure(rows, target))
    for result in results:
        print(f"\n{result['vocabulary']}")
        print("\n".join(_table(result, args.markdown)))
    if len(results) == 2:
        for group in ("dev", "held-out", "all"):
            base, new = (r[group]["macro_f1"] for r in results)
            print(f"macro-F1 {group:<9} {target} / {args.baseline}: {new:.3f} / {base:.3f} = {new / base:.3f}x")
    if args.errors:
        print(f"\n{args.errors} disagreements ({target}): gold -> tagger")
        for row in rows:
            predicted = expression_tags(str(row["text"]), vocabulary=target)
            if (args.errors in row["tags"]) != (args.errors in predicted):
                print(f"  [{row['stratum']}] {row['text'].strip()!r}: {row['tags']} -> {predicted}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
