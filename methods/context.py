"""What the runner hands a method: options, model backends by role, images, cache, prompts.

ctx.chat("llm", conversations, json_schema=ANSWER_SCHEMA)   # list[str | BackendError], counted
ctx.detect(row, ["car", "tree"])                            # list[Detection], cached on disk
ctx.detect_many(rows, [["car"], ["truck", "cone"]])         # the misses in one batched detector call
ctx.identity("detector")                                    # the role's identity record (cache keys, meta.json)
ctx.images.load(row)                                        # PIL image
ctx.prompts.get("llm_rg_select").render(...)
ctx.apply_fallback(prediction, candidates)                  # the declared fallback
ctx = make_context(resolved, backends, images, cache, prompts, counter, warn)   # from a resolved config
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from methods.backends.base import BackendError, CallCounter, Detection, chat_many_results
from methods.cache import DiskCache
from methods.identity import role_identity
from methods.images import ImageStore
from methods.prompting import PromptStore
from methods.records import FALLBACKS, ROLES, Prediction


def _stored(detection: Detection) -> dict[str, Any]:
    """A detection as the cache keeps it (JSON)."""
    stored: dict[str, Any] = {"box": list(detection.box), "label": detection.label, "score": float(detection.score)}
    if detection.phrase is not None:
        stored["phrase"] = detection.phrase
    return stored


def candidate_area(candidate: Mapping[str, Any]) -> float:
    """The area of a candidate's xywh box (w x h)."""
    box = candidate["box"]
    return float(box[2]) * float(box[3])


def fallback_candidate(candidates: Sequence[Mapping[str, Any]], fallback: str) -> Mapping[str, Any] | None:
    """The candidate a fallback picks: ``highest_score`` (ties and missing scores: larger box first), ``largest``."""
    if fallback == "none" or not candidates:
        return None
    if fallback == "largest":
        return max(candidates, key=candidate_area)
    if fallback == "highest_score":
        return max(
            candidates,
            key=lambda c: (float("-inf") if c.get("score") is None else float(c["score"]), candidate_area(c)),
        )
    raise ValueError(f"unknown fallback {fallback!r} (choose from {', '.join(FALLBACKS)})")


