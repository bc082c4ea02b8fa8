"""The Ray side of ``--engine ray``: one actor per worker builds the method and its backends once.

    spec = WorkerSpec(LLMWrapper, "llm-wrapper", resolved, prompts, images_root=None,
                      cache_dir="/runs/.llmrg-cache", cache_token=".ray-driver-1a2b", driver_host="node0")
    worker = PredictWorker(spec)          # what Ray Data builds, once per actor (one model per actor)
    out = worker(batch)                   # a pyarrow batch of shared-schema rows -> predictions

The output of a batch is a table with one row per prediction: ``sample_id``, ``prediction`` (the
JSON of :meth:`Prediction.to_dict`, which the driver writes unchanged) and ``stats`` (JSON, on the
first row only): the model calls, cache hits/misses and warnings of this batch, and on a worker's
first batch which process and cache it is. A backend that stops the run (:class:`BackendFatalError`)
or bad input (an unreadable image) comes back as a one-row table whose ``stats`` holds ``fatal``,
so the driver can stop with the same one line as a local run instead of a remote traceback.

The cache: a worker on the driver's machine that sees the driver's token file in the run's cache
folder uses that folder (one SQLite file, shared by every worker on the machine). Any other worker
uses a cache of its own machine, ``~/.cache/llmrg-data/ray-cache/<hash of the run's cache path>``:
SQLite's write-ahead log needs shared memory, so one cache file must not be written from several
machines, even over a network filesystem.
"""

from __future__ import annotations

import copy
import hashlib
import json
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from methods.backends.base import BackendFatalError, CallCounter
from methods.backends.factory import build_backends
from methods.base import Method
from methods.cache import DiskCache
from methods.images import ImageStore
from methods.prompting import PromptStore
from methods.records import ROLES, check_batch


@dataclass
class WorkerSpec:
    """Everything a worker needs to build the method as the driver resolved it (pickled to each actor)."""

    method_cls: type[Method]
    name: str
    resolved: dict[str, Any]
    prompts: PromptStore  # the driver's templates, already loaded (their hashes are in the metadata)
    images_root: str | None = None
    cache_dir: str | None = None
    cache_token: str | None = None  # file name in cache_dir the driver wrote for this run
    driver_host: str = ""
    gpus: float = 0.0


def worker_config(resolved: dict[str, Any], gpus: float) -> dict[str, Any]:
    """The config a worker builds its backends from: with GPUs, local models go on ``cuda`` (the actor's GPU:
    Ray shows an actor only the GPUs it gave it); the driver's config is left as it is."""
    resolved = copy.deepcopy(resolved)
    if gpus:
        for role in ROLES:
            section = resolved.get(role)
            if isinstance(section, dict) and section.get("backend") == "hf":
                section["device"] = "cuda"
    return resolved


def local_cache_dir(cache_dir: str) -> Path:
    """The cache folder a worker off the driver's machine uses for the run's cache ``cache_dir``."""
    digest = hashlib.sha256(str(cache_dir).encode()).hexdigest()[:16]
    return Path.home() / ".cache" / "llmrg-data" / "ray-cache" / digest


def choose_cache(spec: WorkerSpec) -> tuple[str | None, str]:
    """``(folder, kind)``: the run's cache (``shared``), this machine's own (``local``), or ``off``."""
    if spec.cache_dir is None:
        return None, "off"
    shared = (
        spec.cache_token is not None
        and socket.gethostname() == spec.driver_host
        and (Path(spec.cache_dir) / spec.cache_token).is_file()
    )
    if shared:
        return spec.cache_dir, "shared"
    return str(local_cache_dir(spec.cache_dir)), "local"


def _delta(now: dict[str, int], sent: dict[str, int]) -> dict[str, int]:
    return {key: value - sent.get(key, 0) for key, value in now.items() if value != sent.get(key, 0)}


