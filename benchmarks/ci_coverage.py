"""Coverage of the scorer's 95 % intervals on simulated clustered hits.

    python benchmarks/ci_coverage.py                      # both frame-size laws, 16,000 data sets per cell
    python benchmarks/ci_coverage.py --reps 1000 --sizes uniform --seed 1
    python benchmarks/ci_coverage.py --reps 1000 --baseline   # + the frame bootstrap's coverage (slower)

Each cell is a number of frames K (3, 5, 10, 20, 50, 200), an intra-frame correlation (0, 0.3,
0.7) and an accuracy (0.1, 0.5, 0.9); each data set draws K frame sizes from 1-4 (``talk2car``:
the shares of Talk2Car test's frames, 1,579 of one command, 227 of two, 63 of three and 47 of
four or more, folded into 4; ``uniform``: 1-4 equally likely, a harder case). Printed per cell:
the share of data sets whose 95 % interval holds the true value, in per cent.

The accuracy goes through the scorer's real accumulate step (:func:`evaluators.aggregate.accumulate`):
100 data sets at a time form one per-sample table, each data set tagged as its own expression
type, and each interval is the ``ci95`` that accumulate reports for that bucket. The paired
difference is :func:`evaluators.intervals.paired_difference_interval` on the two hit arrays and
the frames, the call ``compare`` makes for every pair.

- **accuracy**: frame ``k`` has its own accuracy ``q_k ~ Beta`` with mean p and intra-frame
  correlation ``rho`` (``q_k = p`` when ``rho = 0``); each of its samples is a hit with
  probability ``q_k`` (the beta-binomial model: the hits' correlation within a frame is exactly
  ``rho``). True value: p.
- **paired difference**: method A has accuracy p and method B p - 0.05 (true difference 0.05);
  a sample is a hit when its latent difficulty ``sqrt(rho) u_frame + sqrt(1 - rho) e`` is below
  the method's threshold, with one ``u`` per frame shared by both methods and the two methods'
  ``e`` correlated 0.5 (a frame that is hard for one is hard for both; so is a sample). The
  mean number of discordant samples (one method right, the other wrong) is given beside each
  coverage: with a handful of them no interval can exclude a difference of 0.05.

Target: 93-97 % in every cell with at least 10 frames, at least 90 % with fewer, and no interval
of zero width (for an accuracy: whenever the estimate is strictly between 0 and 1). Cells outside
it are marked ``!``. The output is the Markdown kept in benchmarks/README.md. ``--baseline`` adds,
for the accuracy, the coverage of the named baseline measured in the same run: the percentile
frame bootstrap the scorer used before (:func:`evaluators.bootstrap.cluster_ci`, 1,000 resamples,
seed = the data set's index).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from statistics import NormalDist

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pyarrow as pa  # noqa: E402

from evaluators.aggregate import accumulate  # noqa: E402
from evaluators.bootstrap import cluster_ci  # noqa: E402
from evaluators.ground_truth import GroundTruth  # noqa: E402
from evaluators.intervals import paired_difference_interval  # noqa: E402
from evaluators.params import ScoreParams  # noqa: E402
from evaluators.per_sample import SampleTable  # noqa: E402

FRAMES = (3, 5, 10, 20, 50, 200)
ICCS = (0.0, 0.3, 0.7)
ACCURACIES = (0.1, 0.5, 0.9)
DIFFERENCE = 0.05  # accuracy of A minus that of B
METHOD_CORRELATION = 0.5  # of the two methods' per-sample latent difficulties
MAX_SIZE = 4
DATASETS_PER_TABLE = 100  # simulated data sets scored by one accumulate call, one bucket each
NO_BOOTSTRAP = ScoreParams(n_boot=0)  # the accuracy intervals need no resampling; mean IoU's is not read
SIZE_LAWS = {  # frame sizes 1..4 and their probabilities
    "talk2car": np.array([1579, 227, 63, 47]) / 1916,
    "uniform": np.full(4, 0.25),
}


def frame_sizes(rng: np.random.Generator, reps: int, frames: int, law: str) -> np.ndarray:
    """(reps, frames) sizes in 1..MAX_SIZE, and the (reps, frames, MAX_SIZE) mask of rows that exist."""
    sizes = rng.choice(np.arange(1, MAX_SIZE + 1), size=(reps, frames), p=SIZE_LAWS[law])
    return np.arange(MAX_SIZE) < sizes[..., None]


def accuracy_hits(rng: np.random.Generator, shape: tuple[int, int], icc: float, p: float) -> np.ndarray:
    """(reps, frames, MAX_SIZE) beta-binomial hits: accuracy p, intra-frame correlation ``icc``."""
    if icc == 0:
        q = np.full(shape, p)
    else:
        scale = (1 - icc) / icc  # Beta(a, b) with a + b = scale: correlation 1 / (a + b + 1) = icc
        q = rng.beta(p * scale, (1 - p) * scale, size=shape)
    return rng.random((*shape, MAX_SIZE)) < q[..., None]


def paired_hits(
    rng: np.random.Generator, shape: tuple[int, int], icc: float, p: float
) -> tuple[np.ndarray, np.ndarray]:
    """(reps, frames, MAX_SIZE) hits of A (accuracy p) and B (p - DIFFERENCE), latent-threshold model."""
    frame = np.sqrt(icc) * rng.standard_normal((*shape, 1))
    e_a = rng.standard_normal((*shape, MAX_SIZE))
    e_b = METHOD_CORRELATION * e_a + np.sqrt(1 - METHOD_CORRELATION**2) * rng.standard_normal(e_a.shape)
    normal = NormalDist()
    a = frame + np.sqrt(1 - icc) * e_a < normal.inv_cdf(p)
    b = frame + np.sqrt(1 - icc) * e_b < normal.inv_cdf(p - DIFFERENCE)
    return a, b


def simulated_table(hits: np.ndarray, frame_codes: np.ndarray, dataset: np.ndarray, n_datasets: int) -> SampleTable:
    """A per-sample table of several simulated data sets, data set ``d`` tagged ``d{d}``: accumulate then
    reports each data set as one expression-type bucket (as the data's ``--tags-column`` would give them)."""
    n = len(hits)
    gt = GroundTruth(
        path=Path("simulated"),
        sha256="",
        meta={},
        split=None,
        dataset=None,
        sample_ids=pa.array(np.arange(n).astype(str)),
        frame_ids=pa.array(frame_codes.astype(str)),
        frame_codes=frame_codes.astype(np.int64),
        n_frames=int(frame_codes.max()) + 1,
        expressions=pa.array(np.full(n, "")),
        boxes=np.zeros((n, 4)),
        width=np.ones(n),
        height=np.ones(n),
        categories=pa.array(np.full(n, "")),
        distance=np.full(n, np.nan),
        same_category=np.full(n, -1),
    )
    no = np.zeros(n, dtype=bool)
    return SampleTable(
        rule="paper",
        gt=gt,
        iou=hits.astype(np.float64),
        hit=hits,
        thresholds=NO_BOOTSTRAP.threshold_columns,
        hits=np.repeat(hits[:, None], len(NO_BOOTSTRAP.threshold_columns), axis=1),  # a hit at every threshold
        has_prediction=~no,
        has_box=~no,
        pred_box=np.zeros((n, 4)),
        outside_image=no,
        fully_outside=no,
        codes={"expression_type": dataset.astype(np.int64)},  # one "expression type" per simulated data set
        labels={"expression_type": [(f"d{d}",) for d in range(n_datasets)]},
    )


def accumulated_intervals(hits: np.ndarray, exists: np.ndarray) -> list[dict]:
    """The ``breakdowns`` entry of each simulated data set (reps, frames, MAX_SIZE), through accumulate."""
    reps, frames = exists.shape[:2]
    entries = []
    for start in range(0, reps, DATASETS_PER_TABLE):
        dataset, frame, slot = np.nonzero(exists[start : start + DATASETS_PER_TABLE])
        chunk = int(dataset.max()) + 1
        table = simulated_table(hits[start + dataset, frame, slot], dataset * frames + frame, dataset, chunk)
        buckets = accumulate(table, NO_BOOTSTRAP)["breakdowns"]["expression_type"]
        entries += [buckets[f"d{d}"] for d in range(chunk)]
    return entries


def accuracy_cell(
    rng: np.random.Generator, reps: int, frames: int, icc: float, p: float, law: str, baseline: bool = False
) -> dict:
    """Coverage and zero-width count of the accuracy interval in one cell (and of the baseline's)."""
    exists = frame_sizes(rng, reps, frames, law)
    hits = accuracy_hits(rng, (reps, frames), icc, p)
    covered = zero_width = 0
    for entry in accumulated_intervals(hits, exists):
        lo, hi = entry["ci95"]
        covered += lo <= p <= hi
        zero_width += hi <= lo and 0 < entry["hits"] < entry["n"]
    out = {"coverage": covered / reps, "zero_width": zero_width}
    if baseline:
        out["baseline"] = bootstrap_cell(hits, exists, p)
    return out


def bootstrap_cell(hits: np.ndarray, exists: np.ndarray, p: float) -> dict:
    """The baseline's coverage: the percentile frame bootstrap (1,000 resamples, seed = data set index)."""
    covered = zero_width = 0
    for r in range(len(exists)):
        frame_of_row, slot = np.nonzero(exists[r])
        h = hits[r, frame_of_row, slot]
        boot = cluster_ci(frame_of_row, h.astype(np.float64), exists.shape[1], n_boot=1000, seed=r, key="acc@0.5")
        covered += boot.lo <= p <= boot.hi
        zero_width += boot.hi <= boot.lo and 0 < h.mean() < 1
    return {"coverage": covered / len(exists), "zero_width": zero_width}


def difference_cell(rng: np.random.Generator, reps: int, frames: int, icc: float, p: float, law: str) -> dict:
    """Coverage, zero-width count and mean discordant samples of the paired-difference interval."""
    exists = frame_sizes(rng, reps, frames, law)
    a, b = paired_hits(rng, (reps, frames), icc, p)
    covered = zero_width = 0
    for r in range(reps):
        frame_of_row, slot = np.nonzero(exists[r])
        interval = paired_difference_interval(a[r, frame_of_row, slot], b[r, frame_of_row, slot], frame_of_row)
        covered += interval.lo <= DIFFERENCE <= interval.hi
        zero_width += interval.hi <= interval.lo
    discordant = float(np.sum((a != b) & exists) / reps)
    return {"coverage": covered / reps, "zero_width": zero_width, "discordant": discordant}


def within_target(frames: int, coverage: float, zero_width: int) -> bool:
    """The issue's target for one cell."""
    ok = 0.93 <= coverage <= 0.97 if frames >= 10 else coverage >= 0.90
    return ok and zero_width == 0


def _text(frames: int, result: dict) -> tuple[str, bool]:
    """A cell as printed (``!`` outside the target) and whether it is within the target."""
    ok = within_target(frames, result["coverage"], result["zero_width"])
    text = f"{100 * result['coverage']:.1f}{'' if ok else ' !'}"
    if result["zero_width"]:
        text += f" ({result['zero_width']} of width 0)"
    if "discordant" in result:
        text += f" ({result['discordant']:.1f})"
    return text, ok


def table(law: str, reps: int, seed: int, baseline: bool = False) -> tuple[list[str], list[str]]:
    """One size law's Markdown table (rows: frames x ICC; columns: accuracy, difference, baseline) and its misses."""
    heads = [f"acc {p}" for p in ACCURACIES] + [f"diff @ {p} (discordant)" for p in ACCURACIES]
    heads += [f"bootstrap acc {p}" for p in ACCURACIES] if baseline else []
    lines = [f"| frames | ICC | {' | '.join(heads)} |", "|---:|---:|" + "---:|" * len(heads)]
    misses = []
    for i, frames in enumerate(FRAMES):
        for j, icc in enumerate(ICCS):
            cells, baseline_cells = [], []
            for kind in ("acc", "diff"):
                for k, p in enumerate(ACCURACIES):
                    rng = np.random.default_rng([seed, i, j, k, kind == "diff"])
                    if kind == "acc":
                        result = accuracy_cell(rng, reps, frames, icc, p, law, baseline)
                        if baseline:
                            baseline_cells.append(_text(frames, result["baseline"])[0])
                    else:
                        result = difference_cell(rng, reps, frames, icc, p, law)
                    text, ok = _text(frames, result)
                    cells.append(text)
                    if not ok:
                        misses.append(f"{kind} K={frames} ICC={icc} p={p}: {text}")
            lines.append(f"| {frames} | {icc} | " + " | ".join(cells + baseline_cells) + " |")
    return lines, misses


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reps", type=int, default=16000, help="simulated data sets per cell (default 16000)")
    parser.add_argument("--sizes", choices=[*SIZE_LAWS, "both"], default="both", help="frame-size law")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline", action="store_true", help="also the frame bootstrap's accuracy coverage")
    args = parser.parse_args(argv)
    if args.reps < 1:
        parser.error("--reps must be at least 1")
    laws = list(SIZE_LAWS) if args.sizes == "both" else [args.sizes]
    for law in laws:
        start = time.perf_counter()
        lines, misses = table(law, args.reps, args.seed, args.baseline)
        seconds = time.perf_counter() - start
        print(f"\nFrame sizes {law}, {args.reps:,} data sets per cell, seed {args.seed} ({seconds:.0f} s):\n")
        print("\n".join(lines))
        cells = 2 * len(FRAMES) * len(ICCS) * len(ACCURACIES)
        print(f"\nWithin target (ours): {cells - len(misses)} of {cells} cells." + (" Outside:" if misses else ""))
        for miss in misses:
            print(f"- {miss}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
