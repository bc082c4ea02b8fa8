"""``--engine ray``: a method's batches on a Ray Data actor pool, one model per actor.

    run_method("llm-rg", data, out, config, engine="ray", gpus_per_worker=1)    # every GPU of this node
    run_method("llm-wrapper", data, out, config, engine="ray", address="auto", workers=16)
    llmrg-data run llm-rg --data val.parquet --out runs/llm-rg.jsonl --config llm-rg.toml \\
        --engine ray --address auto --gpus-per-worker 1

The driver (the process that called :func:`methods.run_method`) does everything a local run does
before the first row: it checks the config, reads and validates the split, drops the rows already
in the predictions file (resume), loads the prompt templates and checks the images. It then hands
the pending rows, one Ray block per batch (``batch_size`` rows), to ``map_batches`` over a pool of
:class:`methods.ray_worker.PredictWorker` actors, which build the method and its backends once,
and it writes every batch that comes back through the runner's own writer (fsync'd lines, the same
``OUT.meta.json``). Only the driver writes the predictions file.

Without ``address`` a local Ray starts on this machine (a process already connected to Ray, such as
a notebook after ``ray.init()``, uses that connection); ``address="auto"`` joins the cluster
``ray start`` runs on this machine; ``HOST:PORT`` joins that cluster's head. ``workers`` defaults to
what the cluster holds: its GPUs / ``gpus_per_worker``, else its CPUs / ``cpus_per_worker`` (1).

Faults: Ray Data restarts a worker whose process dies and runs its batch again on a live actor
(a batch's rows come back only when the whole batch is done, so none is written twice); the
driver checks every returned ``sample_id`` against the pending rows. A killed driver leaves
complete lines, and the same command resumes. Ctrl-C stops the workers and says how to resume.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

from llmrg_data.errors import InputError
from methods.backends.base import BackendFatalError
from methods.base import Method
from methods.records import Prediction

ENGINES = ("local", "ray")
EXTRA_HINT = "pip install 'llmrg-data[ray]'"
PROBE_SECONDS = 5.0


def engine_for(
    engine: str,
    address: str | None,
    workers: int | None,
    gpus_per_worker: float | None,
    cpus_per_worker: float | None,
    backends: Any,
    warn: Callable[[str], None],
) -> RayEngine | None:
    """The scale-out engine for these arguments (None: the local runner); one-line InputError when they are wrong."""
    if engine not in ENGINES:
        raise InputError(None, f"engine={engine!r}: must be one of {', '.join(ENGINES)}")
    flags = (
        ("address=", address),
        ("workers=", workers),
        ("gpus_per_worker=", gpus_per_worker),
        ("cpus_per_worker=", cpus_per_worker),
    )
    if engine == "local":
        given = [f"{flag}{value!r}" for flag, value in flags if value is not None]
        if given:
            raise InputError(None, f"{given[0]} is an option of engine='ray' (this run uses engine='local')")
        return None
    if backends:
        raise InputError(
            None, "engine='ray' builds each worker's backends from the config: backends= needs engine='local'"
        )
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(None, f"workers={workers!r}: must be a positive integer")
    if gpus_per_worker is not None and not gpus_per_worker >= 0:
        raise InputError(None, f"gpus_per_worker={gpus_per_worker!r}: must be 0 or more")
    if cpus_per_worker is not None and not cpus_per_worker > 0:
        raise InputError(None, f"cpus_per_worker={cpus_per_worker!r}: must be more than 0")
    try:
        import ray
        import ray.data  # noqa: F401 - Ray Data's own dependencies
    except ImportError as error:
        raise InputError(None, f"engine='ray' needs the [ray] extra: {EXTRA_HINT} ({error})") from None
    return RayEngine(address, workers, float(gpus_per_worker or 0), float(cpus_per_worker or 1), warn, ray.__version__)


def probe_address(address: str) -> str:
    """``HOST:PORT`` of the cluster ``address`` names, after a TCP connection to it (InputError when none)."""
    target: str | None = address
    if address == "auto":
        try:
            from ray._private.services import canonicalize_bootstrap_address

            target = canonicalize_bootstrap_address("auto")
        except Exception as error:  # noqa: BLE001 - Ray's own message, on one line
            raise InputError(
                None, f"address='auto': no running Ray cluster found ({' '.join(str(error).split())})"
            ) from None
    if target is None:
        raise InputError(None, "address='auto': no running Ray cluster found (start one with `ray start --head`)")
    target = target.removeprefix("ray://")
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(None, f"address={address!r}: expected HOST:PORT (the head's GCS port, 6379) or auto")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_SECONDS).close()
    except OSError as error:
        reason = error.strerror or type(error).__name__
        raise InputError(None, f"address={address!r}: no Ray cluster answers at {target} ({reason})") from None
    return target


class RayEngine:
    """Connects to Ray, checks the resources asked for, runs the batches, records what ran where."""

    def __init__(
        self,
        address: str | None,
        workers: int | None,
        gpus: float,
        cpus: float,
        warn: Callable[[str], None],
        version: str,
    ) -> None:
        self.address = address
        self.workers = workers
        self.gpus = gpus
        self.cpus = cpus
        self.warn = warn
        self.version = version
        self.models: dict[str, str] = {}
        self._identity: dict[str, Any] = {}  # the first worker's {role: identity record}
        self.cluster: dict[str, Any] = {}
        self.processes: dict[str, dict[str, Any]] = {}  # "host:pid" -> what the worker reported
        self.owns_connection = False  # this engine called ray.init (and so calls ray.shutdown)
        # for the metadata: the address (ray.init reads RAY_ADDRESS when none is given), local, or an earlier ray.init()
        self.connection = address or os.environ.get("RAY_ADDRESS") or "local"
        self._resolved: dict[str, Any] = {}
        self._token: Path | None = None
        self._seen_warnings: set[str] = set()
        self.run_started_at = 0.0

    # -- before any work ------------------------------------------------------------------------
    def connect(self, resolved: dict[str, Any]) -> None:
        """Join (or start) Ray and check that it holds what was asked for; InputError before any work."""
        import ray

        if self.address is not None:
            probe_address(self.address)
        if ray.is_initialized():
            if self.address is not None:
                raise InputError(None, "this process is already connected to Ray: leave out address=")
            self.connection = "this process's ray.init()"
        else:
            try:
                ray.init(
                    address=self.address,
                    include_dashboard=False if self.address is None else None,
                    logging_level=logging.WARNING,
                    configure_logging=True,
                )
            except (ConnectionError, RuntimeError, ValueError) as error:  # e.g. another Ray version at the head
                where = f"address={self.address!r}" if self.address else "a local Ray"
                raise InputError(
                    None, f"{where}: Ray could not start or join ({' '.join(str(error).split())[:300]})"
                ) from None
            self.owns_connection = True
        self._resolved = resolved
        nodes = [node for node in ray.nodes() if node.get("Alive")]
        totals = ray.cluster_resources()
        gpus, cpus = float(totals.get("GPU", 0)), float(totals.get("CPU", 0))
        self.cluster = {"nodes": len(nodes), "CPU": cpus, "GPU": gpus}
        where = f"the Ray cluster ({len(nodes)} node{'s' if len(nodes) != 1 else ''}, {cpus:g} CPUs, {gpus:g} GPUs)"
        if self.gpus and not gpus:
            raise InputError(None, f"gpus_per_worker={self.gpus:g}: {where} has no GPU")
        largest_gpus = max((float(n.get("Resources", {}).get("GPU", 0)) for n in nodes), default=0.0)
        largest_cpus = max((float(n.get("Resources", {}).get("CPU", 0)) for n in nodes), default=0.0)
        if self.gpus > largest_gpus or self.cpus > largest_cpus:
            raise InputError(
                None, f"one worker asks for {self.gpus:g} GPUs and {self.cpus:g} CPUs: no node of {where} has that"
            )
        fit = min(int(gpus // self.gpus), int(cpus // self.cpus)) if self.gpus else int(cpus // self.cpus)
        if self.workers is None:
            self.workers = max(1, fit)
        elif self.workers > fit:
            raise InputError(
                None,
                f"workers={self.workers} x ({self.gpus:g} GPUs, {self.cpus:g} CPUs) per worker: {where} holds {fit}",
            )
        if resolved.get("cache_dir"):
            folder = Path(resolved["cache_dir"]).resolve()
            resolved["cache_dir"] = str(folder)
            folder.mkdir(parents=True, exist_ok=True)
            self._token = folder / f".ray-driver-{uuid.uuid4().hex[:12]}"
            self._token.write_text(f"{socket.gethostname()} {os.getpid()}\n", encoding="utf-8")
        from ray.data import DataContext

        context = DataContext.get_current()
        context.enable_progress_bars = False  # the runner shows its own bar
        context.print_on_execution_start = False
        logging.getLogger("ray.data").setLevel(logging.WARNING)
        logging.getLogger("ray.data._internal.progress").setLevel(logging.ERROR)  # "progress bars disabled"

    def describe(self) -> dict[str, Any]:
        """The ``engine`` record of the run metadata."""
        caches: dict[str, int] = {}
        for info in self.processes.values():
            caches[info.get("cache", "off")] = caches.get(info.get("cache", "off"), 0) + 1
        return {
            "name": "ray",
            "ray_version": self.version,
            "address": self.connection,
            "workers": self.workers,
            "resources_per_worker": {"CPU": self.cpus, "GPU": self.gpus},
            "cluster": self.cluster,
            "worker_processes": len(self.processes),  # this session's, restarted ones included
            "hosts": sorted({info["host"] for info in self.processes.values()}),
            "caches": dict(sorted(caches.items())),
            # when each worker had built its method, in seconds after the Ray run began (actor start-up)
            "worker_ready_s": sorted(
                round(info["ready_at"] - self.run_started_at, 2) for info in self.processes.values()
            ),
            "worker_build_s": max((info["build_s"] for info in self.processes.values()), default=None),
        }

    # -- the run ----------------------------------------------------------------------------------
    def dataset(self, method_cls: type[Method], table: Any, pending_index: list[int], context: Any) -> Any:
        """The lazy Ray Dataset: one block per batch of pending rows, mapped by the worker pool."""
        import ray

        from methods.ray_worker import PredictWorker, WorkerSpec

        resolved = self._resolved
        size = int(resolved["batch_size"])
        blocks = [table.take(pending_index[start : start + size]) for start in range(0, len(pending_index), size)]
        spec = WorkerSpec(
            method_cls=method_cls,
            name=method_cls.name,
            resolved=resolved,
            prompts=context.prompts,
            images_root=None if context.images is None else str(Path(context.images.root).resolve()),
            cache_dir=resolved.get("cache_dir"),
            cache_token=None if self._token is None else self._token.name,
            driver_host=socket.gethostname(),
            gpus=self.gpus,
        )
        # from_blocks keeps one block per batch and reads the blocks' metadata here; from_arrow would run a
        # remote task per block for it (and may merge blocks). A Ray without from_blocks gets from_arrow.
        source = getattr(ray.data, "from_blocks", None) or ray.data.from_arrow
        return source(blocks).map_batches(
            PredictWorker,
            fn_constructor_args=(spec,),
            batch_size=size,
            batch_format="pyarrow",
            zero_copy_batch=True,
            compute=ray.data.ActorPoolStrategy(size=self.workers),
            num_cpus=self.cpus,
            num_gpus=self.gpus or None,
        )

    def run(
        self,
        method_cls: type[Method],
        table: Any,
        pending_index: list[int],
        context: Any,
        write: Callable[[list[Prediction]], None],
    ) -> None:
        """Run the pending rows on the pool and ``write`` each batch as it comes back (any order)."""
        self.run_started_at = time.time()
        dataset = self.dataset(method_cls, table, pending_index, context)
        pending = set(table.take(pending_index).column("sample_id").to_pylist())
        written: set[str] = set()
        try:
            for block in dataset.iter_batches(batch_size=None, batch_format="pyarrow"):
                columns = block.to_pydict()
                for stats in filter(None, columns["stats"]):  # one per worker batch the block holds
                    self._merge(json.loads(stats), context)
                predictions = [Prediction(**json.loads(text)) for text in columns["prediction"]]
                for prediction in predictions:
                    if prediction.sample_id not in pending or prediction.sample_id in written:
                        raise RuntimeError(f"Ray returned sample_id {prediction.sample_id!r} it was not asked for")
                    written.add(prediction.sample_id)
                write(predictions)
        except KeyboardInterrupt:
            self.warn(f"the Ray workers are stopped; {len(written):,} rows of this session are written")
            raise
        if len(written) != len(pending):
            self.warn(f"Ray returned {len(written):,} of {len(pending):,} rows: run the same command again to resume")

    def _merge(self, stats: dict[str, Any], context: Any) -> None:
        """Add a worker's batch counts to the run's (calls, cache), keep its first report, pass on warnings."""
        if "fatal" in stats:
            if stats.get("kind") == "backend":
                raise BackendFatalError(stats["fatal"])
            raise InputError(None, stats["fatal"])
        failures = stats.get("failures", {})
        for role, calls in stats.get("calls", {}).items():
            context.counter.add(role, calls, failures.get(role, 0))
        context.cache.add_counts(stats.get("cache", {}))
        for message in stats.get("warnings", []):
            if message not in self._seen_warnings:
                self._seen_warnings.add(message)
                self.warn(message)
        if "worker" in stats:
            info = stats["worker"]
            self.processes[f"{info['host']}:{info['pid']}"] = info
            self.models.update(stats.get("models") or {})
        self._check_identity(stats.get("identity") or {})  # every batch's: batches may come back in any order

    def _check_identity(self, identity: dict[str, Any]) -> None:
        """Keep the first worker's model identities; a worker with others stops the run before its rows are written."""
        from methods.identity import MixedModelsError, identity_differences

        if not self._identity:
            self._identity = dict(identity)
            return
        differences = identity_differences(self._identity, identity)
        if differences:
            raise MixedModelsError(None, f"two Ray workers answer with different models: {'; '.join(differences)}")

    def identity(self) -> dict[str, Any]:
        """``{role: identity record}`` of the workers (from the first that reported)."""
        return dict(self._identity)

    def close(self) -> None:
        """Remove the cache token; stop the local Ray this engine started (joined clusters: disconnect)."""
        if self._token is not None:
            self._token.unlink(missing_ok=True)
            self._token = None
        if self.owns_connection:
            import ray

            ray.shutdown()
            self.owns_connection = False
