"""``llm-rg``: the LLM-RG pipeline (extract, detect, caption, reason).

    llmrg-data run llm-rg --data val.parquet --out runs/llm-rg.jsonl --config paper/llm-rg

(A) an LLM lists the objects the command names with their types and attributes ("Park near the
white car under the tree" -> car [white], tree []; :mod:`methods.stages.extract`); (B) Grounding DINO
detects one phrase per object ("white car . tree .") in a batch of images (``candidates =
"detector"``), or the data's candidates are used (``candidates = "data"``: proposals or
ground-truth objects); (C) a VLM captions each candidate crop (colour, material, shape,
affordances, orientation, state; ``captions = "none"`` skips it); (D) one prompt lists the
objects as ``[id, 'name', 'caption', [x, y]]`` (box centre in pixels; with ``position_source``
``lidar`` or ``gt`` also ``[right, ahead, distance]`` in metres, see :mod:`methods.positions`)
after two worked examples, asks for step-by-step reasoning and the id as JSON on the last line,
and the id is mapped back to its box.

Options (``[options]`` in the run config): ``candidates`` (data | detector),
``position_source`` (none | lidar | gt), ``captions`` (vlm | none), ``detector_attributes``,
``max_categories``, ``max_candidates``, ``min_score``, ``crop_pad``, ``caption_max_tokens``,
``extract_max_tokens``, ``max_tokens``, ``stage_batch``.

A batch from the runner is cut into chunks of ``stage_batch`` rows that flow through the four
stages with one chunk per stage in flight (:mod:`methods.stage_pipeline`): the detector works on chunk
k + 1 while chunk k is captioned and chunk k - 1 reasoned about.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from llmrg_data.categories import display_name
from llmrg_data.errors import InputError
from methods.base import Method, Option
from methods.common import CANDIDATE_OPTIONS, number, quote, select_candidates
from methods.context import MethodContext
from methods.positions import POSITION_SOURCES, LidarFrames, check_lidar_candidates, position_of
from methods.records import NO_CANDIDATES, NOT_ASKED, Prediction, StageFailure
from methods.stage_pipeline import run_stages
from methods.stages.caption import CAPTION_OPTIONS, captions_by_row
from methods.stages.detect import PROPOSAL_OPTIONS, detect_candidates, detection_inputs
from methods.stages.extract import Extraction, extract_objects
from methods.stages.select import choose_from_reply

POSITION_TEXT = {
    "lidar": "the median of the LiDAR points inside its box",
    "gt": "the annotated 3D centre of the object",
}


def object_line(index: int, candidate: Mapping[str, Any], caption: str, position_source: str = "none") -> str:
    """``[id, 'name', 'caption', [x, y]]`` (and ``[right, ahead, distance]`` with a position source)."""
    x, y, w, h = (float(v) for v in candidate["box"])
    parts = [
        str(index),
        quote(display_name(candidate.get("category"))),
        quote(caption),
        f"[{x + w / 2:.0f}, {y + h / 2:.0f}]",
    ]
    if position_source != "none":
        parts.append("[" + ", ".join(number(v) for v in position_of(candidate, position_source)) + "]")
    return "[" + ", ".join(parts) + "]"


@dataclass
class _Chunk:
    """One chunk of rows on its way through the stages."""

    rows: Sequence[dict[str, Any]]
    failed: dict[int, StageFailure] = field(default_factory=dict)  # row -> its extraction's failure
    labels: list[list[str]] = field(default_factory=list)
    categories: list[dict[str, str]] = field(default_factory=list)
    extractions: list[Extraction] = field(default_factory=list)  # (A)'s reading of each row, when it ran
    candidates: list[list[dict[str, Any]]] = field(default_factory=list)
    captions: dict[int, list[str]] = field(default_factory=dict)
    caption_keys: dict[int, list[str]] = field(default_factory=dict)
    predictions: list[Prediction] = field(default_factory=list)


class LLMRG(Method):
    """The four-stage LLM-RG pipeline."""

    name = "llm-rg"
    version = "2"
    thread_safe = True
    description = "LLM-RG: LLM extracts objects, detector/data candidates, VLM captions, LLM reasons to an id."
    options = {
        **PROPOSAL_OPTIONS,
        "position_source": Option(
            "none", "3D position per object: the LiDAR cue, the annotated centre, or none", str, POSITION_SOURCES
        ),
        **CANDIDATE_OPTIONS,
        **CAPTION_OPTIONS,
        "max_tokens": Option(512, "token limit of the reasoning answer", int),
        "stage_batch": Option(16, "rows per pipeline chunk (one chunk per stage in flight)", int),
    }

    @classmethod
    def roles(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        roles = ["llm"]
        if options.get("captions", "vlm") == "vlm":
            roles.append("vlm")
        if options.get("candidates") == "detector":
            roles.append("detector")
        return tuple(roles)

    @classmethod
    def needs_candidates(cls, options: Mapping[str, Any]) -> bool:
        return options.get("candidates", "data") == "data"

    @classmethod
    def needs_images(cls, options: Mapping[str, Any]) -> bool:
        return options.get("captions", "vlm") == "vlm" or options.get("candidates") == "detector"

    @classmethod
    def prompt_names(cls, options: Mapping[str, Any]) -> tuple[str, ...]:
        names = ["llm_rg_select" if options.get("position_source", "none") == "none" else "llm_rg_select_3d"]
        if options.get("captions", "vlm") == "vlm":
            names.append("llm_rg_caption")
        if options.get("candidates") == "detector":
            names.append("llm_rg_extract")
        return tuple(names)

    def __init__(self, context: MethodContext) -> None:
        super().__init__(context)
        source, detector = self.opts["position_source"], self.opts["candidates"] == "detector"
        if source == "gt" and detector:
            raise InputError(
                None, "llm-rg: position_source = 'gt' needs candidates = 'data' (detections have no annotated centre)"
            )
        if self.opts["stage_batch"] < 1:
            raise InputError(None, f"llm-rg: stage_batch must be at least 1, got {self.opts['stage_batch']}")
        self.lidar = LidarFrames(context.images.root) if source == "lidar" and detector and context.images else None

    # -- stages, each over one chunk ------------------------------------------------------------
    def _extract(self, chunk: _Chunk) -> _Chunk:
        """(A): the objects each command names; rows whose answer failed are set aside."""
        chunk.extractions = extract_objects(self.context, chunk.rows)
        chunk.labels, chunk.categories, chunk.failed = detection_inputs(
            chunk.extractions, self.opts["detector_attributes"]
        )
        return chunk

    def _detect(self, chunk: _Chunk) -> _Chunk:
        """(B): detections of the chunk's images in one batch (with their own LiDAR cues), or the data's candidates."""
        opts = self.opts
        if opts["candidates"] == "detector":
            chunk.candidates = detect_candidates(self.context, chunk.rows, chunk.labels, chunk.categories)
            if self.lidar is not None:
                for row, candidates in zip(chunk.rows, chunk.candidates):
                    self.lidar.add_cues(row, candidates)
        else:
            chunk.candidates = [
                select_candidates(r.get("candidates"), opts["max_candidates"], opts["min_score"]) for r in chunk.rows
            ]
            if opts["position_source"] == "lidar":
                for row, candidates in zip(chunk.rows, chunk.candidates):
                    check_lidar_candidates(row, candidates)
        return chunk

    def _caption(self, chunk: _Chunk) -> _Chunk:
        """(C): a caption per candidate crop (cached on disk)."""
        chunk.captions = captions_by_row(
            self.context, chunk.rows, chunk.candidates, skip=chunk.failed, keys_out=chunk.caption_keys
        )
        return chunk

    def _select(self, chunk: _Chunk) -> _Chunk:
        """(D): one reasoning prompt per row; the answered id mapped back to its candidate."""
        source = self.opts["position_source"]
        prompt = self.context.prompts.get("llm_rg_select" if source == "none" else "llm_rg_select_3d")
        asked = [i for i, cs in enumerate(chunk.candidates) if cs and i not in chunk.failed]
        conversations = []
        for i in asked:
            row = chunk.rows[i]
            lines = "\n".join(
                object_line(k, c, caption, source)
                for k, (c, caption) in enumerate(zip(chunk.candidates[i], chunk.captions[i]))
            )
            values = {"width": row["image_width"], "height": row["image_height"], "objects": lines}
            if source != "none":
                values["position_text"] = POSITION_TEXT[source]
            text = prompt.render(expression=row["expression"], **values)
            conversations.append([{"role": "user", "content": text}])
        # The select prompt asks for reasoning first: no JSON schema, the answer is read from the last line.
        replies = self.context.chat("llm", conversations, max_tokens=self.opts["max_tokens"])
        answers = dict(zip(asked, replies))
        asked_conversations = dict(zip(asked, conversations))
        for i, row in enumerate(chunk.rows):
            candidates = chunk.candidates[i]
            if i in chunk.failed:
                prediction = self.choose_failed(row, candidates, chunk.failed[i])
            elif not candidates:
                prediction = self.choose(row, candidates, None, error=NO_CANDIDATES)
                prediction.parse = NOT_ASKED
            else:
                prediction = choose_from_reply(self, row, candidates, answers[i], asked_conversations[i])
                if self.opts["captions"] == "vlm":
                    prediction.captions = chunk.captions.get(i)
                prediction.caption_keys = chunk.caption_keys.get(i)
            if chunk.extractions:  # the extraction stage ran
                chunk.extractions[i].record(prediction, detected_nothing=not candidates)
            chunk.predictions.append(prediction)
        return chunk

    def predict_batch(self, rows: Sequence[dict[str, Any]]) -> list[Prediction]:
        size = self.opts["stage_batch"]
        chunks = [_Chunk(rows[start : start + size]) for start in range(0, len(rows), size)]
        stages = [self._detect, self._caption, self._select]
        if self.opts["candidates"] == "detector":
            stages.insert(0, self._extract)
        return [p for chunk in run_stages(chunks, stages) for p in chunk.predictions]
