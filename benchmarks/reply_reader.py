"""Benchmark: the reply reader (methods/parsing.py) against replies labelled by hand.

    python benchmarks/reply_reader.py [--errors] [--markdown] [--baseline COMMIT]

The corpus (``tests/fixtures/replies/``): one JSON Lines file per prompt, each line a reply in the
style of an instruction-tuned chat model (Mistral-Instruct, Qwen2, Llama-3, Gemini: markdown,
pleasantries, restated tasks, ``<think>`` blocks, hedges, refusals, truncations) or of a base model
echoing its prompt (Gemma 3 270M), with the answer a careful reader takes: an id (selection) or
the list of object types (extraction), or ``echo`` / ``none`` / ``ambiguous``. ``contexts.json``
gives each reply's prompt (template file and values; ``llm_rg_select`` and ``llm_rg_select_3d``
are measured together, as one prompt family), rendered here exactly as a run renders it,
so echo detection sees the prompt the reply answered.

Printed per prompt and per style: agreement (the reader's outcome equals the label) of the
current reader and of the baseline, measured in the same run: the reader as it was before it was
measured (``methods/parsing.py`` at ``--baseline``, default the commit before the corpus, read
with ``git show``), plus the confusion counts (label kind x outcome), hedged or conflicting
replies read as an answer (label ``ambiguous``) and restated tasks called echoes, and the reading
time per reply (best of three passes, echo check included) of both. ``--errors`` lists each
disagreement of the current reader.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from collections import Counter, defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

REPO = Path(__file__).resolve().parents[1]
CORPUS = REPO / "tests" / "fixtures" / "replies"
# The corpus by prompt family: llm_rg_select and llm_rg_select_3d are one prompt (the 3D one adds positions), read alike.
PROMPT_FILES = {
    "llm_rg_select": ("llm_rg_select.jsonl", "llm_rg_select_3d.jsonl"),
    "llm_rg_extract": ("llm_rg_extract.jsonl",),
}
BASELINE_COMMIT = "777f12f"  # methods/parsing.py before it was measured on the corpus
EXTRACT_LIMIT = 6  # llm-rg's max_categories default
KINDS = ("answer", "echo", "none", "ambiguous")


def load_corpus(corpus: Path = CORPUS) -> dict[str, list[dict[str, Any]]]:
    """Each prompt's labelled replies, each with its rendered ``prompt`` and ``n`` (selection) added."""
    sys.path.insert(0, str(REPO))
    from methods.prompting import PROMPTS_DIR, Prompt

    contexts = json.loads((corpus / "contexts.json").read_text(encoding="utf-8"))
    rendered = {}
    for name, context in contexts.items():  # a template file as it is, rendered as a run renders it
        template, _, version = context["prompt"].rpartition(".v")
        path = PROMPTS_DIR / f"{context['prompt']}.txt"
        prompt = Prompt(template, version, path.read_text(encoding="utf-8"), "", str(path))
        rendered[name] = prompt.render(**context["values"])
    corpus_rows: dict[str, list[dict[str, Any]]] = {}
    for prompt_name, file_names in PROMPT_FILES.items():
        rows = []
        for file_name in file_names:
            lines = (corpus / file_name).read_text(encoding="utf-8").splitlines()
            for number, line in enumerate(lines, start=1):
                row = json.loads(line)
                context = contexts[row["context"]]
                row.update(file=file_name, line=number, prompt=rendered[row["context"]], n=context.get("n"))
                rows.append(row)
        corpus_rows[prompt_name] = rows
    return corpus_rows


def kind(outcome: Any) -> str:
    """``answer`` for an id or a type list, else the outcome itself (``echo``, ``none``, ``ambiguous``)."""
    return outcome if isinstance(outcome, str) else "answer"


def select_outcome(parsing: ModuleType, row: dict[str, Any]) -> Any:
    """What ``parsing`` reads from a selection reply: the id, ``echo``, ``ambiguous`` or ``none``."""
    parsed = parsing.parse_id(row["reply"], row["n"], row["prompt"])
    if parsed.index is not None:
        return parsed.index
    return parsed.error if parsed.error in ("echo", "ambiguous") else "none"


def extract_outcome(parsing: ModuleType, row: dict[str, Any]) -> Any:
    """What ``parsing`` reads from an extraction reply: the types, ``echo``, ``ambiguous`` or ``none``."""
    parsed = parsing.parse_extraction(row["reply"], EXTRACT_LIMIT, prompt=row["prompt"])
    if parsed.error is None:
        return parsed.categories
    return parsed.error if parsed.error in ("echo", "ambiguous") else "none"


OUTCOMES: dict[str, Callable[[ModuleType, dict[str, Any]], Any]] = {
    "llm_rg_select": select_outcome,
    "llm_rg_extract": extract_outcome,
}