class PredictWorker:
    """A Ray Data actor: builds the method once, then predicts batch after batch."""

    def __init__(self, spec: WorkerSpec) -> None:
        self.spec = spec
        self.counter = CallCounter()
        self.cache = DiskCache(None)
        self.warnings: list[str] = []
        self.failure: tuple[str, str] | None = None  # (kind, one line)
        started = time.time()
        self.models: dict[str, str] = {}
        self.context: Any = None
        self.info: dict[str, Any] = {"pid": os.getpid(), "host": socket.gethostname(), "cache": "off"}
        self._sent: dict[str, Any] = {"calls": {}, "failures": {}, "cache": {}, "warnings": 0}
        self._first = True
        try:
            self._build()
        except InputError as error:
            self.failure = ("input", error.line())
        except BackendFatalError as error:
            self.failure = ("backend", str(error))
        except Exception as error:  # noqa: BLE001 - reported to the driver as one line, not a remote traceback
            self.failure = ("input", f"a Ray worker could not build {spec.name}: {type(error).__name__}: {error}")
        self.info.update(ready_at=time.time(), build_s=round(time.time() - started, 3))

    def _build(self) -> None:
        from methods.context import make_context

        spec = self.spec
        resolved = worker_config(spec.resolved, spec.gpus)
        folder, kind = choose_cache(spec)
        self.cache = DiskCache(folder)
        self.info.update(cache=kind, cache_dir=folder)
        images = ImageStore(spec.images_root) if spec.images_root else None
        if images is not None and not images.root.is_dir():
            raise InputError(images.root, f"the image folder is not on Ray node {socket.gethostname()}")
        built = build_backends(spec.method_cls, resolved, None, self.warnings.append)
        context = make_context(resolved, built, images, self.cache, spec.prompts, self.counter, self.warnings.append)
        self.models = {role: context.model_name(role) for role in built}
        self.context = context
        self.method = spec.method_cls(context)

    def _stats(self) -> dict[str, Any]:
        """What changed since the last batch this worker returned (its calls, cache counts, warnings)."""
        calls, failures = dict(self.counter.calls), dict(self.counter.failures)
        cache = self.cache.stats()
        sent_cache: dict[str, dict[str, int]] = self._sent["cache"]
        stats: dict[str, Any] = {
            "calls": _delta(calls, self._sent["calls"]),
            "failures": _delta(failures, self._sent["failures"]),
            "cache": {kind: _delta(counts, sent_cache.get(kind, {})) for kind, counts in cache.items()},
            "warnings": self.warnings[self._sent["warnings"] :],
        }
        self._sent = {"calls": calls, "failures": failures, "cache": cache, "warnings": len(self.warnings)}
        # with every batch (after it, so an HTTP model's identity comes from its replies, no extra request):
        # the driver may get a worker's second batch before its first, and needs the identity before a row is written
        stats["identity"] = self.context.identities() if self.context is not None else {}
        if self._first:
            stats["worker"] = self.info
            stats["models"] = self.models
            self._first = False
        return stats

    def __call__(self, batch: Any) -> Any:
        import pyarrow as pa

        if self.failure is not None:
            return _fatal(*self.failure)
        rows = batch.to_pylist()
        try:
            predictions = self.method.predict_batch(rows)
            check_batch(self.spec.name, rows, predictions)
            stats = [json.dumps(self._stats())] + [None] * (len(predictions) - 1)
        except BackendFatalError as error:
            return _fatal("backend", str(error))
        except InputError as error:
            return _fatal("input", error.line())
        return pa.table(
            {
                "sample_id": pa.array([p.sample_id for p in predictions], pa.string()),
                "prediction": pa.array(
                    [json.dumps(p.to_dict(), ensure_ascii=False, allow_nan=False) for p in predictions], pa.string()
                ),
                "stats": pa.array(stats, pa.string()),
            }
        )


def _fatal(kind: str, message: str) -> Any:
    import pyarrow as pa

    stats = json.dumps({"fatal": message, "kind": kind})
    return pa.table(
        {
            "sample_id": pa.array([None], pa.string()),
            "prediction": pa.array([None], pa.string()),
            "stats": pa.array([stats], pa.string()),
        }
    )
