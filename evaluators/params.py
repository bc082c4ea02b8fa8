"""The scorer's parameters, declared once as data (as pycocotools' ``Params``).

    params = ScoreParams()                       # rule "paper", thresholds 0.50..0.95, 1,000 resamples, seed 0
    params = ScoreParams(rule="official", n_boot=0)
    params.iou_thresholds                        # the thresholds Acc@[0.5:0.95] averages (the rule's)
    params.acc_thresholds                        # (0.5, 0.25, 0.75): each reported as acc@t
    params.headline_threshold                    # 0.5: a row's hit, the breakdowns and the comparisons
    params.metrics                               # ("acc@0.5", "acc@0.25", "acc@0.75", "acc@[0.5:0.95]", "mean_iou")
    rule_text("paper")                           # "paper: IoU >= t" (as every result shows it)

Rules: ``paper`` counts a hit when IoU >= t (the default); ``official`` reproduces Talk2Car's
``eval.py``: IoU > t, the ground truth truncated to integers, thresholds ``np.arange(0.5, 1.0,
0.05)`` as floats, exactly as eval.py builds them. The thresholds are data, as COCOeval's
``iouThrs``: every Acc@t is looked up by its threshold in :attr:`ScoreParams.threshold_columns`
(an Acc@t whose t is one of the rule's thresholds, within 1e-9, uses that one as the rule builds
it: under ``official`` Acc@0.75 is IoU > eval.py's 0.7500000000000002).

The breakdown buckets (edges and labels) are declared in :data:`BUCKET_EDGES` (driving) and
:data:`DOMAIN_EDGES` (what differs per domain: tabletop distances); ``bucket_edges("tabletop")``
gives a domain's. The functions that compute each dimension's values from the data are in
:mod:`evaluators.buckets`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from llmrg_data.boxes import BOX_FORMATS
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
THRESHOLDS = tuple(round(0.5 + 0.05 * i, 2) for i in range(10))  # 0.50 .. 0.95, exact decimals
OFFICIAL_THRESHOLDS = tuple(np.arange(0.5, 1.0, 0.05).tolist())  # as Talk2Car's eval.py builds them
ACC_THRESHOLDS = (0.5, 0.25, 0.75)  # each reported as acc@t, in this order
HEADLINE_THRESHOLD = 0.5  # Acc@0.5: a row's hit, the breakdowns, the paired comparisons
SAME_THRESHOLD = 1e-9  # two thresholds closer than this are one (0.75 and eval.py's 0.7500000000000002)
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
    acc_thresholds: tuple[float, ...] = ACC_THRESHOLDS  # each reported as acc@t; the headline among them
    iou_thresholds: tuple[float, ...] = ()  # the rising thresholds Acc@[lo:hi] averages; (): the rule's
    headline_threshold: float = HEADLINE_THRESHOLD

    def __post_init__(self) -> None:
        if self.rule not in RULES:
            raise InputError(None, f"unknown rule {self.rule!r} (expected paper or official)")
        if self.box_format not in BOX_FORMATS:
            raise InputError(None, f"unknown box format {self.box_format!r} (expected xywh or xyxy)")
        if self.n_boot < 0:
            raise InputError(None, f"n_boot must be >= 0, got {self.n_boot}")
        if self.seed < 0:
            raise InputError(None, f"seed must be >= 0, got {self.seed}")
        if not self.iou_thresholds:
            rule_thresholds = OFFICIAL_THRESHOLDS if self.rule == "official" else THRESHOLDS
            object.__setattr__(self, "iou_thresholds", rule_thresholds)  # (frozen: set once, here)
        every = (*self.acc_thresholds, *self.iou_thresholds)
        if not all(0.0 < t <= 1.0 for t in every) or list(self.iou_thresholds) != sorted(self.iou_thresholds):
            raise InputError(None, f"IoU thresholds must lie in (0, 1] and rise, got {every}")
        if not any(abs(t - self.headline_threshold) < SAME_THRESHOLD for t in self.acc_thresholds):
            raise InputError(
                None, f"the headline threshold {self.headline_threshold:g} is not among {self.acc_thresholds}"
            )

    @property
    def threshold_columns(self) -> tuple[float, ...]:
        """Every threshold a row's hit is computed at: the rule's ``iou_thresholds``, then each
        Acc@t threshold that is not one of them (the columns of the per-sample ``hits``)."""
        extra = [t for t in self.acc_thresholds if self.column(t, self.iou_thresholds) is None]
        return (*self.iou_thresholds, *dict.fromkeys(extra))

    @staticmethod
    def column(threshold: float, columns: tuple[float, ...]) -> int | None:
        """The index of ``threshold`` among ``columns`` (within :data:`SAME_THRESHOLD`), or None."""
        return next((i for i, t in enumerate(columns) if abs(t - threshold) < SAME_THRESHOLD), None)

    @property
    def range_metric(self) -> str:
        """The key of the mean Acc@t over ``iou_thresholds``: ``acc@[0.5:0.95]``."""
        return f"acc@[{self.iou_thresholds[0]:g}:{self.iou_thresholds[-1]:g}]"

    @property
    def headline_metric(self) -> str:
        """The key of the headline accuracy: ``acc@0.5``."""
        return f"acc@{self.headline_threshold:g}"

    @property
    def metrics(self) -> tuple[str, ...]:
        """The headline metrics' keys, in the result's order."""
        return (*(f"acc@{t:g}" for t in self.acc_thresholds), self.range_metric, "mean_iou")