@dataclass
class MethodContext:
    """Everything a method may use during a run."""

    options: dict[str, Any]
    fallback: str = "highest_score"
    backends: dict[str, Any] = field(default_factory=dict)
    images: ImageStore | None = None
    cache: DiskCache = field(default_factory=lambda: DiskCache(None))
    prompts: PromptStore = field(default_factory=PromptStore)
    counter: CallCounter = field(default_factory=CallCounter)
    max_tokens: dict[str, int] = field(default_factory=dict)
    warn: Callable[[str], None] = lambda message: None
    _locks: dict[int, threading.Lock] = field(default_factory=dict, repr=False)
    _identities: dict[str, dict[str, Any]] = field(default_factory=dict, repr=False)
    _identity_lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def _guard(self, backend: Any) -> Any:
        """A lock for a backend that is not thread-safe (two pipeline stages may share it), else a no-op."""
        if getattr(backend, "thread_safe", False):
            return contextlib.nullcontext()
        return self._locks.setdefault(id(backend), threading.Lock())

    def backend(self, role: str) -> Any:
        """The backend for ``role`` (``llm``, ``vlm``, ``detector``)."""
        if role not in self.backends:
            raise KeyError(f"no {role} backend configured")
        return self.backends[role]

    def identity(self, role: str) -> dict[str, Any]:
        """``role``'s identity record (:func:`methods.identity.role_identity` with the role's ``max_tokens``),
        built once per run: what its cache keys hold and what the run metadata records for each session."""
        with self._identity_lock:
            if role not in self._identities:
                self._identities[role] = role_identity(self.backend(role), max_tokens=self.max_tokens.get(role))
            return dict(self._identities[role])

    def identities(self) -> dict[str, dict[str, Any]]:
        """``{role: identity record}`` for every backend of the run."""
        return {role: self.identity(role) for role in sorted(self.backends)}

    def model_name(self, role: str) -> str:
        """The model identifier of ``role``'s backend."""
        return str(getattr(self.backend(role), "name", type(self.backend(role)).__name__))

    def chat(
        self,
        role: str,
        conversations: Sequence[Sequence[Mapping[str, Any]]],
        *,
        json_schema: dict[str, Any] | None = None,
        max_tokens: int | None = None,
    ) -> list[str | BackendError]:
        """Replies of ``role``'s chat backend in order, a :class:`BackendError` where a call failed."""
        if not conversations:
            return []
        limit = max_tokens if max_tokens is not None else self.max_tokens.get(role, 512)
        backend = self.backend(role)
        with self._guard(backend):
            results = chat_many_results(
                backend,
                conversations,  # type: ignore[arg-type]  # read only; backends type messages as dicts
                max_tokens=limit,
                json_schema=json_schema,
            )
        if len(results) != len(conversations):
            raise RuntimeError(f"{role} backend returned {len(results)} replies for {len(conversations)} conversations")
        failures = sum(isinstance(r, BackendError) for r in results)
        self.counter.add(role, len(conversations), failures)
        return results

    def detect(self, row: Mapping[str, Any], labels: Sequence[str]) -> list[Detection]:
        """The detector's boxes for ``labels`` in the row's image, from the disk cache when seen before."""
        detector = self.backend("detector")
        if self.images is None:
            raise RuntimeError("detect() needs images: the method must declare needs_images")
        model = self.identity("detector")
        key = self.cache.key("detect", self.images.sha256(row), sorted(set(labels)), model)
        cached = self.cache.get("detections", key)
        if cached is not None:
            return [Detection(tuple(d["box"]), d["label"], float(d["score"]), d.get("phrase")) for d in cached]
        with self._guard(detector):
            found = list(detector.detect(self.images.load(row), list(labels)))
        self.counter.add("detector", 1)
        self.cache.put("detections", key, [_stored(d) for d in found], role="detector", identity=model)
        return found

    def detect_many(self, rows: Sequence[Mapping[str, Any]], labels: Sequence[Sequence[str]]) -> list[list[Detection]]:
        """:meth:`detect` for several rows, the cache misses in one batched detector call.

        A detector with ``detect_many(images, labels)`` gets all misses at once (one forward pass
        over a batch of images); one without it is called image by image.
        """
        detector = self.backend("detector")
        if self.images is None:
            raise RuntimeError("detect() needs images: the method must declare needs_images")
        model = self.identity("detector")  # weights sha256, revision, dtype, thresholds: never the name alone
        keys = [
            self.cache.key("detect", self.images.sha256(row), sorted(set(row_labels)), model)
            for row, row_labels in zip(rows, labels)
        ]
        known: dict[str, list[Detection]] = {}
        todo: list[int] = []  # the first row of each key neither cached nor seen earlier in this batch
        for i, key in enumerate(keys):
            if not labels[i]:  # nothing to detect (the extraction failed): no detector call, no cache
                known[key] = []
                continue
            if key in known or any(keys[j] == key for j in todo):
                self.cache.count_hit("detections")
                continue
            cached = self.cache.get("detections", key)
            if cached is None:
                todo.append(i)
            else:
                known[key] = [
                    Detection(tuple(d["box"]), d["label"], float(d["score"]), d.get("phrase")) for d in cached
                ]
        if todo:
            images = [self.images.load(rows[i]) for i in todo]
            asked = [list(labels[i]) for i in todo]
            batch = getattr(detector, "detect_many", None)
            with self._guard(detector):
                found_lists = (
                    list(batch(images, asked))
                    if callable(batch)
                    else [detector.detect(image, names) for image, names in zip(images, asked)]
                )
            if len(found_lists) != len(todo):
                raise RuntimeError(f"detector returned {len(found_lists)} results for {len(todo)} images")
            self.counter.add("detector", len(todo))
            for i, found in zip(todo, found_lists):
                known[keys[i]] = list(found)
                self.cache.put("detections", keys[i], [_stored(d) for d in found], role="detector", identity=model)
        return [list(known[key]) for key in keys]

    def apply_fallback(self, prediction: Prediction, candidates: Sequence[Mapping[str, Any]]) -> Prediction:
        """Fill a failed prediction's box with the declared fallback's candidate (the error stays)."""
        if prediction.box is not None:
            return prediction
        chosen = fallback_candidate(candidates, self.fallback)
        if chosen is not None:
            prediction.box = [float(v) for v in chosen["box"]]
            prediction.object_id = None if chosen.get("id") is None else str(chosen["id"])
            prediction.score = None if chosen.get("score") is None else float(chosen["score"])
            prediction.fallback = self.fallback
        return prediction


def make_context(
    resolved: Mapping[str, Any],
    built: dict[str, Any],
    images: ImageStore | None,
    cache: DiskCache,
    prompts: PromptStore,
    counter: CallCounter,
    warn: Callable[[str], None],
) -> MethodContext:
    """The method's context from a resolved config (:func:`methods.config.resolve_config`) and its built
    backends: what the local runner and each Ray worker hand the method."""
    max_tokens = {
        role: int(resolved[role]["max_tokens"]) for role in ROLES if (resolved.get(role) or {}).get("max_tokens")
    }
    return MethodContext(
        options=resolved["options"],
        fallback=resolved["fallback"],
        backends=built,
        images=images,
        cache=cache,
        prompts=prompts,
        counter=counter,
        max_tokens=max_tokens,
        warn=warn,
    )
