"""The scorer's parameters, declared once as data (as pycocotools' ``Params``).

    params = ScoreParams()                       # rule "paper", thresholds 0.50..0.95, 1,000 resamples, seed 0
    params = ScoreParams(rule="official", n_boot=0)
    params.thresholds                            # the Acc@t thresholds of the rule
    rule_text("paper")                           # "paper: IoU >= t" (as every result shows it)

Rules: ``paper`` counts a hit when IoU >= t (the default); ``official`` reproduces Talk2Car's
``eval.py``: IoU > t, the ground truth truncated to integers, thresholds ``np.arange(0.5, 1.0,
0.05)`` as floats, exactly as eval.py builds them.

The breakdown buckets (edges and labels) are declared in :data:`BUCKET_EDGES` (driving) and
:data:`DOMAIN_EDGES` (what differs per domain: tabletop distances); ``bucket_edges("tabletop")``
gives a domain's. The functions that compute each dimension's values from the data are in
:mod:`evaluators.buckets`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from llmrg_data.errors import InputError

# Results carry it; the leaderboard flags results of another version as stale. 1.2: accuracy and
# paired-difference intervals from evaluators.intervals (frame-adjusted Wilson, Agresti-Min); plain
# category words grouped by the shared vocabulary (llmrg_data.categories). Hits, IoUs, accuracies,
# the mean-IoU and Acc@[0.5:0.95] intervals are computed as in 1.1. 1.3: the vocabulary and the
# bucket edges by the data's domain (robot data: tabletop-v1, distance <2m / 2-3m / >=3m), the
# data's own tags and category groups as breakdowns, each bucket's frame count; driving results
# are those of 1.2 plus the new keys.
SCORER_VERSION = "1.3"
RULES = ("paper", "official")
BOX_FORMATS = ("xywh", "xyxy")
THRESHOLDS = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.50 .. 0.95, exact decimals
OFFICIAL_THRESHOLDS = tuple(np.arange(0.5, 1.0, 0.05).tolist())  # as Talk2Car's eval.py builds them
METRICS = ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
SMALL_N = 30  # a bucket with fewer samples is flagged ``small_n``

# dimension -> (edges, labels): value < edges[0] is labels[0], ..., and a last "unknown" label
# where the value is not known (NaN, or a negative count). These are the driving domain's.
Edges = tuple[tuple[float, ...], tuple[str, ...]]
BUCKET_EDGES: dict[str, Edges] = {
    "distance": ((15.0, 30.0), ("<15m", "15-30m", ">=30m", "unknown")),  # metres from the camera
    "size": ((32.0**2, 96.0**2), ("small", "medium", "large")),  # COCO, on the target box area
    "length": ((6, 11, 16, 21), ("1-5", "6-10", "11-15", "16-20", "21+")),  # words
    "same_category_candidates": ((1, 2, 3, 5), ("0", "1", "2", "3-4", "5+", "unknown")),
}
# domain -> the edges that differ from the driving ones. The domain is the expression-type
# vocabulary's (chosen by the data's dataset, or taxonomy=): a robot arm's objects lie 1-4 m away.
DOMAIN_EDGES: dict[str, dict[str, Edges]] = {
    "driving": {},
    "tabletop": {"distance": ((2.0, 3.0), ("<2m", "2-3m", ">=3m", "unknown"))},
}


def bucket_edges(domain: str) -> dict[str, Edges]:
    """Every binned dimension's (edges, labels) in ``domain``."""
    if domain not in DOMAIN_EDGES:
        raise InputError(None, f"unknown bucket domain {domain!r} (expected {' or '.join(DOMAIN_EDGES)})")
    return BUCKET_EDGES | DOMAIN_EDGES[domain]


def rule_text(rule: str, threshold: float | None = None) -> str:
    """The rule as shown in every result (``paper: IoU >= t``), or at one threshold (``paper: IoU >= 0.5``)."""
    t = "t" if threshold is None else f"{threshold:g}"
    return f"paper: IoU >= {t}" if rule == "paper" else f"official: IoU > {t}"


def hits_at(iou: np.ndarray, threshold: float, rule: str) -> np.ndarray:
    """Hit mask at one threshold under ``rule``."""
    return iou > threshold if rule == "official" else iou >= threshold


@dataclass(frozen=True)
class ScoreParams:
    """Everything a score depends on besides the two files."""

    rule: str = "paper"
    box_format: str = "xywh"
    missing_as_wrong: bool = False
    n_boot: int = 1000
    seed: int = 0
    tags_column: str | None = None
    taxonomy: str | None = None  # the expression-type vocabulary; None: the data's (see report.score_loaded)
    domain: str | None = None  # the bucket edges' domain; None: the vocabulary's

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise InputError(None, f"unknown rule {self.rule!r} (expected paper or official)")
        if self.box_format not in BOX_FORMATS:
            raise InputError(None, f"unknown box format {self.box_format!r} (expected xywh or xyxy)")
        if self.n_boot < 0:
            raise InputError(None, f"n_boot must be >= 0, got {self.n_boot}")
        if self.seed < 0:
            raise InputError(None, f"seed must be >= 0, got {self.seed}")

    @property
    def thresholds(self) -> tuple[float, ...]:
        """The thresholds of Acc@[0.5:0.95] (and of eval.py's AP50..AP95 under ``official``)."""
        return OFFICIAL_THRESHOLDS if self.rule == "official" else THRESHOLDS