def measure(parsing: ModuleType, rows: Sequence[dict[str, Any]], prompt_name: str) -> dict[str, Any]:
    """Agreement, per-style agreement, confusion counts, hedges read as answers, restated tasks read as echoes."""
    outcome_of = OUTCOMES[prompt_name]
    outcomes = [outcome_of(parsing, row) for row in rows]
    agree = [outcome == row["label"] for outcome, row in zip(outcomes, rows)]
    styles: dict[str, list[bool]] = defaultdict(list)
    for ok, row in zip(agree, rows):
        styles[row["style"]].append(ok)
    confusion = Counter(
        (kind(row["label"]), kind(o) if kind(o) != "answer" or o == row["label"] else "wrong answer")
        for o, row in zip(outcomes, rows)
    )
    splits: dict[str, list[bool]] = defaultdict(list)
    for ok, row in zip(agree, rows):
        splits[row["split"]].append(ok)
    return {
        "n": len(rows),
        "agreement": sum(agree) / len(rows),
        "splits": {split: (sum(oks), len(oks)) for split, oks in sorted(splits.items())},
        "styles": {style: (sum(oks), len(oks)) for style, oks in sorted(styles.items())},
        "confusion": dict(confusion),
        "hedges_as_answers": sum(row["label"] == "ambiguous" and kind(o) == "answer" for o, row in zip(outcomes, rows)),
        "restated_as_echo": sum(row["style"] == "restated_task" and o == "echo" for o, row in zip(outcomes, rows)),
        "errors": [(row, o) for ok, o, row in zip(agree, outcomes, rows) if not ok],
    }


def read_time(parsing: ModuleType, rows: Sequence[dict[str, Any]], prompt_name: str, rounds: int = 3) -> float:
    """Seconds per reply, best of ``rounds``, each reply with a prompt of its own (as in a run: no two rows
    share a rendered prompt, so nothing read from the prompt is reused across replies)."""
    outcome_of = OUTCOMES[prompt_name]
    best = float("inf")
    for round_number in range(rounds):
        own = [dict(row, prompt=f"{row['prompt']}\n(row {i}, round {round_number})") for i, row in enumerate(rows)]
        start = time.perf_counter()
        for row in own:
            outcome_of(parsing, row)
        best = min(best, (time.perf_counter() - start) / len(own))
    return best


def baseline_parsing(commit: str = BASELINE_COMMIT) -> ModuleType | None:
    """``methods/parsing.py`` as it was at ``commit`` (read with git), as a module; None without git history."""
    try:
        source = subprocess.run(
            ["git", "-C", str(REPO), "show", f"{commit}:methods/parsing.py"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    module = ModuleType("baseline_parsing")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    exec(compile(source, f"{commit}:methods/parsing.py", "exec"), module.__dict__)
    return module


def _count(result: dict[str, Any], group: str, key: str) -> tuple[int, int]:
    """``(agreeing, replies)`` of one group of a :func:`measure` result (``all``, a split or a style)."""
    if group == "all":
        return round(result["agreement"] * result["n"]), result["n"]
    ok, total = result[group][key]
    return int(ok), int(total)


def _share(result: dict[str, Any], group: str, key: str) -> float:
    ok, total = _count(result, group, key)
    return ok / total


def _pct(value: float) -> str:
    return f"{100 * value:.1f} %"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--errors", action="store_true", help="list the current reader's disagreements")
    parser.add_argument("--markdown", action="store_true", help="print the agreement table as Markdown")
    parser.add_argument("--baseline", default=BASELINE_COMMIT, help="git commit of the baseline reader")
    args = parser.parse_args(argv)
    sys.path.insert(0, str(REPO))
    import methods.parsing as current

    baseline = baseline_parsing(args.baseline)
    if baseline is None:
        print(f"attention: no baseline: methods/parsing.py at {args.baseline} cannot be read with git", file=sys.stderr)
    corpus = load_corpus()
    for prompt_name, rows in corpus.items():
        now = measure(current, rows, prompt_name)
        before = measure(baseline, rows, prompt_name) if baseline else None
        print(f"\n## {prompt_name}: {now['n']} replies\n")
        head = ["style", "replies", "current", f"baseline ({args.baseline})"]
        if args.markdown:
            print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
        else:
            print(f"{head[0]:<26}{head[1]:>8}{head[2]:>10}{head[3]:>20}")
        groups = [
            ("all", "all"),
            *(("splits", split) for split in now["splits"]),
            *(("styles", s) for s in now["styles"]),
        ]
        lines = [
            (
                "all" if key == "all" else f"split: {key}" if group == "splits" else key,
                _count(now, group, key),
                None if before is None else _share(before, group, key),
            )
            for group, key in groups
        ]
        for style, (ok, total), old in lines:
            old_text = "-" if old is None else _pct(old)
            cells = [
                f"**{style}**" if style == "all" and args.markdown else style,
                str(total),
                _pct(ok / total),
                old_text,
            ]
            if args.markdown:
                print("| " + " | ".join(cells) + " |")
            else:
                print(f"{cells[0]:<26}{cells[1]:>8}{cells[2]:>10}{cells[3]:>20}")
        for name, result in (("current", now), (f"baseline ({args.baseline})", before)):
            if result is None:
                continue
            print(
                f"\n{name}: agreement {_pct(result['agreement'])}, hedged or conflicting replies read as an answer "
                f"{result['hedges_as_answers']}, restated tasks called echoes {result['restated_as_echo']}"
            )
            print(
                "  confusion (label -> read): "
                + ", ".join(
                    f"{label} -> {read}: {count}" for (label, read), count in sorted(result["confusion"].items())
                )
            )
        if before and baseline:
            print(f"\nagreement current / baseline: {now['agreement'] / before['agreement']:.2f}x")
            fast, slow = read_time(current, rows, prompt_name), read_time(baseline, rows, prompt_name)
            print(f"reading time per reply (echo check included): {fast * 1e3:.2f} ms, baseline {slow * 1e3:.2f} ms")
        if args.errors:
            for row, outcome in now["errors"]:
                where = f"{row['file']}:{row['line']}"
                print(f"\n  {where} ({row['style']}): label {row['label']!r}, read {outcome!r}")
                print("    " + json.dumps(row["reply"])[:300])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
