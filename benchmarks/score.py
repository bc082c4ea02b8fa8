"""Benchmark: ``llmrg-data score`` against Talk2Car eval.py's per-sample loop, and the real-size commands.

    python benchmarks/score.py [--rows 1000000] [--skip-loop]

Measured in the same run, on the same boxes (ratios only count within one run):
- the official ``eval.py`` ``evaluate()``, re-implemented as it is written: the set assertion
  over the command tokens, then per token two dict lookups, two 1x4 numpy arrays and a
  ``jaccard``; Acc@t for t = 0.50..0.95 and mean IoU over Python lists (its inputs, dicts of
  token -> box with integer ground truth as ``eval.py``'s ``main`` builds them, are made
  beforehand and not timed);
- a bare vectorised numpy IoU over the (N, 4) arrays (the practical floor), and the scorer's
  metric core (:func:`llmrg_data.boxes.iou_xywh`, hits at 10 thresholds and 0.25, mean IoU)
  on the same arrays (target: <= 2x the bare IoU);
- ``llmrg-data score`` end to end as a subprocess on 1M rows of JSON Lines and of Parquet
  predictions (start-up, parsing, validation, join, every breakdown, every interval), and on
  Parquet predictions in another order than the data (targets: >= 8x and >= 12x the loop),
  best of 4 runs with the first beside it: on this project's VMs the first process after a
  large free (the loop's inputs, ~3 GB) faults its fresh memory in far more slowly;
- the scorer on inputs already loaded (:func:`evaluators.report.score_loaded`), which is what
  the loop is timed on; printed for comparison;
- when ``../shared/data`` is present, on the real Talk2Car test split (2,447 rows):
  ``llmrg-data score`` of the C4AV predictions (median of 5; target <= 0.5 s), ``llmrg-data
  compare`` of 4 files (target <= 1 s), and ``llmrg-data leaderboard build`` of a 10-entry board
  with every breakdown (target <= 2 s), plus the ``leaderboard add`` of the 10th entry (it
  recomputes every paired comparison, per bucket too).

The data has one row per prediction, ~1.3 expressions per frame as in Talk2Car, nuScenes
categories and camera-frame 3D centres. Expressions are drawn from the real Talk2Car commands
when present (about 3,600 distinct texts; the taxonomy runs once per distinct text), else from a
small template set.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _timing import best, compile_packages, timings

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "talk2car"
CATEGORIES = (
    ["vehicle.car"] * 42
    + ["human.pedestrian.adult"] * 24
    + ["vehicle.truck"] * 13
    + [
        "vehicle.bus.rigid",
        "vehicle.bus.rigid",
        "movable_object.trafficcone",
        "vehicle.bicycle",
        "vehicle.motorcycle",
        "vehicle.trailer",
    ]
)
TEMPLATES = [
    "follow the {c} car",
    "park behind the {c} truck on the left",
    "stop next to the man walking on the sidewalk",
    "pull over behind the second van",
    "turn left after the bus in front of us",
    "pick up my friend standing near the bus stop",
]


def _expressions() -> list[str]:
    if (SHARED / "val_commands.json").is_file():
        texts: list[str] = []
        for split in ("val", "test"):
            texts += [c["command"] for c in json.loads((SHARED / f"{split}_commands.json").read_text())["commands"]]
        return texts
    return [t.format(c=c) for t in TEMPLATES for c in ("red", "white", "black", "silver")]


def generate(folder: Path, n: int, seed: int = 0) -> tuple[Path, Path, Path, np.ndarray, np.ndarray]:
    """Write data.parquet, preds.jsonl and preds.parquet with ``n`` rows; return paths and boxes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from llmrg_data.arrow import box_array, float_list_array, int_array, string_array
    from llmrg_data.schema import SCHEMA, provenance, with_metadata

    rng = np.random.default_rng(seed)
    sizes = rng.choice([1, 2, 3, 4], size=n, p=[0.8, 0.12, 0.05, 0.03])
    frame_of = np.repeat(np.arange(n), sizes)[:n]
    ids = [f"{i:032x}" for i in range(n)]
    xy = rng.uniform(0, 1200, (n, 2)) * [1.0, 0.6]
    wh = rng.uniform(8, 400, (n, 2))
    target = np.round(np.column_stack([xy, wh]))
    good = rng.random(n) < 0.45
    pred = np.where(
        good[:, None],
        target + rng.normal(0, 4, (n, 4)) * [1, 1, 1, 1],
        np.column_stack([rng.uniform(0, 1400, n), rng.uniform(0, 800, n), rng.uniform(8, 300, (n, 2))]),
    )
    pred[:, 2:] = np.maximum(pred[:, 2:], 1.0)
    pred = np.round(pred, 2)
    texts = _expressions()
    expressions = [texts[i] for i in rng.integers(0, len(texts), n)]
    categories = [CATEGORIES[i] for i in rng.integers(0, len(CATEGORIES), n)]
    centers = np.column_stack([rng.normal(0, 5, n), rng.normal(1, 0.5, n), rng.uniform(4, 80, n)])
    box3d = pa.StructArray.from_arrays(
        [
            float_list_array(centers.tolist()),
            float_list_array(np.tile([2.0, 4.5, 1.6], (n, 1)).tolist()),
            float_list_array(np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)).tolist()),
            string_array(["camera"] * n),
        ],
        fields=list(SCHEMA.field("target_box_3d").type),
    )
    columns = {
        "sample_id": string_array(ids),
        "dataset": string_array(["bench"] * n),
        "split": string_array(["test"] * n),
        "expression": string_array(expressions),
        "frame_id": string_array([f"frame{f:09d}" for f in frame_of]),
        "image_width": int_array(np.full(n, 1600)).cast(pa.int32()),
        "image_height": int_array(np.full(n, 900)).cast(pa.int32()),
        "target_box": box_array(target),
        "target_category": string_array(categories),
        "target_box_3d": box3d,
    }
    arrays = [columns[f.name] if f.name in columns else pa.nulls(n, f.type) for f in SCHEMA]
    table = with_metadata(pa.Table.from_arrays(arrays, schema=SCHEMA), provenance("bench", "test", []))
    data = folder / "data.parquet"
    pq.write_table(table, data, compression="zstd")
    jsonl = folder / "preds.jsonl"
    with open(jsonl, "w", encoding="utf-8") as handle:
        for sid, (x, y, w, h) in zip(ids, pred.tolist()):
            handle.write(f'{{"sample_id": "{sid}", "box": [{x}, {y}, {w}, {h}]}}\n')
    parquet = folder / "preds.parquet"
    pq.write_table(pa.table({"sample_id": columns["sample_id"], "box": box_array(pred)}), parquet)
    order = rng.permutation(n)
    shuffled = folder / "preds_shuffled.parquet"
    pq.write_table(pa.table({"sample_id": columns["sample_id"].take(order), "box": box_array(pred[order])}), shuffled)
    return data, jsonl, parquet, pred, target


def _jaccard(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """eval.py's pairwise jaccard (IoU) between boxes a and boxes b, corners x0, y0, x1, y1."""
    lt = np.maximum(a[:, np.newaxis, :2], b[:, :2])
    rb = np.minimum(a[:, np.newaxis, 2:], b[:, 2:])
    inter = np.clip(rb - lt, 0, None)
    area_i = np.prod(inter, axis=2)
    area_a = np.prod(a[:, 2:] - a[:, :2], axis=1)
    area_b = np.prod(b[:, 2:] - b[:, :2], axis=1)
    area_u = area_a[:, np.newaxis] + area_b - area_i
    return area_i / np.clip(area_u, 1e-7, None)


def eval_py_evaluate(ground_truth: dict[str, list], predictions: dict[str, list]) -> dict[str, float]:
    """Talk2Car eval.py's evaluate(ground_truth, predictions), as written, without its prints."""
    assert set(ground_truth.keys()) == set(predictions.keys())
    result: dict[str, float] = {}
    iou_list = []
    for cmd_token in set(ground_truth.keys()):
        gt, pred = ground_truth[cmd_token], predictions[cmd_token]
        gt_x0_y0_x1_y1 = np.array([gt[0], gt[1], gt[0] + gt[2], gt[1] + gt[3]]).reshape(1, -1)
        pred_x0_y0_x1_y1 = np.array([pred[0], pred[1], pred[0] + pred[2], pred[1] + pred[3]]).reshape(1, -1)
        iou_list.append(_jaccard(gt_x0_y0_x1_y1, pred_x0_y0_x1_y1).squeeze().item())
    result["Mean IoU"] = float(np.mean(iou_list))
    aps = []
    for thresh in np.arange(0.5, 1.0, 0.05).tolist():
        value = float(np.mean([int(iou > thresh) for iou in iou_list]))
        result["AP%d" % int(100 * thresh)] = value  # noqa: UP031 (eval.py's own key format)
        aps.append(value)
    result["AP50..95"] = float(np.mean(aps))
    return result


def eval_py_inputs(pred: np.ndarray, target: np.ndarray) -> tuple[dict[str, list], dict[str, list]]:
    """evaluate()'s inputs: token -> integer ground-truth box (as eval.py's main) and -> predicted box."""
    tokens = [f"{i:032x}" for i in range(len(pred))]
    ground_truth = {t: list(map(int, box)) for t, box in zip(tokens, target.tolist())}
    return ground_truth, dict(zip(tokens, pred.tolist()))


def _time_evaluate(pred: np.ndarray, target: np.ndarray) -> float:
    ground_truth, predictions = eval_py_inputs(pred, target)
    return best(lambda: eval_py_evaluate(ground_truth, predictions), repeat=1)


def bare_iou(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The simplest vectorised IoU: the floor for any scorer."""
    ix = np.clip(
        np.minimum(pred[:, 0] + pred[:, 2], target[:, 0] + target[:, 2]) - np.maximum(pred[:, 0], target[:, 0]), 0, None
    )
    iy = np.clip(
        np.minimum(pred[:, 1] + pred[:, 3], target[:, 1] + target[:, 3]) - np.maximum(pred[:, 1], target[:, 1]), 0, None
    )
    inter = ix * iy
    return inter / (pred[:, 2] * pred[:, 3] + target[:, 2] * target[:, 3] - inter)


def metric_core(pred: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """The scorer's core: IoU (eval.py arithmetic), hits at 10 thresholds and 0.25, mean IoU."""
    from evaluators.params import THRESHOLDS, hits_at
    from llmrg_data.boxes import iou_xywh

    iou = iou_xywh(pred, target)
    hits = [hits_at(iou, t, "paper").mean() for t in THRESHOLDS]
    hits.append(hits_at(iou, 0.25, "paper").mean())
    return float(hits[0]), float(iou.mean())


def scorer_on_loaded(data: Path, predictions: Path, repeat: int = 2) -> float:
    """Best time of :func:`score_loaded` on freshly loaded inputs (loading not timed)."""
    from evaluators.ground_truth import load_ground_truth
    from evaluators.params import ScoreParams
    from evaluators.predictions import load_predictions
    from evaluators.report import score_loaded
    from llmrg_data.taxonomy.tagger import _tags_cached

    times = []
    for _ in range(repeat):
        gt, preds = load_ground_truth(data), load_predictions(predictions)
        _tags_cached.cache_clear()  # the expressions are tagged inside the timed call
        start = time.perf_counter()
        score_loaded(preds, gt, ScoreParams())
        times.append(time.perf_counter() - start)
    return min(times)


def _cli(command: str, *args: str) -> None:
    subprocess.run([sys.executable, "-m", "llmrg_data.cli", command, *args], check=True, capture_output=True)


def median(fn: Callable[[], object], repeat: int = 5) -> float:
    """The median of ``repeat`` wall-clock timings of ``fn()``, in seconds."""
    return median_wall_cpu(fn, repeat)[0]


def median_wall_cpu(fn: Callable[[], object], repeat: int = 5) -> tuple[float, float]:
    """Medians of the wall-clock time and of the child processes' CPU time (user + system) of ``fn()``."""
    import resource

    walls, cpus = [], []
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        fn()
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return float(np.median(walls)), float(np.median(cpus))


def _perturbed(c4av: Path, folder: Path, k: int) -> Path:
    """The C4AV predictions with every box moved by up to ``3 k`` pixels (seeded by ``k``)."""
    rng = np.random.default_rng(k)
    boxes = json.loads(c4av.read_text())
    moved = {t: [b[0] + rng.uniform(-3, 3) * k, b[1] + rng.uniform(-3, 3) * k, b[2], b[3]] for t, b in boxes.items()}
    path = folder / f"entry{k}.json"
    path.write_text(json.dumps(moved), encoding="utf-8")
    return path


def talk2car_figures(tmp: Path) -> dict[str, float] | None:
    """score (median of 5), compare of 4 files, and a 10-entry leaderboard on the real test split."""
    if not (SHARED / "test_commands.json").is_file():
        return None
    from llmrg_data.loaders.talk2car import prepare_talk2car

    root = tmp / "t2c"
    (root / "commands").mkdir(parents=True)
    shutil.copy(SHARED / "test_commands.json", root / "commands")
    prepare_talk2car(root, tmp / "prepared")
    c4av = SHARED / "predictions" / "c4av_baseline.json"
    split = str(tmp / "prepared" / "talk2car" / "test.parquet")
    entries = [c4av] + [_perturbed(c4av, tmp, k) for k in range(1, 10)]
    out: dict[str, float] = {}
    out["score"], out["score_cpu"] = median_wall_cpu(lambda: _cli("score", str(c4av), "--data", split))
    imports = "import llmrg_data.cli.main, evaluators.report, llmrg_data.cli.render, evaluators.aggregate"
    out["imports"], out["imports_cpu"] = median_wall_cpu(
        lambda: subprocess.run([sys.executable, "-c", imports], check=True), repeat=5
    )
    out["python"] = median(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True))
    out["compare"] = median(lambda: _cli("compare", *map(str, entries[:4]), "--data", split), repeat=3)
    board = str(tmp / "board")
    for k, path in enumerate(entries[:9]):
        _cli("leaderboard", "add", str(path), "--board", board, "--data", split, "--name", f"entry {k}")
    start = time.perf_counter()
    _cli("leaderboard", "add", str(entries[9]), "--board", board, "--data", split, "--name", "entry 9")
    out["add"] = time.perf_counter() - start
    out["build"] = median(lambda: _cli("leaderboard", "build", "--board", board, "--out", str(tmp / "site")), 3)
    return out


def main() -> None:
    """Generate the files, time every path, print the figures and the ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000)
    parser.add_argument("--skip-loop", action="store_true", help="Time the eval.py loop on 100,000 rows and scale.")
    parser.add_argument("--talk2car-only", action="store_true", help="Only the real Talk2Car test split figures.")
    args = parser.parse_args()
    compile_packages()
    if args.talk2car_only:
        with tempfile.TemporaryDirectory(prefix="bench_score_") as folder:
            figures = talk2car_figures(Path(folder))
        if figures is None:
            raise SystemExit(f"no real Talk2Car data at {SHARED}")
        _print_talk2car(figures)
        return
    n = args.rows
    tmp = Path(tempfile.mkdtemp(prefix="bench_score_"))
    try:
        start = time.perf_counter()
        data, jsonl, parquet, pred, target = generate(tmp, n)
        print(f"rows: {n:,}; generated in {time.perf_counter() - start:.1f} s "
              f"(JSONL {jsonl.stat().st_size / 1e6:.0f} MB, data {data.stat().st_size / 1e6:.0f} MB)")  # fmt: skip
        m = min(n, 100_000) if args.skip_loop else n
        loop = _time_evaluate(pred[:m], target[:m]) * n / m  # its dicts are freed before the rest runs
        loop_note = f"(timed on {m:,} rows, scaled)" if args.skip_loop else ""
        bare = best(lambda: bare_iou(pred, target), repeat=5)
        core = best(lambda: metric_core(pred, target), repeat=5)
        shuffled = tmp / "preds_shuffled.parquet"
        e2e = {  # each: the first run, then three more (best of the four is the figure)
            name: timings(lambda path=path: _cli("score", str(path), "--data", str(data), "-q"), repeat=4)
            for name, path in (("jsonl", jsonl), ("parquet", parquet), ("shuffled", shuffled))
        }
        loaded = scorer_on_loaded(data, parquet)
        command = [sys.executable, "-m", "llmrg_data.cli", "score", str(jsonl), "--data", str(data), "-q"]
        check = subprocess.run(command, capture_output=True, text=True, check=True).stdout.strip()
        talk2car = talk2car_figures(tmp)
        empty = best(lambda: subprocess.run([sys.executable, "-c", "pass"], check=True), repeat=5)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    print(f"eval.py evaluate() loop        {loop:8.3f} s {loop_note}")
    print(f"bare numpy IoU                 {bare:8.3f} s")
    print(f"metric core (IoU + thresholds) {core:8.3f} s   {core / bare:6.2f}x bare numpy IoU   (target <= 2x)")
    for label, times, target_ratio in (
        ("llmrg-data score, JSONL       ", e2e["jsonl"], ">= 8x"),
        ("llmrg-data score, Parquet     ", e2e["parquet"], ">= 12x"),
        ("  predictions in another order", e2e["shuffled"], ""),
        ("scorer on loaded inputs       ", [loaded], "as the loop is timed"),
    ):
        seconds = min(times)
        note = (
            f"(target {target_ratio})" if target_ratio.startswith(">") else f"({target_ratio})" if target_ratio else ""
        )
        first = f"; first of {len(times)} runs {times[0]:.3f} s, {loop / times[0]:.1f}x" if len(times) > 1 else ""
        print(f"{label} {seconds:8.3f} s   {loop / seconds:6.1f}x faster than the loop {note}{first}")
    print(f"  result: {check}")
    print(f"python -c pass                 {empty:8.3f} s")
    if talk2car is not None:
        _print_talk2car(talk2car)


def _print_talk2car(talk2car: dict[str, float]) -> None:
    print(
        f"Talk2Car test (2,447 rows): score {talk2car['score']:.3f} s wall, {talk2car['score_cpu']:.3f} s CPU, "
        "medians of 5 (target <= 0.5 s wall)"
    )
    print(
        f"  of which start-up: python -c pass {talk2car['python']:.3f} s; the imports of score "
        f"{talk2car['imports']:.3f} s wall, {talk2car['imports_cpu']:.3f} s CPU (python's start included)"
    )
    print(f"  compare of 4 files          {talk2car['compare']:.3f} s (target <= 1 s)")
    print(f"  leaderboard build, 10 entries {talk2car['build']:.3f} s (target <= 2 s)")
    print(f"  leaderboard add of the 10th entry {talk2car['add']:.3f} s (scores it, recomputes 45 comparisons)")


if __name__ == "__main__":
    main()
